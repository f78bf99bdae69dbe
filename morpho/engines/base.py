"""The engine contract: what every physics engine provides, batch first.

An `Engine` builds a batch of scenes of one morphology (the same masses and edges, in the same
world: gravity, floor) into one `World`; each robot's bodies collide with the floor only, never
with another robot. The world advances all robots together in fixed steps while each driven
muscle's rest length is held for the step (zero-order hold), and reports positions and velocities
as float64 arrays of shape (n_robots, n_masses, 2). A trial is a batch of one.

Driven muscles are the scenes' `active` muscles, robot after robot: column j of a rest-length row
belongs to robot b's muscle `scenes[b].active[j - offset_b]`, offset_b the number of driven
muscles of the robots before it (`morpho.scene.muscle_table` builds such rows).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..scene import Scene
from .monitoring import Watch
from .numerics import Numerics

__all__ = ["BatchWorld", "Engine", "RetiringWorld", "WatchedWorld", "World"]


class World(Protocol):
    """A built batch of scenes that can be stepped.

    `rest_lengths_from_eq3`: the world evaluates eq. 3 itself at its own times, so `advance`
    ignores the rows (the trial loop then does not compute them)."""

    rest_lengths_from_eq3: bool

    @property
    def n_robots(self) -> int:
        """Number of robots B in the world."""
        ...

    def advance(self, n_steps: int, rest_lengths: np.ndarray | None = None) -> None:
        """Take `n_steps` steps. `rest_lengths[i, j]` [m] is driven muscle j's rest length during
        step i, shape (n_steps, driven muscles of the batch); None when no muscle is driven.
        Equal to n_steps times `set_rest_lengths(rest_lengths[i])` then `step()`."""
        ...

    def set_rest_lengths(self, lengths: Sequence[float]) -> None:
        """Hold the driven muscles at `lengths` [m] (one per driven muscle of the batch) from the
        next step on."""
        ...

    def step(self) -> None:
        """One bare step of the engine (the muscles keep their rest lengths)."""
        ...

    def positions(self) -> np.ndarray:
        """Mass positions [m], shape (n_robots, n_masses, 2), float64."""
        ...

    def velocities(self) -> np.ndarray:
        """Mass velocities [m/s], shape (n_robots, n_masses, 2), float64."""
        ...


@runtime_checkable
class WatchedWorld(Protocol):
    """A world that also runs a whole trial with the trial monitor inside its own loop (a
    compiled kernel: no Python per step or per sample); `morpho.trial.run_batch` uses it when
    the world has it."""

    def run_watched(self, n_steps: int, every: int, watch: Watch) -> None:
        """Take up to `n_steps` steps from the start, sampling every `every` steps (and after
        the last) each robot whose `watch.running` is set, as `_monitor_kernel.sample` does,
        until every trial has ended. The world's state is then undefined (robots may stop at
        different steps): this is the world's last call."""
        ...


@runtime_checkable
class RetiringWorld(Protocol):
    """A world whose robots can leave the simulation one by one (the periodic shortcut stops
    a robot whose gait repeats, `morpho.trial`): a retired robot costs no more steps and its
    state is no longer meaningful; the other robots' steps are unchanged."""

    def retire(self, robot: int) -> None:
        """Take robot `robot` (its index in the batch) out of the simulation."""
        ...


class Engine(Protocol):
    """A physics engine: `name` (its registry key), `version` (of its binding), `order` (of
    convergence of its error on smooth motion as the step shrinks: the contract test checks
    it), `build`, and `knobs`, the settings the benchmarks compare it at."""

    name: str
    version: str
    order: int

    def knobs(self, dt: float) -> dict[str, Numerics]:
        """Settings of the engine's accuracy knob at step `dt` [s] worth benchmarking, by a
        short label ("8/3", "4 sub"); the first is the one a quick benchmark uses."""
        ...

    def build(
        self,
        scenes: Sequence[Scene],
        numerics: Numerics,
        velocities: np.ndarray | None = None,
    ) -> World:
        """A world holding `scenes` (one morphology: same masses and edges) with start velocities
        `velocities` [m/s], shape (n_robots, n_masses, 2) (default: at rest)."""
        ...


class BatchWorld:
    """What the engines that build a whole batch into one physics world share (a `World`).

    A subclass checks the batch (`scene.check_batch`), creates its world and its floor, then
    calls `_populate`; it provides `_add` (one robot's bodies and joints, appended to `bodies`,
    `joints` and `_driven`, the handles of its driven muscles), `_set_velocity` (one body's
    start velocity), `_step_call` and `_step_args` (a bare step) and, unless a driven muscle's
    handle has a settable `length` [m], `_hold` and its own `advance`.
    """

    rest_lengths_from_eq3 = False
    bodies: list[Any]
    joints: list[Any]
    _driven: list[Any]
    #: A bare step is `_step_call(*_step_args)` (a bound method and its arguments: as cheap as a
    #: direct call in the step loop, where a functools.partial cost measurably more).
    _step_call: Callable[..., None]
    _step_args: tuple[Any, ...]

    def _populate(self, scenes: Sequence[Scene], velocities: np.ndarray | None) -> None:
        """Add every robot, then give the bodies their start velocities (checked with
        `scene.check_batch` by the subclass before it created its world)."""
        self.bodies, self.joints, self._driven = [], [], []
        for scene in scenes:
            self._add(scene)
        if velocities is not None:
            for body, (vx, vy) in zip(self.bodies, velocities.reshape(-1, 2).tolist(), strict=True):
                self._set_velocity(body, vx, vy)
        self.n_robots = len(scenes)
        self._shape = (len(scenes), scenes[0].n_masses, 2)

    def _add(self, scene: Scene) -> None:
        raise NotImplementedError

    def _set_velocity(self, body: Any, vx: float, vy: float) -> None:
        raise NotImplementedError

    def retire(self, robot: int) -> None:
        """`RetiringWorld.retire`: disable the robot's bodies (`_disable`), their joints and
        floor contacts with them."""
        n = self._shape[1]
        for body in self.bodies[robot * n : (robot + 1) * n]:
            self._disable(body)

    def _disable(self, body: Any) -> None:
        """Take one body out of the simulation (a world that cannot keeps stepping it)."""
        del body

    def _hold(self, handle: Any, length: float) -> None:
        handle.length = length

    def advance(self, n_steps: int, rest_lengths: np.ndarray | None = None) -> None:
        step, args = self._step_call, self._step_args
        if rest_lengths is None or not self._driven:
            for _ in range(n_steps):
                step(*args)
            return
        driven = self._driven
        for row in rest_lengths.tolist():
            for joint, length in zip(driven, row, strict=False):  # strict costs 0.4 us/step
                joint.length = length
            step(*args)

    def set_rest_lengths(self, lengths: Sequence[float]) -> None:
        hold = self._hold
        for handle, length in zip(self._driven, np.asarray(lengths, float).tolist(), strict=True):
            hold(handle, length)

    def step(self) -> None:
        self._step_call(*self._step_args)

    def _shaped(self, flat: np.ndarray) -> np.ndarray:
        """Per-body float64 values (B * n, 2), robot after robot, as (B, n, 2)."""
        return flat.reshape(self._shape)
