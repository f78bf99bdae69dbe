"""Trials: robots with one parameter set each, simulated for the trial time.

`sampled_steps` is morpho's one step-and-sample loop: between samples the engine runs its tight
step loop with the muscle rest lengths precomputed for every step (`scene.muscle_table`, in
blocks); the state is sampled every `sample_interval` seconds (not every step: reading the
bodies costs about as much as a Box2D step). `run_batch` runs it over a batch of scenes in one
world, with a `TrialMonitor` per robot: a robot whose trial ended is no longer sampled, and the
loop ends when every trial has. `run_scene` is the batch of one.

A trial stops early when the centre of mass enters the goal, or when the simulation blows up.
Blow-up criteria, checked at every sample (a blow-up ends the trial with `blowup` set; nothing
raises out of a trial for what the physics does):
- ``non_finite``: a position is NaN or infinite;
- ``left_field``: a mass left the field box (or fell through the floor by more than 1 m);
- ``stretch``: an edge with k > 0 grew beyond `stretch_limit` times its largest rest length;
- ``engine_error``: the engine raised (e.g. a value beyond its float32 range).

The periodic shortcut (`TrialSettings.periodic`; docs/physics.md, "The periodic shortcut"): at
every whole oscillator period the state is compared with the state one period earlier; when it
repeats (relative to a translation along x, within `PERIODIC_TOLERANCE`), the robot is no longer
simulated and the rest of its trial is that period repeated (`Periodic.extrapolate`): the
samples it would have taken follow from the period's sampled centre-of-mass path shifted by
whole periods' translations. Such a trial says so (`TrialResult.periodic_from`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Annotated, Any

import numpy as np
from pydantic import Field, WithJsonSchema, model_validator

from ._settings import NUMPY, Positive, Settings, is_number, settings
from .engines import (
    DEFAULT_ENGINE,
    ENGINES,
    Numerics,
    ReferenceNumerics,
    World,
    check_engine,
    check_engine_name,
    get_engine,
    numerics_class,
)
from .engines.base import RetiringWorld, WatchedWorld
from .engines.monitoring import BLOWUPS, KNOT_COLUMNS, Watch
from .engines.numerics import KernelNumerics, SharedNumerics
from .errors import SettingsError
from .genome import Parameters
from .morphology import MAX_TRIAL_TIME, Morphology
from .oscillator import is_aliased
from .scene import Scene, build_scene, check_batch, muscle_table

__all__ = [
    "PERIODIC_CHECK_INTERVAL",
    "PERIODIC_TOLERANCE",
    "RECORD_INTERVAL",
    "Periodic",
    "TrialMonitor",
    "TrialResult",
    "TrialSettings",
    "check_limits",
    "numerics_of",
    "record_trial",
    "run_batch",
    "run_scene",
    "run_trial",
    "sampled_steps",
    "trial_steps",
]

#: How far below the floor [m] a mass may be before it counts as having tunnelled through.
FLOOR_TUNNEL_DEPTH = 1.0
#: Sampling period [s] of recorded trials that are drawn, animated or described (30 per second).
RECORD_INTERVAL = 1.0 / 30.0
#: Steps of muscle rest lengths computed at once: bounds the memory of long trials, whatever
#: dt and the sampling interval.
TABLE_BLOCK = 8192
#: Smallest time step [s] accepted (1200 times the default's cost): guards against typos.
MIN_DT = 1e-5
#: Most steps one trial may take (trial_time / dt): 10^8 steps of the quadruped take hours.
MAX_TRIAL_STEPS = 10**8
#: The periodic shortcut's tolerances (docs/physics.md, "The periodic shortcut"): position [m]
#: and velocity [m/s] within which the state at a whole oscillator period repeats the state one
#: period earlier, and the most [m] by which the change of the period's translation from the
#: period before, times the periods left, may move the extrapolated centre of mass (10^-3 m:
#: 4e-4 of the bundled robots' 2.5 m start distance to the goal).
PERIODIC_TOLERANCE = (1e-3, 1e-2, 1e-3)
#: Seconds between two periodicity checks of a robot whose muscles do not move (no driven
#: muscle, or T = 0: the motion is autonomous, any interval is a period).
PERIODIC_CHECK_INTERVAL = 1.0


def _numerics_schema() -> dict[str, Any]:
    """The JSON Schema of `TrialSettings.numerics`: any engine's settings class, or the shared
    record of morpho 0.1 and early 0.2.0.dev0 that stored records may hold
    (`Numerics.from_record`)."""
    classes: list[type[Settings]] = [*dict.fromkeys(r.numerics for r in ENGINES.values())]
    classes.append(SharedNumerics)
    return {
        "anyOf": [c.schema() for c in classes],
        "description": "The step and the engine's own knobs (its class in engines.numerics).",
    }


@settings
class TrialSettings(Settings):
    """How a trial is simulated (each field's meaning is its docstring, also its schema's
    description). The bare `Numerics` is converted to the engine's class at construction
    (that engine's defaults at its dt); `periodic` None is resolved then to the engine's
    default (`engines.Registration.periodic`), so `replace` with another engine keeps it.

    Read from a stored JSON object (a run.json, a checkpoint, nested in another record or not),
    a record without `periodic` predates the shortcut (its trials ran in full: False), and
    `numerics` is read by its engine's class (`Numerics.from_record`: records of the shared
    class before it read as what they ran).
    """

    engine: str = DEFAULT_ENGINE
    """The physics engine (a name in the registry, morpho.engines.ENGINES)."""
    numerics: Annotated[Numerics, WithJsonSchema(_numerics_schema())] = field(
        default_factory=Numerics
    )
    """The step and the engine's own knobs: an instance of its class (`engines.numerics_class`)."""
    trial_time: Annotated[float, Field(gt=0, le=MAX_TRIAL_TIME), NUMPY] | None = None
    """Trial time [s]; None: the morphology file's environment.trial_time."""
    sample_interval: Positive = 0.1
    """Seconds between two samples of the state (centre of mass, blow-up tests, frames)."""
    stretch_limit: Positive = 10.0
    """Blow-up when a spring is stretched beyond this ratio of its rest length."""
    record: bool = False
    """Keep the sampled trajectory (a recorded trial is never shortened)."""
    periodic: bool | None = None
    """The periodic shortcut: extrapolate the rest of a trial whose state repeats after whole
    oscillator periods; None: the engine's default."""

    json_name = "trial"

    @model_validator(mode="before")
    @classmethod
    def _stored(cls, data: Any) -> Any:
        """A stored record (a JSON object, not a constructor call) read as what it ran."""
        if not isinstance(data, dict):
            return data
        data = {"periodic": False, **data}
        engine, numerics = data.get("engine", DEFAULT_ENGINE), data.get("numerics")
        if isinstance(engine, str) and engine in ENGINES and isinstance(numerics, dict):
            data["numerics"] = numerics_class(engine).from_record(numerics)
        return data

    def __post_init__(self) -> None:
        check_engine_name(self.engine, "TrialSettings.engine")
        object.__setattr__(self, "numerics", numerics_class(self.engine).adopt(self.numerics))
        if self.periodic is None:  # the engine's default, resolved: what the record says ran
            object.__setattr__(self, "periodic", ENGINES[self.engine].periodic)
        if self.numerics.dt < MIN_DT:
            raise SettingsError(
                f"TrialSettings.numerics.dt: must be >= {MIN_DT:g} s (at most "
                f"{1 / MIN_DT:,.0f} steps per simulated second), got {self.numerics.dt!r}"
            )
        if self.trial_time is not None:
            trial_steps(self.trial_time, self.numerics.dt)

    def time_for(self, morphology: Morphology) -> float:
        """The trial time [s] for `morphology`: this setting's, else the file's."""
        return self.trial_time or morphology.environment.trial_time

    @property
    def periodic_on(self) -> bool:
        """Whether the periodic shortcut is on (`periodic`, resolved at construction)."""
        return bool(self.periodic)

    def to_json(self) -> dict[str, Any]:
        """Everything but `record` (what a caller keeps, not how the trial is simulated);
        `periodic` as resolved (a replay uses the run's setting whatever the defaults become);
        `numerics` with its engine's fields."""
        out = super().to_json()
        out.pop("record")
        out["numerics"] = self.numerics.to_json()
        return out


