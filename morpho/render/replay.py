"""What every renderer needs: a `Replay` (a recorded trial with its robot and fitness), the
run-folder reader `load_run`, and `View`, the world-to-pixel transform of the animations and the
HTML player.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._files import read_json
from ..errors import InputError
from ..fitness import fitness, score
from ..genome import Parameters, load_parameters
from ..morphology import Morphology, from_data
from ..report import read_run_info
from ..scene import Scene, build_scene
from ..trial import TrialResult, TrialSettings, record_trial, run_trial

__all__ = ["Replay", "View", "load_run", "run_trial_settings"]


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

        The fitness terms come from a second, unrecorded trial with `scoring` (default: the
        settings `morpho evolve` uses), because the terms are computed from the sampled state
        and so depend on the sampling interval; the recording samples at 30 Hz.
        """
        params = params or Parameters.of(morphology)
        scoring = scoring or TrialSettings(trial_time=trial_time)
        trial = record_trial(morphology, params, scoring)
        _, terms = score(run_trial(morphology, params, scoring), morphology.environment.fitness)
        return cls(morphology, params, trial, terms, title or morphology.name, recorded_fitness)

    def caption(self) -> str:
        """Fitness line, e.g. "distance 0.937 x altitude 0.870 = 0.815"."""
        parts = " × ".join(f"{k} {v:.3f}" for k, v in self.terms.items())
        out = f"{parts} = {self.fitness:.3f}"
        if self.recorded_fitness is not None and abs(self.recorded_fitness - self.fitness) > 1e-9:
            out += f" (the run recorded {self.recorded_fitness:.3f})"
        return out


def run_trial_settings(run_dir: Path) -> TrialSettings:
    """The trial settings a run evolved with (engine, numerics, trial time, sampling), from its
    run.json; InputError naming the file if it has none or they do not read."""
    path = Path(run_dir) / "run.json"
    if not path.exists():
        raise InputError(f"{path}: no such file (not a morpho run folder)")
    try:
        return TrialSettings.from_json(read_run_info(run_dir, required=True)["trial"])
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"{path}: $.trial: not the trial settings of a run ({e})") from None


def load_run(run_dir: Path, scoring: TrialSettings | None = None) -> Replay:
    """The champion of a run folder (run.json + best.json), re-simulated with the run's trial
    settings (engine, numerics, trial time, sampling), or with `scoring` when given."""
    run_dir = Path(run_dir)
    for name in ("run.json", "best.json"):
        if not (run_dir / name).exists():
            raise InputError(f"{run_dir}: not a morpho run folder (no {name})")
    run = read_run_info(run_dir, required=True)
    best = read_json(run_dir / "best.json")
    try:
        morphology = from_data(run["morphology"], str(run_dir / "run.json"))
        params = load_parameters(run_dir / "best.json", morphology)
        scoring = scoring or TrialSettings.from_json(run["trial"])
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"{run_dir}: not a morpho run folder ({e})") from None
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
