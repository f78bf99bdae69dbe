"""Animations of one trial (GIF, MP4 when ffmpeg is installed) and `render_run`, which renders a
run folder's champion.

A `Replay` bundles what every renderer needs: the morphology, its parameters, the recorded
trial and its fitness terms. Frames are drawn with pillow (imported lazily) in the colours of
`draw`, through the world-to-pixel transform of `View`, which the HTML player uses too.
"""

from __future__ import annotations

import io
import json
import math
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import draw, fitness
from .engines import Numerics
from .genome import Parameters
from .morphology import Morphology, from_data
from .report import atomic_write, parameters_from_best
from .scene import Scene, build_scene
from .trial import TrialResult, TrialSettings, run_trial

__all__ = ["FORMATS", "Replay", "View", "gif", "load_run", "mp4", "render", "render_run"]

#: Output formats of `render`, with their file suffix.
FORMATS = {"gif": ".gif", "mp4": ".mp4", "html": ".html", "strip": ".png"}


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
        return fitness.fitness(self.terms)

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
        trial = draw.record_trial(
            morphology, params, scoring.trial_time, scoring.engine, scoring.numerics
        )
        scored = run_trial(morphology, params, scoring)
        terms = fitness.terms(scored, morphology.environment.fitness)
        return cls(morphology, params, trial, terms, title or morphology.name, recorded_fitness)

    def caption(self) -> str:
        """Fitness line, e.g. "distance 0.937 x altitude 0.870 = 0.815"."""
        parts = " × ".join(f"{k} {v:.3f}" for k, v in self.terms.items())
        out = f"{parts} = {self.fitness:.3f}"
        if self.recorded_fitness is not None and abs(self.recorded_fitness - self.fitness) > 1e-9:
            out += f" (the run recorded {self.recorded_fitness:.3f})"
        return out


