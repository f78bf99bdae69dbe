"""The evaluation terms of section 3.3, each a pure function of a trial result, in [0, 1].

With c(t) the centre of mass, c0 = c(0), G the goal region, d(p) the distance from p to G, and
t_end the trial time:

    distance = 1 - min_t d(c(t)) / d(c0)                       (1 once c enters G)
    altitude = 1 - clip(max_t c_y(t) - c0_y, 0, c0_y) / c0_y   (1 if c never rises above c0_y)
    time     = 1 - t_goal / t_end  if G was reached, else 0
    altitude_strict = 1 if max_t c_y(t) <= c0_y, else 0         (the yes/no reading of Altitude)

The fitness is the product of the chosen terms. A blown-up trial is not a gait: its fitness and
every term are 0.

`TERMS` is the only list of terms: the morphology format (`environment.fitness`) accepts its
names, so a new term is one function and one entry there. This module needs nothing from a trial
result but the attributes `Outcome` declares, and imports nothing from morpho.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

__all__ = [
    "TERMS",
    "Outcome",
    "altitude",
    "altitude_strict",
    "distance",
    "fitness",
    "score",
    "terms",
    "time",
]


class Outcome(Protocol):
    """What the terms read of a trial (`trial.TrialResult` has it): lengths in m, times in s,
    start_com (x, y) in m."""

    @property
    def blowup(self) -> str | None: ...
    @property
    def reached_goal(self) -> bool: ...
    @property
    def min_goal_distance(self) -> float: ...
    @property
    def start_goal_distance(self) -> float: ...
    @property
    def start_com(self) -> tuple[float, float]: ...
    @property
    def max_com_height(self) -> float: ...
    @property
    def goal_time(self) -> float | None: ...
    @property
    def trial_time(self) -> float: ...


def distance(r: Outcome) -> float:
    """How far the centre of mass approached the goal, relative to where it started."""
    if r.reached_goal:
        return 1.0
    return min(max(1.0 - r.min_goal_distance / r.start_goal_distance, 0.0), 1.0)


def altitude(r: Outcome) -> float:
    """1 when the centre of mass never rose above its start height, 0 when it doubled it."""
    h0 = r.start_com[1]
    rise = min(max(r.max_com_height - h0, 0.0), h0)
    return 1.0 - rise / h0


def time(r: Outcome) -> float:
    """How early the goal was reached: 1 - t_goal / trial_time, 0 if never."""
    return 1.0 - r.goal_time / r.trial_time if r.goal_time is not None else 0.0


def altitude_strict(r: Outcome) -> float:
    """Section 3.4.2's question read literally, as yes (1) or no (0): did the centre of mass
    never rise above its start height? (docs/physics.md, "The strict reading of Altitude")."""
    return 1.0 if r.max_com_height <= r.start_com[1] else 0.0


#: Term name -> term function, in the order the paper introduces them (then alternative
#: readings of them).
TERMS: dict[str, Callable[[Outcome], float]] = {
    "distance": distance,
    "altitude": altitude,
    "time": time,
    "altitude_strict": altitude_strict,
}


def terms(r: Outcome, names: Sequence[str]) -> dict[str, float]:
    """The named terms of a trial (all 0 for a blow-up)."""
    if r.blowup:
        return {name: 0.0 for name in names}
    return {name: TERMS[name](r) for name in names}


def fitness(values: dict[str, float]) -> float:
    """Product of the terms."""
    out = 1.0
    for v in values.values():
        out *= v
    return out


def score(r: Outcome, names: Sequence[str]) -> tuple[float, dict[str, float]]:
    """(fitness, terms) of a trial for the named terms."""
    values = terms(r, names)
    return fitness(values), values
