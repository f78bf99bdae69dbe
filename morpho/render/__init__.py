"""Rendering a trial: pictures (morphology drawings, film strips), animations (GIF, MP4) and the
offline HTML player, and `render_run`, which renders a run folder's champion.

Modules: `replay` (a recorded trial with what every renderer needs, the run-folder reader and
the world-to-pixel `View`), `pictures` (matplotlib drawings; the colour conventions),
`video` (GIF and MP4 frames with pillow) and `player` (the HTML page). matplotlib and pillow are
imported only when something is drawn.
"""

from __future__ import annotations

from pathlib import Path

from .. import behaviour
from ..errors import SettingsError
from . import pictures, player, video
from .replay import Replay, View, load_run

__all__ = ["FORMATS", "Replay", "View", "load_run", "render", "render_run"]

#: Output formats of `render`, with their file suffix.
FORMATS = {"gif": ".gif", "mp4": ".mp4", "html": ".html", "strip": ".png"}


def render(
    replay: Replay, path: Path, fmt: str, *, speed: float = 1.0, reference: bool = True
) -> Path:
    """Write `replay` in format `fmt` (a key of `FORMATS`) to `path`; return the path."""
    path = Path(path)
    if fmt == "gif":
        video.gif(replay, path, speed=speed)
    elif fmt == "mp4":
        video.mp4(replay, path, speed=speed)
    elif fmt == "strip":
        trial = replay.trial
        try:
            label = behaviour.classify(behaviour.describe(replay.morphology, trial))
        except ValueError:  # fewer than two finite samples: it blew up at once
            label = "blowup"
        if trial.blowup:
            label += f" (blew up at t={trial.blowup_time or 0:.2f} s: {trial.blowup})"
        pictures.film_strip(
            replay.morphology,
            replay.params,
            path,
            trial=replay.trial,
            title=f"{replay.title} — {replay.caption()} — {label}",
        )
    elif fmt == "html":
        player.write(replay, path, reference=reference)
    else:
        raise SettingsError(f"format: unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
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