def load_run(run_dir: Path) -> Replay:
    """The champion of a run folder (run.json + best.json), re-simulated with the run's trial
    settings (engine, numerics, trial time, sampling)."""
    run_dir = Path(run_dir)
    try:
        run = json.loads((run_dir / "run.json").read_text())
        best = json.loads((run_dir / "best.json").read_text())
    except FileNotFoundError as e:
        missing = Path(e.filename).name
        raise ValueError(f"{run_dir}: not a morpho run folder (no {missing})") from None
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{run_dir}: cannot read the run ({e})") from None
    try:
        morphology = from_data(run["morphology"], str(run_dir / "run.json"))
        params = parameters_from_best(best, morphology)
        trial = run["trial"]
        scoring = TrialSettings(
            engine=trial["engine"],
            numerics=Numerics(**trial["numerics"]),
            trial_time=float(trial["trial_time"]),
            sample_interval=float(trial["sample_interval"]),
            stretch_limit=float(trial["stretch_limit"]),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{run_dir}: not a morpho run folder ({e!r})") from None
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


def _frames(replay: Replay, width: int, height: int, fps: float, speed: float):
    """Yield pillow RGB images of the trial at `fps` frames per second of playback."""
    from PIL import Image, ImageDraw

    scene = replay.scene
    trial = replay.trial
    traj = trial.trajectory
    ok = np.isfinite(traj).all(axis=(1, 2))
    n = int(np.argmin(ok)) if not ok.all() else len(ok)
    view = View.fit(scene, traj[:n], width, height)
    w = scene.masses / scene.masses.sum()
    com_px = view.px(np.einsum("m,nmd->nd", w, traj[:n]))
    t_end = float(trial.times[n - 1])
    n_frames = max(1, math.floor(t_end * fps / speed) + 1)
    sample_times = trial.times[:n]
    e = scene.edges
    ns = scene.n_springs
    goal_px = view.px(
        np.array([[scene.goal.x_min, scene.goal.y_max], [scene.goal.x_max, scene.goal.y_min]])
    )
    floor_y = view.px(np.array([0.0, 0.0]))[1]
    caption = replay.caption().replace("×", "x")  # pillow's default font has no "×"
    for f in range(n_frames):
        t = min(f * speed / fps, t_end)
        i = int(np.clip(np.searchsorted(sample_times, t - 1e-9), 0, n - 1))
        pos = traj[i]
        p = view.px(pos)
        img = Image.new("RGB", (width, height), (255, 255, 255))
        d = ImageDraw.Draw(img)
        (gx0, gy0), (gx1, gy1) = goal_px
        d.rectangle([gx0, max(gy0, -1), gx1, min(gy1, height + 1)], fill=(215, 240, 215))
        if scene.floor:
            d.rectangle([0, floor_y, width, height], fill=(225, 215, 200))
            d.line([0, floor_y, width, floor_y], fill=draw.FLOOR_COLOUR, width=2)
        if i > 0:
            d.line([tuple(c) for c in com_px[: i + 1]], fill=(60, 60, 60), width=1)
        for a, b in e[:ns]:
            d.line([tuple(p[a]), tuple(p[b])], fill=draw.SPRING_COLOUR, width=1)
        colours = draw.muscle_colours(draw.muscle_strain(scene, pos)).round().astype(int)
        lw = max(2, round(0.02 * view.scale))
        for (a, b), c in zip(e[ns:], colours, strict=True):
            d.line([tuple(p[a]), tuple(p[b])], fill=tuple(c), width=lw)
        for (x, y), r in zip(p, scene.radii * view.scale, strict=True):
            r = max(r, 2.0)
            d.ellipse([x - r, y - r, x + r, y + r], fill=draw.MASS_COLOUR)
        cx, cy = com_px[i]
        d.line([cx - 5, cy - 5, cx + 5, cy + 5], fill=(0, 0, 0), width=2)
        d.line([cx - 5, cy + 5, cx + 5, cy - 5], fill=(0, 0, 0), width=2)
        d.text((8, 6), f"t = {sample_times[i]:6.2f} s", fill=(0, 0, 0))
        d.text((8, 20), caption, fill=(0, 0, 0))
        d.text((8, 34), replay.title, fill=(90, 90, 90))
        yield img


def gif(
    replay: Replay,
    path: Path,
    *,
    width: int = 640,
    height: int = 320,
    fps: float = 15.0,
    speed: float = 1.0,
) -> None:
    """Write an animated GIF of the trial (`speed` x real time)."""
    frames = list(_frames(replay, width, height, fps, speed))
    buf = io.BytesIO()
    frames[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=round(1000 / fps),
        loop=0,
        optimize=False,
    )
    atomic_write(Path(path), buf.getvalue())


def mp4(
    replay: Replay,
    path: Path,
    *,
    width: int = 960,
    height: int = 480,
    fps: float = 30.0,
    speed: float = 1.0,
) -> None:
    """Write an H.264 MP4 of the trial; needs the `ffmpeg` program."""
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise ValueError("MP4 needs the ffmpeg program, which is not installed; use --format gif")
    path = Path(path)
    width, height = width // 2 * 2, height // 2 * 2
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".mp4")
    os.close(fd)
    cmd = [
        ffmpeg,
        "-loglevel",
        "error",
        "-y",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgb24",
        "-s",
        f"{width}x{height}",
        "-r",
        str(fps),
        "-i",
        "-",
        "-pix_fmt",
        "yuv420p",
        "-vcodec",
        "libx264",
        tmp,
    ]
    try:
        with subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
            for img in _frames(replay, width, height, fps, speed):
                proc.stdin.write(img.tobytes())
            proc.stdin.close()
            err = proc.stderr.read().decode(errors="replace")
        if proc.returncode:
            raise ValueError(f"ffmpeg failed: {err.strip().splitlines()[-1:] or proc.returncode}")
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def render(
    replay: Replay, path: Path, fmt: str, *, speed: float = 1.0, reference: bool = True
) -> Path:
    """Write `replay` in format `fmt` (a key of `FORMATS`) to `path`; return the path."""
    path = Path(path)
    if fmt == "gif":
        gif(replay, path, speed=speed)
    elif fmt == "mp4":
        mp4(replay, path, speed=speed)
    elif fmt == "strip":
        from . import behaviour

        label = behaviour.classify(behaviour.describe(replay.morphology, replay.trial))
        draw.film_strip(
            replay.morphology,
            replay.params,
            path,
            trial=replay.trial,
            title=f"{replay.title} — {replay.caption()} — {label}",
        )
    elif fmt == "html":
        from . import player

        player.write(replay, path, reference=reference)
    else:
        raise ValueError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    return path


def render_run(
    run_dir: Path, formats: tuple[str, ...] = ("gif", "strip", "html"), *, speed: float = 1.0
) -> dict[str, Path]:
    """Render a run folder's champion into the folder as champion.gif / champion.mp4 /
    champion.html / champion_strip.png; return format -> path."""
    run_dir = Path(run_dir)
    replay = load_run(run_dir)
    names = {
        "gif": "champion.gif",
        "mp4": "champion.mp4",
        "html": "champion.html",
        "strip": "champion_strip.png",
    }
    return {f: render(replay, run_dir / names[f], f, speed=speed) for f in formats}
