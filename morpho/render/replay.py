"""What every renderer needs: a `Replay` (a recorded trial with its robot and fitness), the
run-folder reader `load_run`, `target` (what `morpho render TARGET` renders: a run folder or a
morphology), and `View`, the world-to-pixel transform of the animations and the HTML player.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import experiments
from .._files import read_json
from ..errors import InputError, OptionError
from ..fitness import fitness, score
from ..genome import Parameters, load_parameters
from ..morphology import Box, Morphology, from_data
from ..report import read_run_info, run_physics
from ..runfolder import check_kind
from ..scene import Scene, build_scene
from ..trial import RECORD_INTERVAL, TrialResult, TrialSettings, record_trial, run_scene, run_trial

__all__ = [
    "Replay",
    "Target",
    "View",
    "load_run",
    "record_scored",
    "run_morphology",
    "target",
]


@dataclass(frozen=True)
class Replay:
    """A recorded trial ready to be drawn."""

    morphology: Morphology
    params: Parameters
    trial: TrialResult
    terms: dict[str, float]
    title: str
    recorded_fitness: float | None = None  # what the run's best.json says, when replaying a run

    @property
    def scene(self) -> Scene:
        return build_scene(self.morphology, self.params)

    @property
    def fitness(self) -> float:
        return fitness(self.terms)

    @classmethod
    def run(
        cls,
        morphology: Morphology,
        params: Parameters | None = None,
        *,
        trial_time: float | None = None,
        scoring: TrialSettings | None = None,
        title: str | None = None,
        recorded_fitness: float | None = None,
    ) -> Replay:
        """Simulate `morphology` with `params` (default: the file's) and record it.

        The fitness terms come from the scored trial with `scoring` (default: the settings
        `morpho evolve` uses), sampled as a run samples it, because the terms are computed from
        the sampled state and so depend on the sampling interval. The recording (30 Hz) is the
        same simulation and ends where the scored trial ended (`record_scored`).
        """
        params = params or Parameters.of(morphology)
        scoring = scoring or TrialSettings(trial_time=trial_time)
        scored = run_trial(morphology, params, scoring)
        _, terms = score(scored, morphology.environment.fitness)
        trial = record_scored(morphology, params, scoring, scored)
        return cls(morphology, params, trial, terms, title or morphology.name, recorded_fitness)

    def caption(self) -> str:
        """Fitness line, e.g. "distance 0.937 x altitude 0.870 = 0.815"."""
        parts = " × ".join(f"{k} {v:.3f}" for k, v in self.terms.items())
        out = f"{parts} = {self.fitness:.3f}"
        if self.recorded_fitness is not None and abs(self.recorded_fitness - self.fitness) > 1e-9:
            out += f" (the run recorded {self.recorded_fitness:.3f})"
        return out


def record_scored(
    morphology: Morphology, params: Parameters, scoring: TrialSettings, scored: TrialResult
) -> TrialResult:
    """The trial `scored` (run with `scoring`) recorded at 30 Hz to its very end: the final
    frame is at `scored.duration` (the goal time when it reached the goal). The goal stops a
    trial at the first sample inside it, which at 30 Hz comes up to two frames before the
    scored 10 Hz sample; so the recording runs the same simulation with the goal out of reach
    for exactly the scored steps, and carries the scored trial's outcome (goal time, centre of
    mass, blow-up). The goal is no body: it changes no force, only when a trial stops."""
    scene = replace(build_scene(morphology, params), goal=_UNREACHABLE)
    settings = replace(scoring, record=True, sample_interval=RECORD_INTERVAL)
    recorded = run_scene(scene, scored.duration, settings) if scored.steps else None
    if recorded is None or recorded.times is None or recorded.trajectory is None:
        return record_trial(morphology, params, scoring)
    return replace(scored, times=recorded.times, trajectory=recorded.trajectory)


#: A goal no robot reaches (the empty box at infinity): its distance is always infinite.
_UNREACHABLE = Box.model_construct(x_min=math.inf, x_max=math.inf, y_min=-math.inf, y_max=math.inf)


def run_morphology(run_dir: Path) -> Morphology:
    """The morphology a run folder's run.json records (with the run's experiment applied);
    InputError naming the folder if it is not a run folder."""
    run_dir = Path(run_dir)
    for name in ("run.json", "best.json"):
        if not (run_dir / name).exists():
            raise InputError(f"{run_dir}: not a morpho run folder (no {name})")
    run = read_run_info(run_dir, required=True)
    try:
        return from_data(run["morphology"], str(run_dir / "run.json"))
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"{run_dir}: not a morpho run folder ({e})") from None


def load_run(run_dir: Path, scoring: TrialSettings | None = None) -> Replay:
    """The champion of a run folder (run.json + best.json), re-simulated with the run's trial
    settings (`report.run_physics`: engine, numerics, trial time, sampling), or with `scoring`
    when given."""
    run_dir = Path(run_dir)
    morphology = run_morphology(run_dir)
    best = read_json(run_dir / "best.json")
    scoring = scoring or run_physics(run_dir / "best.json").trial
    params = load_parameters(run_dir / "best.json", morphology)
    title = f"{morphology.name}, run {run_dir.name}, generation {best.get('generation')}"
    recorded = best.get("fitness")
    return Replay.run(
        morphology,
        params,
        scoring=scoring,
        title=title,
        recorded_fitness=float(recorded) if recorded is not None else None,
    )


@dataclass(frozen=True)
class Target:
    """What `morpho render TARGET` renders: a run folder's champion (`run`) or morphology
    `robot` with `params` (None: the file's own); `genome` is the best.json whose run's physics
    replay it (`report.replay_settings`), None for a morphology's own."""

    path: Path
    robot: Morphology
    params: Parameters | None
    genome: Path | None
    run: bool

    def replay(self, scoring: TrialSettings) -> Replay:
        """The target's trial, re-simulated with `scoring`."""
        if self.run:
            return load_run(self.path, scoring)
        return Replay.run(self.robot, self.params, scoring=scoring)


def target(name: str, genome: Path | None = None, experiment: int | None = None) -> Target:
    """The run folder `name` (an evolve run's: `runfolder.check_kind`; OptionError with a
    `genome` or an `experiment`, which apply to a morphology) or the morphology file (or bundled
    name) `name` with `experiment`'s preset and `genome`'s parameters."""
    path = Path(name)
    if path.is_dir():
        check_kind(path, "evolve", "morpho render")
        if genome or experiment:
            raise OptionError("--genome and --experiment apply to a morphology, not a run folder")
        return Target(path, run_morphology(path), None, path / "best.json", True)
    robot = experiments.load(name, experiment)
    params = None if genome is None else load_parameters(genome, robot)
    return Target(path, robot, params, genome, False)


@dataclass(frozen=True)
class View:
    """World [m] to pixel transform: px = (x - x0) * scale, py = height - (y - y0) * scale.

    Pixel (0, 0) is the top-left corner; `scale` is in pixels per metre.
    """

    x0: float
    y0: float
    scale: float
    width: int
    height: int

    @classmethod
    def fit(cls, scene: Scene, trajectory: np.ndarray, width: int, height: int) -> View:
        """A fixed camera showing the whole trajectory (and the goal's near edge when it is
        within reach), floor at the bottom, equal scale on both axes."""
        pts = trajectory[np.isfinite(trajectory).all(axis=(1, 2))].reshape(-1, 2)
        r = float(scene.radii.max())
        x_lo, x_hi = pts[:, 0].min() - r, pts[:, 0].max() + r
        goal = scene.goal
        if goal.x_min > x_hi and goal.x_min - x_hi < 0.5 * (x_hi - x_lo) + 1.0:
            x_hi = goal.x_min + 0.2
        if goal.x_max < x_lo and x_lo - goal.x_max < 0.5 * (x_hi - x_lo) + 1.0:
            x_lo = goal.x_max - 0.2
        y_lo = min(-0.1, pts[:, 1].min() - r) if scene.floor else pts[:, 1].min() - r
        y_hi = pts[:, 1].max() + r
        pad = 0.08 * max(x_hi - x_lo, y_hi - y_lo)
        x_lo, x_hi, y_hi = x_lo - pad, x_hi + pad, y_hi + pad + 0.25 * (y_hi - y_lo)
        scale = min(width / (x_hi - x_lo), height / (y_hi - y_lo))
        x0 = (x_lo + x_hi) / 2 - width / (2 * scale)
        return cls(float(x0), float(y_lo), float(scale), width, height)

    def px(self, xy: np.ndarray) -> np.ndarray:
        """Pixel coordinates of world points (..., 2)."""
        xy = np.asarray(xy, dtype=float)
        px = (xy[..., 0] - self.x0) * self.scale
        py = self.height - (xy[..., 1] - self.y0) * self.scale
        return np.stack([px, py], axis=-1)

    def as_dict(self) -> dict[str, float]:
        return {
            "x0": self.x0,
            "y0": self.y0,
            "scale": self.scale,
            "width": self.width,
            "height": self.height,
        }
