"""An exploration's records: `IterationRecord` (the archive after one iteration), `ExploreState`
(where a run stands: what a checkpoint stores) and `ExploreResult`."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Annotated, Any

import numpy as np
from pydantic import Field

from ..._settings import Fitness, Fraction, NonNegative, Record, record
from ...crosscheck import ChampionCheck
from ...evolution import genome_key
from ...genome import GenomeLayout
from ...morphology import Morphology
from .settings import ExploreSettings

__all__ = ["ExploreResult", "ExploreState", "IterationRecord", "genes"]

Count = Annotated[int, Field(ge=0)]


@record
class IterationRecord(Record):
    """The archive after one iteration. coverage: occupied share of the cells; qd_score: sum of
    the elites' fitness (ribs' QD score, offset 0); best/mean: over the elites; new: elites
    that entered an empty cell this iteration, improved: that replaced one; blowups: of this
    iteration's trials; elapsed: wall time since the run began [s] (not in the CSV)."""

    iteration: Count
    evaluations: Count
    elites: Count
    coverage: Fraction
    qd_score: NonNegative
    best: Fitness
    mean: Fitness
    new: Count
    improved: Count
    blowups: Count
    elapsed: NonNegative

    def row(self) -> dict[str, float | int]:
        return {k: v for k, v in asdict(self).items() if k != "elapsed"}


@dataclass(frozen=True)
class ExploreState:
    """Where an exploration stands after `len(history)` iterations.

    Elites sorted by cell `index` (row-major over the two axes): `solutions` (n, genes) in the
    unit cube, `fitness` (n,), `measures` (n, 2). `info` maps `genome_key(solution)` to the
    elite's fitness terms, behaviour class and descriptors; `checks` to its cross-check
    (a `crosscheck.ChampionCheck`), for the elites checked so far.
    """

    history: tuple[IterationRecord, ...]
    index: np.ndarray
    solutions: np.ndarray
    fitness: np.ndarray
    measures: np.ndarray
    info: dict[str, dict[str, Any]]
    checks: dict[str, ChampionCheck] = field(default_factory=dict)

    @property
    def iterations_done(self) -> int:
        return len(self.history)

    def keys(self) -> list[str]:
        return [genome_key(s) for s in self.solutions]

    def unchecked(self) -> list[int]:
        """Positions of the elites without a cross-check."""
        return [i for i, k in enumerate(self.keys()) if k not in self.checks]

    def to_json(self) -> dict[str, Any]:
        return {
            "history": [asdict(r) for r in self.history],
            "index": self.index.tolist(),
            "solutions": self.solutions.tolist(),
            "fitness": self.fitness.tolist(),
            "measures": self.measures.tolist(),
            "info": self.info,
            "checks": {k: c.to_json() for k, c in self.checks.items()},
        }

    @classmethod
    def from_json(
        cls,
        data: dict[str, Any],
        genes: int,
        history: list[IterationRecord],
        checks: dict[str, ChampionCheck],
    ) -> ExploreState:
        """The state of `to_json`'s object (validated by `read_checkpoint`'s `_state`), with
        its history and checks as validated records."""
        return cls(
            history=tuple(history),
            index=np.array(data["index"], dtype=np.int64).reshape(-1),
            solutions=np.array(data["solutions"], dtype=float).reshape(-1, genes),
            fitness=np.array(data["fitness"], dtype=float).reshape(-1),
            measures=np.array(data["measures"], dtype=float).reshape(-1, 2),
            info=dict(data["info"]),
            checks=dict(checks),
        )


@dataclass(frozen=True)
class ExploreResult:
    morphology: Morphology
    layout: GenomeLayout
    settings: ExploreSettings
    state: ExploreState
    wall_time: float
    complete: bool  # False when stopped early; resume to finish

    def genome(self, i: int) -> np.ndarray:
        """Gene vector of elite `i`."""
        return genes(self.layout, self.state.solutions[i])


def genes(layout: GenomeLayout, x: np.ndarray) -> np.ndarray:
    return layout.low + np.asarray(x, dtype=float) * (layout.high - layout.low)