@dataclass(frozen=True)
class TrialResult:
    """What a trial produced. Positions in m, times in s.

    `times`/`trajectory` (shape (n_samples,), (n_samples, n_masses, 2)) are None unless recorded;
    sample 0 is the start state. A trial shortened by the periodic shortcut has `periodic_from`,
    the simulated time [s] at which its state repeated, and `periodic_periods`, the periods
    [-] of `periodic_period` [s] extrapolated after it (None, None, None for a trial simulated to
    its end); its other fields are what the extrapolated trial gives.
    """

    trial_time: float
    duration: float
    steps: int
    start_com: tuple[float, float]
    final_com: tuple[float, float]
    max_com_height: float
    start_goal_distance: float
    min_goal_distance: float
    goal_time: float | None
    blowup: str | None
    blowup_time: float | None
    aliased: bool
    times: np.ndarray | None = None
    trajectory: np.ndarray | None = None
    periodic_from: float | None = None
    periodic_period: float | None = None
    periodic_periods: float | None = None

    @property
    def reached_goal(self) -> bool:
        return self.goal_time is not None

    def recording(self, finite: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(times (n,) [s], trajectory (n, n_masses, 2) [m]) of a recorded trial; with
        `finite`, only the samples before the first one that is not finite. SettingsError if
        the trial was not recorded."""
        if self.times is None or self.trajectory is None:
            raise SettingsError("trial: needs a recorded trial (TrialSettings(record=True))")
        if not finite:
            return self.times, self.trajectory
        ok = np.isfinite(self.trajectory).all(axis=(1, 2))
        n = int(np.argmin(ok)) if not ok.all() else len(ok)
        return self.times[:n], self.trajectory[:n]

    @property
    def flags(self) -> tuple[str, ...]:
        """Names of everything unusual about this trial."""
        out = []
        if self.blowup:
            out.append(f"blowup:{self.blowup}")
        if self.aliased:
            out.append("aliased")
        if self.periodic_from is not None:
            out.append(f"periodic:{self.periodic_from:g}s")
        return tuple(out)

    def summary(self) -> dict:
        """JSON-ready scalars."""
        return {
            "trial_time": self.trial_time,
            "duration": self.duration,
            "steps": self.steps,
            "start_com": list(self.start_com),
            "final_com": list(self.final_com),
            "max_com_height": self.max_com_height,
            "start_goal_distance": self.start_goal_distance,
            "min_goal_distance": self.min_goal_distance,
            "reached_goal": self.reached_goal,
            "goal_time": self.goal_time,
            "blowup": self.blowup,
            "blowup_time": self.blowup_time,
            "aliased": self.aliased,
            "periodic_from": self.periodic_from,
            "periodic_period": self.periodic_period,
            "periodic_periods": self.periodic_periods,
        }


class TrialMonitor:
    """The per-sample bookkeeping of one trial: recording, blow-up criteria, centre of mass,
    goal. Engines step; the monitor looks at each sample and says when the trial is over.

    Usage: `sample(step, positions)` after every `every` steps while `running`; `fail()` when
    the engine raised; `result()` at the end.
    """

    def __init__(self, scene: Scene, trial_time: float, settings: TrialSettings):
        self.scene, self.trial_time, self.dt = scene, trial_time, settings.numerics.dt
        self.every = max(1, round(settings.sample_interval / self.dt))
        self.record = settings.record
        self.masses = scene.weights
        f = scene.field
        self.lo_x, self.lo_y = f.x_min, (-FLOOR_TUNNEL_DEPTH if scene.floor else f.y_min)
        self.hi_x, self.hi_y = f.x_max, f.y_max
        # Runaway-stretch check on edges that carry a force; bound from the largest rest length.
        self.ei, self.ej = scene.edges[:, 0], scene.edges[:, 1]
        max_rest = scene.rest_lengths.copy()
        if len(scene.active):
            max_rest[scene.n_springs + scene.active] *= 1.0 + scene.muscle_R[scene.active] * scene.A
        self.stretch_sq = (settings.stretch_limit * max_rest) ** 2
        # While the masses' bounding box has a diagonal within the tightest stretch limit, no
        # edge can be over-stretched, so the per-edge test is skipped.
        check_stretch = scene.stiffness > 0 and len(scene.edges) > 0
        self.box_limit_sq = float(self.stretch_sq.min()) if check_stretch else math.inf
        cx, cy = (self.masses @ scene.positions).tolist()
        self.start_com = self.com = (cx, cy)
        self.start_distance = self.min_distance = scene.goal.distance(cx, cy)
        self.max_height = cy
        self.goal_time: float | None = None
        self.blowup: str | None = None
        self.blowup_time: float | None = None
        self.steps = 0
        self.running = True
        self.times: list[float] = [0.0]
        self.frames: list[np.ndarray] = [scene.positions]
        period = check_period(scene, self.dt, settings)
        self.periodic = Periodic(period, self.masses) if period else None

    def sample(self, step: int, pos: np.ndarray) -> None:
        """Look at the positions (n_masses, 2) [m] after `step` steps."""
        x0, y0 = pos.min(axis=0).tolist()
        x1, y1 = pos.max(axis=0).tolist()
        cx, cy = (self.masses @ pos).tolist()
        self.update(step, pos, x0, y0, x1, y1, cx, cy)

    def update(
        self,
        step: int,
        pos: np.ndarray,
        x0: float,
        y0: float,
        x1: float,
        y1: float,
        cx: float,
        cy: float,
    ) -> None:
        """`sample` given what it computes from the positions (n, 2) [m]: their bounding box
        (x0, y0)-(x1, y1) and the centre of mass (cx, cy) [m] (a batch computes them for all
        its robots at once)."""
        self.steps = step
        t = step * self.dt
        if self.record:
            self.times.append(t)
            self.frames.append(pos)
        # The bounding box decides the field test; NaN fails every comparison.
        if not (x0 >= self.lo_x and y0 >= self.lo_y and x1 <= self.hi_x and y1 <= self.hi_y):
            self._stop_blown_up("left_field" if np.isfinite(pos).all() else "non_finite")
            return
        if (x1 - x0) ** 2 + (y1 - y0) ** 2 > self.box_limit_sq:
            d = pos[self.ej] - pos[self.ei]
            if (np.einsum("ij,ij->i", d, d) > self.stretch_sq).any():
                self._stop_blown_up("stretch")
                return
        self.com = (cx, cy)
        self.max_height = max(self.max_height, cy)
        dist = self.scene.goal.distance(cx, cy)
        self.min_distance = min(self.min_distance, dist)
        if dist == 0.0:
            self.goal_time, self.running = t, False
        elif self.periodic is not None and self.periodic.knots:
            self.periodic.knot(float(step), pos)

    def take(self, watch: Watch, b: int, every: int, n_steps: int) -> None:
        """Take robot b's outcome from a `Watch` that a compiled kernel filled (the samples
        after every `every` steps of `n_steps`, as `sampled_steps` takes them)."""
        self.steps = int(watch.steps[b])
        if self.record:
            n_frames = int(watch.n_frames[b])
            self.times.extend(min(k * every, n_steps) * self.dt for k in range(1, n_frames + 1))
            self.frames.extend(watch.frames[:n_frames, b])
        cx, cy = watch.com[b].tolist()
        self.com = (cx, cy)
        self.max_height = float(watch.max_height[b])
        self.min_distance = float(watch.min_distance[b])
        if watch.goal_step[b] >= 0:
            self.goal_time, self.running = int(watch.goal_step[b]) * self.dt, False
        if watch.blowup[b]:
            self._stop_blown_up(BLOWUPS[int(watch.blowup[b])])
        if self.periodic is not None and watch.repeat_step[b] >= 0:
            self.periodic.repeat_step = int(watch.repeat_step[b])
            self.periodic.shift = float(watch.shift[b])
            self.periodic.knots = [tuple(k) for k in watch.knots[b, : watch.n_knots[b]].tolist()]

    def finish(self, n_steps: int, every: int) -> None:
        """End a trial of `n_steps` steps sampled every `every`: extrapolate the rest of a
        trial whose state repeated (`Periodic.extrapolate`)."""
        periodic = self.periodic
        if periodic is None or periodic.repeat_step < 0:
            return
        if self.blowup or self.goal_time is not None:  # ended before the repeat
            return
        samples = periodic.extrapolate(n_steps, every)
        x0, y0, x1, y1 = samples["x0"], samples["y0"], samples["x1"], samples["y1"]
        cx, cy = samples["cx"], samples["cy"]
        ok = (x0 >= self.lo_x) & (y0 >= self.lo_y) & (x1 <= self.hi_x) & (y1 <= self.hi_y)
        goal = self.scene.goal
        dx = np.maximum(np.maximum(goal.x_min - cx, 0.0), cx - goal.x_max)
        dy = np.maximum(np.maximum(goal.y_min - cy, 0.0), cy - goal.y_max)
        dist = np.hypot(dx, dy)
        ends = np.flatnonzero(~ok | (dist == 0.0))
        last = int(ends[0]) if len(ends) else len(cx) - 1
        steps = samples["step"]
        self.steps = int(steps[last])
        if not ok[last]:  # left the field box at this sample: the samples before it count
            if last > 0:
                self._take_path(cx[:last], cy[:last], dist[:last])
            self._stop_blown_up("left_field")
        else:
            self._take_path(cx[: last + 1], cy[: last + 1], dist[: last + 1])
            if dist[last] == 0.0:
                self.goal_time, self.running = self.steps * self.dt, False
        periodic.periods = (self.steps - periodic.knots[-1][0]) / periodic.period

    def _take_path(self, cx: np.ndarray, cy: np.ndarray, dist: np.ndarray) -> None:
        """The monitor's centre-of-mass bookkeeping over extrapolated samples (at least one)."""
        self.com = (float(cx[-1]), float(cy[-1]))
        self.max_height = max(self.max_height, float(cy.max()))
        self.min_distance = min(self.min_distance, float(dist.min()))

    def fail(self, step: int | None = None) -> None:
        """The engine raised (after `step` steps, if known): a blow-up, never an exception."""
        if step is not None:
            self.steps = step
        self._stop_blown_up("engine_error")

    def _stop_blown_up(self, reason: str) -> None:
        self.blowup, self.blowup_time, self.running = reason, self.steps * self.dt, False

    def result(self) -> TrialResult:
        scene = self.scene
        periodic = self.periodic if self.periodic and self.periodic.repeat_step >= 0 else None
        return TrialResult(
            trial_time=self.trial_time,
            duration=self.steps * self.dt,
            steps=self.steps,
            start_com=self.start_com,
            final_com=(math.nan, math.nan) if self.blowup else self.com,
            max_com_height=self.max_height,
            start_goal_distance=self.start_distance,
            min_goal_distance=self.min_distance,
            goal_time=self.goal_time,
            blowup=self.blowup,
            blowup_time=self.blowup_time,
            aliased=is_aliased(scene.T, self.dt) and len(scene.active) > 0,
            times=np.array(self.times) if self.record else None,
            trajectory=np.stack(self.frames) if self.record else None,
            periodic_from=periodic.repeat_step * self.dt if periodic else None,
            periodic_period=periodic.period * self.dt if periodic else None,
            periodic_periods=periodic.periods if periodic else None,
        )


