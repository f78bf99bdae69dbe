"""One trial: a robot with one parameter set, simulated for the trial time.

The trial stops early when the centre of mass enters the goal, or when the simulation blows up.
The state is sampled every `sample_interval` seconds (not every step: reading the bodies costs
about as much as a Box2D step); between samples the engine runs its tight step loop with the
muscle rest lengths precomputed for every step.

Blow-up criteria, checked at every sample (a blow-up ends the trial with `blowup` set; nothing
raises out of a trial):
- ``non_finite``: a position is NaN or infinite;
- ``left_field``: a mass left the field box (or fell through the floor by more than 1 m);
- ``stretch``: an edge with k > 0 grew beyond `stretch_limit` times its largest rest length;
- ``engine_error``: the engine raised (e.g. a value beyond its float32 range).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .engines import DEFAULT_ENGINE, Numerics, get_engine
from .genome import Parameters
from .morphology import Morphology
from .oscillator import is_aliased, step_rest_lengths
from .scene import Scene, build_scene

__all__ = ["TrialResult", "TrialSettings", "run_trial", "run_scene"]

#: How far below the floor [m] a mass may be before it counts as having tunnelled through.
FLOOR_TUNNEL_DEPTH = 1.0


@dataclass(frozen=True)
class TrialSettings:
    """How a trial is simulated.

    engine: engine name; numerics: step size and solver knobs; trial_time: None = the file's;
    sample_interval [s]: state sampling period; stretch_limit: blow-up stretch ratio;
    record: keep the sampled trajectory.
    """

    engine: str = DEFAULT_ENGINE
    numerics: Numerics = field(default_factory=Numerics)
    trial_time: float | None = None
    sample_interval: float = 0.1
    stretch_limit: float = 10.0
    record: bool = False


@dataclass(frozen=True)
class TrialResult:
    """What a trial produced. Positions in m, times in s.

    `times`/`trajectory` (shape (n_samples,), (n_samples, n_masses, 2)) are None unless recorded;
    sample 0 is the start state.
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

    @property
    def reached_goal(self) -> bool:
        return self.goal_time is not None

    @property
    def flags(self) -> tuple[str, ...]:
        """Names of everything unusual about this trial."""
        out = []
        if self.blowup:
            out.append(f"blowup:{self.blowup}")
        if self.aliased:
            out.append("aliased")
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
        }


def run_trial(
    morphology: Morphology, params: Parameters | None = None, settings: TrialSettings | None = None
) -> TrialResult:
    """Simulate `morphology` with `params` (default: the file's own values)."""
    settings = settings or TrialSettings()
    trial_time = settings.trial_time or morphology.environment.trial_time
    return run_scene(build_scene(morphology, params), trial_time, settings)


def run_scene(scene: Scene, trial_time: float, settings: TrialSettings) -> TrialResult:
    """Simulate a compiled scene for `trial_time` seconds."""
    dt = settings.numerics.dt
    n_steps = max(1, round(trial_time / dt))
    every = max(1, round(settings.sample_interval / dt))
    engine = get_engine(settings.engine)

    n_springs = scene.n_springs
    if len(scene.active):
        muscle_L0 = scene.rest_lengths[n_springs:][scene.active]
        # Kept as an array and turned into lists one sample at a time: 10^4 live row lists
        # would be promoted to the GC's oldest generation and trigger full collections.
        table = step_rest_lengths(
            muscle_L0,
            scene.muscle_R[scene.active],
            scene.muscle_phi[scene.active],
            scene.A,
            scene.T,
            dt,
            n_steps,
        )
    else:
        table = None

    masses = scene.masses / scene.masses.sum()
    field_box, goal = scene.field, scene.goal
    lo = np.array([field_box.x_min, -FLOOR_TUNNEL_DEPTH if scene.floor else field_box.y_min])
    hi = np.array([field_box.x_max, field_box.y_max])
    # Runaway-stretch check on edges that carry a force; bound from the largest rest length.
    check_stretch = scene.stiffness > 0 and len(scene.edges) > 0
    ei, ej = scene.edges[:, 0], scene.edges[:, 1]
    max_rest = scene.rest_lengths.copy()
    if len(scene.active):
        max_rest[n_springs + scene.active] *= 1.0 + scene.muscle_R[scene.active] * scene.A
    stretch_sq = (settings.stretch_limit * max_rest) ** 2
    # While the masses' bounding box has a diagonal within the tightest stretch limit, no edge
    # can be over-stretched, so the per-edge test is skipped.
    box_limit_sq = float(stretch_sq.min()) if check_stretch else math.inf
    (lo_x, lo_y), (hi_x, hi_y) = lo.tolist(), hi.tolist()

    pos = scene.positions
    com = masses @ pos
    start_com = (float(com[0]), float(com[1]))
    start_distance = goal.distance(*start_com)
    min_distance = start_distance
    max_height = start_com[1]
    cx, cy = start_com
    goal_time = blowup = blowup_time = None
    times, frames = ([0.0], [pos]) if settings.record else (None, None)

    step = 0
    try:
        world = engine.build(scene, settings.numerics)
        while step < n_steps:
            n = min(every, n_steps - step)
            world.advance(n, table[step : step + n].tolist() if table is not None else None)
            step += n
            t = step * dt
            pos = world.positions()
            if settings.record:
                times.append(t)
                frames.append(pos)
            # The bounding box decides the field test; NaN fails every comparison.
            x0, y0 = pos.min(axis=0).tolist()
            x1, y1 = pos.max(axis=0).tolist()
            if not (x0 >= lo_x and y0 >= lo_y and x1 <= hi_x and y1 <= hi_y):
                blowup = "left_field" if np.isfinite(pos).all() else "non_finite"
            elif (x1 - x0) ** 2 + (y1 - y0) ** 2 > box_limit_sq:
                d = pos[ej] - pos[ei]
                if (np.einsum("ij,ij->i", d, d) > stretch_sq).any():
                    blowup = "stretch"
            if blowup:
                blowup_time = t
                break
            cx, cy = (masses @ pos).tolist()
            max_height = max(max_height, cy)
            dist = goal.distance(cx, cy)
            min_distance = min(min_distance, dist)
            if dist == 0.0:
                goal_time = t
                break
    except Exception:  # noqa: BLE001 - an engine failure is a blow-up, never an exception
        blowup, blowup_time = "engine_error", step * dt

    final = (math.nan, math.nan) if blowup else (cx, cy)
    return TrialResult(
        trial_time=trial_time,
        duration=step * dt,
        steps=step,
        start_com=start_com,
        final_com=final,
        max_com_height=max_height,
        start_goal_distance=start_distance,
        min_goal_distance=min_distance,
        goal_time=goal_time,
        blowup=blowup,
        blowup_time=blowup_time,
        aliased=is_aliased(scene.T, dt) and len(scene.active) > 0,
        times=np.array(times) if settings.record else None,
        trajectory=np.stack(frames) if settings.record else None,
    )
