"""Rendering a trial: pictures (morphology drawings, film strips), animations (GIF, MP4) and the
offline HTML player, and `render_run`, which renders a run folder's champion; `target`,
`chosen_formats`, `output_paths` and `picture` are what `morpho render` and `morpho show` ask.

Modules: `replay` (a recorded trial with what every renderer needs, the run-folder reader and
the world-to-pixel `View`), `pictures` (matplotlib drawings; the colour conventions),
`video` (GIF and MP4 frames with pillow), `player` (the HTML page) and `gait` (footfall
diagram and centre-of-mass curves). matplotlib and pillow are
imported only when something is drawn.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from .. import behaviour
from ..errors import OptionError, SettingsError
from ..genome import Parameters
from ..morphology import Morphology
from ..runfolder import CHAMPION_FILES, check_out_file, check_output
from . import gait, pictures, player, video
from .replay import Replay, Target, View, load_run, target

__all__ = [
    "FORMATS",
    "RUN_FILES",
    "Replay",
    "Target",
    "View",
    "chosen_formats",
    "format_of",
    "load_run",
    "output_paths",
    "picture",
    "render",
    "render_run",
    "target",
]

#: Output formats of `render`, with their file suffix ("gait" before "strip": an output file
#: named *.png is a film strip unless the format is given).
FORMATS = {"gif": ".gif", "mp4": ".mp4", "html": ".html", "gait": ".png", "strip": ".png"}
#: The file `render_run` writes for each format (the run folder's list: `runfolder.RUN_FILES`).
RUN_FILES = CHAMPION_FILES


def format_of(path: Path) -> str | None:
    """The format a file named `path` is written in, by its suffix (`.png`: a film strip);
    None for a suffix of no format."""
    return {suffix: fmt for fmt, suffix in FORMATS.items()}.get(Path(path).suffix.lower())


def chosen_formats(fmt: str | None, out: Path | None, force: bool) -> tuple[str, ...]:
    """The formats `morpho render` writes: `fmt` (None: not given), else --out `out`'s by its
    suffix, else every format (`RUN_FILES`); `out` is checked first (a suffix of `fmt`, an
    existing folder, `runfolder.check_output`): one line (OptionError, RunFolderError)."""
    if out is not None:
        fmt = fmt or format_of(out)
        if fmt is None:
            raise OptionError(f"--out {out}: cannot tell the format from the suffix; add --format")
        check_out_file(out, (FORMATS[fmt],))
        check_output(out, force)
    return (fmt,) if fmt else tuple(RUN_FILES)


def output_paths(
    target: Path, formats: tuple[str, ...], out: Path | None = None, run: bool = False
) -> dict[str, Path]:
    """Where each of `formats` is written: `out` when given; else into the run folder `target`
    (`run`) as its champion files (`RUN_FILES`), or for the morphology file `target` as
    NAME.gif, NAME.mp4, NAME.html, NAME_strip.png and NAME_gait.png in the working folder."""
    if run:
        return {f: out or Path(target) / RUN_FILES[f] for f in formats}
    stem = Path(target).name.removesuffix(".json")
    return {
        f: out or Path(f"{stem}{'_' + f if f in ('strip', 'gait') else ''}{FORMATS[f]}")
        for f in formats
    }


def picture(
    name: str, robot: Morphology, params: Parameters | None, out: Path | None, force: bool
) -> Path:
    """`morpho show`'s drawing of `robot` (with `params`: of that genome) into `out`, a PNG
    (default: NAME.png in the working folder, for the file `name`; a given one is checked by
    `runfolder.check_output`); its path."""
    path = out or Path(f"{Path(name).name.removesuffix('.json')}.png")
    check_out_file(path, (".png",))
    if out is not None:
        check_output(path, force)
    if params is None:
        pictures.show(robot, path, params)
    else:
        pictures.show_genome(robot, params, path)
    return path


def render(
    replay: Replay,
    path: Path,
    fmt: str,
    *,
    speed: float | None = None,
    reference: bool = True,
    progress: video.Progress | None = None,
) -> Path:
    """Write `replay` in format `fmt` (a key of `FORMATS`) to `path`; return the path.

    GIF and MP4 play at `speed` x real time (None: `video.playback_speed`, about
    `video.TARGET_DURATION` seconds long) and report each frame to `progress(done, total)`."""
    path = Path(path)
    if fmt == "gif":
        video.gif(replay, path, speed=speed, progress=progress)
    elif fmt == "mp4":
        video.mp4(replay, path, speed=speed, progress=progress)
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
    elif fmt == "gait":
        gait.gait_picture(replay.morphology, replay.trial, path, replay.title)
    else:
        raise SettingsError(f"format: unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    return path


def render_run(
    run_dir: Path,
    formats: tuple[str, ...] = ("gif", "strip", "html", "mp4", "gait"),
    *,
    speed: float | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> dict[str, Path]:
    """Render a run folder's champion into the folder (`RUN_FILES`), re-simulated with the
    run's trial settings; return format -> path. `progress(format, done, total)` is called
    per frame of an animation."""
    run_dir = Path(run_dir)
    replay = load_run(run_dir)
    out = {}
    for f in formats:
        report = (lambda done, total, f=f: progress(f, done, total)) if progress else None
        out[f] = render(replay, run_dir / RUN_FILES[f], f, speed=speed, progress=report)
    return out