#: Fractions of a step below which a check time counts as a whole step (as
#: `_monitor_kernel.WHOLE`).
WHOLE = 1e-9


def check_period(scene: Scene, dt: float, settings: TrialSettings) -> float:
    """Outer steps between two periodicity checks of `scene` at step `dt` [s]: T / dt, or
    `PERIODIC_CHECK_INTERVAL` / dt when its muscles do not move; 0 (no check) when the shortcut
    is off, the trial is recorded, or the interval is shorter than two steps."""
    if settings.record or not settings.periodic_on:
        return 0.0
    if len(scene.active) and scene.T > 0:
        period = scene.T / dt
    else:
        period = float(round(PERIODIC_CHECK_INTERVAL / dt))
    return period if period >= 2.0 else 0.0


class Periodic:
    """One robot's periodic shortcut: the checks at whole periods (`read`, the numpy twin of
    `_monitor_kernel.check`, for the engines stepped from the trial loop), the period's path
    (`knots`: the last check's state and the samples since, as `monitoring.KNOT_COLUMNS`), and
    the extrapolation of the rest of the trial from it (`extrapolate`).

    period: outer steps between checks (T / dt, not necessarily whole); weights (n,): the
    centre-of-mass weights.
    """

    def __init__(self, period: float, weights: np.ndarray):
        self.period, self.weights = period, weights
        self.checks = 0
        self.next_check = math.floor(period + WHOLE)
        self.pre: tuple[np.ndarray, np.ndarray] | None = None
        self.snap: tuple[np.ndarray, np.ndarray] | None = None
        self.knots: list[tuple[float, ...]] = []
        self.repeat_step = -1
        self.shift = 0.0
        self.periods = 0.0

    def knot(self, time: float, pos: np.ndarray) -> None:
        """Append the knot of positions `pos` (n, 2) [m] at `time` [outer steps]."""
        (x0, y0), (x1, y1) = pos.min(axis=0).tolist(), pos.max(axis=0).tolist()
        cx, cy = (self.weights @ pos).tolist()
        self.knots.append((time, cx, cy, x0, y0, x1, y1))

    def read(self, step: int, n_steps: int, pos: np.ndarray, vel: np.ndarray) -> bool:
        """The check after `step` of `n_steps` steps, positions and velocities (n, 2) (no
        contact modes: the Box2D engines keep theirs inside); True when the state repeats (the
        robot stops)."""
        k = self.checks + 1
        target = k * self.period
        whole = math.floor(target + WHOLE)
        frac = target - whole
        if frac > WHOLE and step == whole:
            self.pre = (pos, vel)
            self.next_check = whole + 1
            return False
        if frac > WHOLE:
            assert self.pre is not None
            (x0, v0) = self.pre
            pos, vel = x0 + frac * (pos - x0), v0 + frac * (vel - v0)
        if self.snap is not None:
            x_snap, v_snap = self.snap
            shift = float(self.weights @ (pos[:, 0] - x_snap[:, 0]))
            drift = abs(shift - self.shift) * (n_steps - step) / self.period
            self.shift = shift
            position, velocity, most = PERIODIC_TOLERANCE
            d = pos - x_snap
            d[:, 0] -= shift
            if (
                k >= 3
                and drift <= most
                and np.abs(d).max() <= position
                and np.abs(vel - v_snap).max() <= velocity
            ):
                self.knot(target, pos)
                self.repeat_step = step
                return True
        self.snap = (pos, vel)
        self.knots = []
        self.knot(target, pos)
        self.checks = k
        self.next_check = math.floor((k + 1) * self.period + WHOLE)
        return False

    def extrapolate(self, n_steps: int, every: int) -> dict[str, np.ndarray]:
        """The samples a trial of `n_steps` steps sampled every `every` would take from the
        repeat on (steps >= `repeat_step`), by `KNOT_COLUMNS`: a sample at time t [steps] is
        the path at t - m P (P the period, m the whole periods that bring it into the
        recorded period), interpolated between knots (the centre of mass by a cubic, the
        bounding box linearly), moved by m times the period's translation along x."""
        knots = np.array(self.knots)
        end = knots[-1, 0]  # the check that found the repeat
        knots = knots[knots[:, 0] <= end]
        times, first = np.unique(knots[:, 0], return_index=True)
        knots = knots[first]
        steps = np.arange(-(-self.repeat_step // every) * every, n_steps + 1, every)
        if n_steps % every and n_steps >= self.repeat_step:
            steps = np.append(steps, n_steps)
        m = np.maximum(np.ceil((steps - end) / self.period - WHOLE), 0.0)
        phase = np.clip(steps - m * self.period, times[0], end)
        out = {"step": steps}
        for c, name in enumerate(KNOT_COLUMNS[1:], start=1):
            if name in ("cx", "cy"):  # smooth: cubic, so that a peak between samples counts
                shift = self.shift if name == "cx" else 0.0
                out[name] = _periodic_hermite(phase, times, knots[:, c], self.period, shift)
            else:  # the bounding box has kinks (another mass becomes the extreme): linear
                out[name] = np.interp(phase, times, knots[:, c])
        for name in ("cx", "x0", "x1"):
            out[name] = out[name] + m * self.shift
        return out


def _periodic_hermite(
    t: np.ndarray, times: np.ndarray, values: np.ndarray, period: float, shift: float
) -> np.ndarray:
    """The cubic Hermite interpolant at `t` of `values` at increasing `times` spanning one
    period (times[-1] = times[0] + period, values[-1] = values[0] + shift), its slopes the
    central differences of the periodic continuation (second order on uneven knots), exact at
    the knots."""
    if len(times) < 3:
        return np.interp(t, times, values)
    t_ext = np.concatenate([[times[-2] - period], times, [times[1] + period]])
    v_ext = np.concatenate([[values[-2] - shift], values, [values[1] + shift]])
    slopes = np.gradient(v_ext, t_ext)[1:-1]
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    h = times[i + 1] - times[i]
    u = (t - times[i]) / h
    u2, u3 = u * u, u * u * u
    return (
        (2 * u3 - 3 * u2 + 1) * values[i]
        + (u3 - 2 * u2 + u) * h * slopes[i]
        + (-2 * u3 + 3 * u2) * values[i + 1]
        + (u3 - u2) * h * slopes[i + 1]
    )


def run_trial(
    morphology: Morphology, params: Parameters | None = None, settings: TrialSettings | None = None
) -> TrialResult:
    """Simulate `morphology` with `params` (default: the file's own values)."""
    settings = settings or TrialSettings()
    return run_scene(build_scene(morphology, params), settings.time_for(morphology), settings)


def record_trial(
    morphology: Morphology, params: Parameters | None = None, settings: TrialSettings | None = None
) -> TrialResult:
    """`run_trial` recording the state every `RECORD_INTERVAL` seconds (for pictures,
    animations and behaviour descriptors)."""
    settings = replace(settings or TrialSettings(), record=True, sample_interval=RECORD_INTERVAL)
    return run_trial(morphology, params, settings)


def run_scene(scene: Scene, trial_time: float, settings: TrialSettings) -> TrialResult:
    """Simulate a compiled scene for `trial_time` seconds (a batch of one)."""
    return run_batch([scene], trial_time, settings)[0]


def run_batch(
    scenes: Sequence[Scene],
    trial_time: float,
    settings: TrialSettings,
    velocities: np.ndarray | None = None,
) -> list[TrialResult]:
    """Simulate scenes of one morphology in one world of `settings.engine` for `trial_time`
    seconds, from start velocities `velocities` [m/s] (shape (B, n_masses, 2), default at rest);
    one result per scene, each as `run_scene` defines it.

    SettingsError for a trial time that is not a positive number of seconds or scenes that
    cannot share a world, EngineUnavailable when the engine's binding is missing; what the
    engine does (including raising) is a result.
    """
    if not (is_number(trial_time) and 0 < trial_time <= MAX_TRIAL_TIME):
        raise SettingsError(
            f"trial_time: must be a number of seconds in (0, {MAX_TRIAL_TIME:g}], "
            f"got {trial_time!r}"
        )
    dt = settings.numerics.dt
    n_steps = trial_steps(trial_time, dt)
    every = max(1, round(settings.sample_interval / dt))
    engine = get_engine(settings.engine)
    velocities = check_batch(scenes, velocities)  # a caller's mistake is not a blow-up
    monitors = [TrialMonitor(s, trial_time, settings) for s in scenes]
    sample = _BatchSampler(monitors)
    step = 0
    try:
        world = engine.build(scenes, settings.numerics, velocities)
        if isinstance(world, WatchedWorld):  # the monitor inside the engine's kernel
            frames = -(-n_steps // every) if settings.record else 0
            watch = _watch(monitors, frames)
            world.run_watched(n_steps, every, watch)
            for b, monitor in enumerate(monitors):
                monitor.take(watch, b, every, n_steps)
                monitor.finish(n_steps, every)
            return [monitor.result() for monitor in monitors]
        checks = _Checks(monitors, n_steps) if any(m.periodic for m in monitors) else None
        stops = checks.next_stop if checks else None
        for step in sampled_steps(world, scenes, dt, n_steps, every, stops):
            if checks and not checks(step, world):
                break
            if (step % every == 0 or step == n_steps) and not sample(step, world.positions()):
                break
    except Exception:  # noqa: BLE001 - an engine failure is a blow-up, never an exception
        for monitor in monitors:
            if monitor.running:
                monitor.fail(step)
    for monitor in monitors:
        monitor.finish(n_steps, every)
    return [monitor.result() for monitor in monitors]


class _Checks:
    """The periodic shortcut's checks of a batch stepped from the trial loop: where the loop
    stops between samples (`next_stop`), and the checks due at a stop (`__call__`, one read of
    the batch's state)."""

    def __init__(self, monitors: list[TrialMonitor], n_steps: int):
        self.monitors, self.n_steps = monitors, n_steps

    def next_stop(self, step: int) -> int | None:
        """The first check after `step` of a running robot (None: none)."""
        due = [
            m.periodic.next_check
            for m in self.monitors
            if m.running and m.periodic and m.periodic.next_check > step
        ]
        return min(due) if due else None

    def __call__(self, step: int, world: World) -> bool:
        """Make the checks due after `step` steps; False when every trial has ended."""
        due = [
            m for m in self.monitors if m.running and m.periodic and m.periodic.next_check == step
        ]
        if due:
            positions, velocities = world.positions(), world.velocities()
            for b, m in enumerate(self.monitors):
                if m in due and m.periodic.read(step, self.n_steps, positions[b], velocities[b]):  # type: ignore[union-attr]
                    m.running = False
                    if isinstance(world, RetiringWorld):
                        world.retire(b)
        return any(m.running for m in self.monitors)


def _watch(monitors: list[TrialMonitor], frames: int) -> Watch:
    """The monitors of a batch as a `Watch` at the start of their trials, with room for
    `frames` recorded samples per robot."""
    scene = monitors[0].scene
    B, n = len(monitors), scene.n_masses
    goals = [m.scene.goal for m in monitors]
    return Watch(
        weights=np.stack([m.masses for m in monitors]),
        bounds=np.array([[m.lo_x, m.lo_y, m.hi_x, m.hi_y] for m in monitors], dtype=float),
        goal=np.array([[g.x_min, g.x_max, g.y_min, g.y_max] for g in goals], dtype=float),
        edge_i=np.ascontiguousarray(scene.edges[:, 0], dtype=np.int64),
        edge_j=np.ascontiguousarray(scene.edges[:, 1], dtype=np.int64),
        stretch_sq=np.stack([m.stretch_sq for m in monitors]).astype(float),
        box_limit_sq=np.array([m.box_limit_sq for m in monitors], dtype=float),
        running=np.ones(B, dtype=np.bool_),
        steps=np.zeros(B, dtype=np.int64),
        com=np.array([m.com for m in monitors], dtype=float),
        max_height=np.array([m.max_height for m in monitors], dtype=float),
        min_distance=np.array([m.min_distance for m in monitors], dtype=float),
        goal_step=np.full(B, -1, dtype=np.int64),
        blowup=np.zeros(B, dtype=np.int64),
        frames=np.zeros((frames, B, n, 2)),
        n_frames=np.zeros(B, dtype=np.int64),
        **_periodic_watch(monitors),
    )


def _periodic_watch(monitors: list[TrialMonitor]) -> dict[str, np.ndarray]:
    """The periodic shortcut's fields of a batch's `Watch` (check_period 0 where it is off)."""
    B, n = len(monitors), monitors[0].scene.n_masses
    period = np.array([m.periodic.period if m.periodic else 0.0 for m in monitors])
    every = monitors[0].every
    room = int(math.ceil(period.max() / every)) + 4 if period.any() else 0
    return {
        "check_period": period,
        "tolerance": np.array(PERIODIC_TOLERANCE, dtype=float),
        "checks": np.zeros(B, dtype=np.int64),
        "next_check": np.array(
            [m.periodic.next_check if m.periodic else -1 for m in monitors], dtype=np.int64
        ),
        "pre_x": np.zeros((B, n, 2)),
        "pre_v": np.zeros((B, n, 2)),
        "snap_x": np.zeros((B, n, 2)),
        "snap_v": np.zeros((B, n, 2)),
        "snap_contact": np.zeros((B, n), dtype=np.bool_),
        "snap_slide": np.zeros((B, n)),
        "knots": np.zeros((B, room, len(KNOT_COLUMNS))),
        "n_knots": np.zeros(B, dtype=np.int64),
        "repeat_step": np.full(B, -1, dtype=np.int64),
        "shift": np.zeros(B),
    }


#: The most sub-steps and solver iterations per step a stored setting (a checkpoint, best.json's
#: physics) may ask for (morpho's defaults are 4, 8 and 3; no option sets them).
MAX_SOLVER_ROUNDS = 100


def check_limits(trial: TrialSettings, trial_time: float, crosscheck_step: float | None) -> None:
    """Hold stored settings (a checkpoint's, best.json's physics) to the command line's bounds:
    every step a kernel takes (its `max_step`, the cross-check's `crosscheck_step`)
    at least `MIN_DT` as
    --reference-step, at most `MAX_TRIAL_STEPS` internal steps of any integrator per trial
    of `trial_time` [s], sub-steps and solver iterations at most `MAX_SOLVER_ROUNDS`.
    SettingsError naming the field."""
    numerics = trial.numerics
    steps = trial_steps(trial_time, numerics.dt)
    if trial.sample_interval > trial_time:
        raise SettingsError(
            f"TrialSettings.sample_interval: must be at most the trial time ({trial_time:g} s), "
            f"got {trial.sample_interval!r}"
        )
    for name, value in numerics.solver_rounds().items():
        if value > MAX_SOLVER_ROUNDS:
            raise SettingsError(
                f"TrialSettings.numerics.{name}: must be <= {MAX_SOLVER_ROUNDS}, got {value}"
            )
    steps_of = {}
    if isinstance(numerics, KernelNumerics):
        steps_of["TrialSettings.numerics.max_step"] = numerics.max_step
    if crosscheck_step is not None:
        steps_of["EvolutionSettings.crosscheck_step"] = crosscheck_step
    for name, step in steps_of.items():
        if step < MIN_DT:
            raise SettingsError(
                f"{name}: must be >= {MIN_DT:g} s (as the step options), got {step!r}"
            )
        inner = steps * math.ceil(numerics.dt / step - 1e-9)
        if inner > MAX_TRIAL_STEPS:
            raise SettingsError(
                f"{name}: {step!r} s takes {inner:.3g} reference steps per trial, more than "
                f"{MAX_TRIAL_STEPS:.0e}"
            )


def numerics_of(
    engine: str | None, dt: float | None = None, reference_step: float | None = None
) -> Numerics:
    """The settings the options --engine, --dt and --reference-step ask for (None: not given):
    on the reference engine its own internal step `reference_step` [s] (elsewhere the
    cross-check's, not the engine's: ignored here); the bare `Numerics` otherwise, which
    `TrialSettings` makes the engine's defaults at that step."""
    step = {"dt": dt} if dt is not None else {}
    if reference_step is not None and (engine or DEFAULT_ENGINE) == check_engine():
        return ReferenceNumerics(**step, max_step=reference_step)
    return Numerics(**step)


def trial_steps(trial_time: float, dt: float) -> int:
    """The number of steps of a trial of `trial_time` [s] at step `dt` [s]; SettingsError if it
    is more than `MAX_TRIAL_STEPS`."""
    n_steps = max(1, round(trial_time / dt))
    if n_steps > MAX_TRIAL_STEPS:
        raise SettingsError(
            f"trial_time / dt: a trial of {trial_time:g} s at dt {dt:g} s takes {n_steps:.3g} "
            f"steps, more than the {MAX_TRIAL_STEPS:.0e} allowed (hours per trial); shorten "
            "the trial or enlarge dt"
        )
    return n_steps


class _BatchSampler:
    """Gives each running robot's monitor its sample, the bounding boxes and centres of mass of
    the whole batch computed in three numpy calls (the same numbers, to the bit, as each
    monitor's own `sample`: min/max are exact and the stacked product multiplies each robot's
    masses and positions as `masses @ pos` does)."""

    def __init__(self, monitors: list[TrialMonitor]):
        self.monitors = monitors
        self.masses = np.stack([m.masses for m in monitors])[:, None, :]  # (B, 1, n)

    def __call__(self, step: int, positions: np.ndarray) -> bool:
        """Sample the positions (B, n, 2) after `step` steps; False when every trial has
        ended."""
        monitors = self.monitors
        if len(monitors) == 1:  # a trial: the common case, without the batch's bookkeeping
            monitors[0].sample(step, positions[0])
            return monitors[0].running
        live = [i for i, m in enumerate(monitors) if m.running]
        if not live:
            return False
        if len(live) < len(monitors):
            positions, masses = positions[live], self.masses[live]
        else:
            masses = self.masses
        low, high = positions.min(axis=1).tolist(), positions.max(axis=1).tolist()
        com = np.matmul(masses, positions)[:, 0, :].tolist()
        running = False
        for k, i in enumerate(live):
            monitor = monitors[i]
            (x0, y0), (x1, y1), (cx, cy) = low[k], high[k], com[k]
            monitor.update(step, positions[k], x0, y0, x1, y1, cx, cy)
            running |= monitor.running
        return running


def sampled_steps(
    world: World,
    scenes: Sequence[Scene],
    dt: float,
    n_steps: int,
    every: int,
    stops: Callable[[int], int | None] | None = None,
) -> Iterator[int]:
    """Advance `world` (built from `scenes`) by `n_steps` steps of `dt` [s] in chunks of `every`
    steps, the driven muscles held at eq. 3's value at each step's midpoint; yield the number of
    steps taken after each chunk, for the caller to sample the state (stop iterating to end).
    `stops(step)`, if given, is a step between two samples (None: none) at which to stop and
    yield too (the periodic shortcut's checks)."""
    # A world that follows eq. 3 itself (the reference: `rest_lengths_from_eq3`) ignores the
    # rows; computing them cost 28 % of its batched trial (benchmarks/results/speed_ablation.csv).
    driven = any(len(s.active) for s in scenes) and not world.rest_lengths_from_eq3
    step, table, table_start = 0, None, 0
    # The muscle table is computed in blocks and listed one chunk at a time (by the engine): 10^4
    # live row lists would be promoted to the GC's oldest generation and set off full
    # collections, and a whole long trial's table would not fit in memory.
    while step < n_steps:
        end = min((step // every + 1) * every, n_steps)
        stop = stops(step) if stops else None
        if stop is not None and step < stop < end:
            end = stop
        while step < end:  # a chunk longer than a table block advances block by block
            n = min(end - step, TABLE_BLOCK)
            rows = None
            if driven:
                if table is None or step + n > table_start + len(table):
                    table_start = step
                    table = muscle_table(scenes, dt, min(TABLE_BLOCK, n_steps - step), step)
                    assert table is not None  # some muscle is driven
                rows = table[step - table_start : step - table_start + n]
            world.advance(n, rows)
            step += n
        yield step
