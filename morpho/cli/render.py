"""Commands that show what evolved: `show` (a morphology) and `render` (a trial or a run)."""

from __future__ import annotations

import inspect
import shutil
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from .. import render as rendering
from ..errors import DependencyMissing
from ._common import (
    ExperimentOpt,
    GenomeOpt,
    MorphologyArg,
    TrialTimeOpt,
    UserError,
    check_out_file,
    default_text,
    experiment_number,
    given,
    guard,
    load,
    read_genome,
)

__all__ = ["register"]

OutOpt = Annotated[Path | None, typer.Option("--out", "-o", help="Output file.")]
#: The choices of --format.
FormatChoice = Enum("FormatChoice", {f: f for f in rendering.FORMATS}, type=str)  # type: ignore[misc]


def show(
    morphology: MorphologyArg,
    out: OutOpt = None,
    genome: GenomeOpt = None,
    experiment: ExperimentOpt = None,
) -> None:
    """Draw a morphology: numbered masses, springs, muscles, floor, field and goal.

    Masses carry their ids from the file, muscles m1..mN in the order of phi_i, R_i. With
    --genome, draws the genome instead: each muscle's phase and amplitude on the robot and
    on a polar chart, k, T and A in the title. Writes NAME.png (or --out).

    Example: morpho show morphologies/quadruped.json -o quadruped.png
    """
    robot = load(morphology, experiment_number(experiment))
    params = read_genome(genome, robot)
    out = out or Path(f"{Path(morphology).name.removesuffix('.json')}.png")
    check_out_file(out, (".png",))
    if params is None:
        rendering.pictures.show(robot, out, params)
    else:
        rendering.pictures.show_genome(robot, params, out)
    typer.echo(f"wrote {out}")


def render(
    target: Annotated[
        str, typer.Argument(help="A run folder, or a morphology file (or bundled name).")
    ],
    genome: GenomeOpt = None,
    experiment: ExperimentOpt = None,
    trial_time: TrialTimeOpt = None,
    out: OutOpt = None,
    fmt_choice: Annotated[
        FormatChoice | None,
        typer.Option(
            "--format",
            "-f",
            help="gif, mp4 (needs ffmpeg), html (player) or strip (film-strip PNG).  "
            + default_text("from --out's suffix, or every format when --out is not given"),
        ),
    ] = None,
    speed: Annotated[
        float | None,
        typer.Option(
            min=0.01,
            help="Playback speed of GIF/MP4.  "
            + default_text(
                f"{inspect.signature(rendering.render_run).parameters['speed'].default:g}"
            ),
        ),
    ] = None,
) -> None:
    """Render a trial: animated GIF (MP4 with ffmpeg), film strip, HTML player.

    A run folder renders its champion into the folder (champion.gif, champion_strip.png,
    champion.html, champion.mp4 when ffmpeg is present).

    Example: morpho render runs/try; morpho render quadruped --genome runs/try/best.json -o a.gif
    """
    formats = rendering.FORMATS
    fmt = None if fmt_choice is None else fmt_choice.value
    if out is not None:
        fmt = fmt or {v: k for k, v in formats.items()}.get(out.suffix.lower())
        if fmt is None:
            raise UserError(f"--out {out}: cannot tell the format from the suffix; add --format")
        check_out_file(out, (formats[fmt],))
    ffmpeg = shutil.which("ffmpeg") is not None
    chosen = (fmt,) if fmt else ("gif", "strip", "html") + (("mp4",) if ffmpeg else ())
    if fmt == "mp4" and not ffmpeg:
        raise DependencyMissing("--format mp4 needs the ffmpeg program, which is not installed")
    playback = given(speed=speed)
    run_dir = Path(target)
    if run_dir.is_dir():
        if genome or experiment or trial_time:
            raise UserError(
                "--genome, --experiment and --trial-time apply to a morphology, not a run folder"
            )
        if out is None:
            for f, path in rendering.render_run(run_dir, chosen, **playback).items():
                typer.echo(f"wrote {path} ({f})")
            return
        replay = rendering.load_run(run_dir)
    else:
        robot = load(target, experiment_number(experiment))
        replay = rendering.Replay.run(robot, read_genome(genome, robot), trial_time=trial_time)
    stem = Path(target).name.removesuffix(".json")
    for f in chosen:
        path = out or Path(f"{stem}{'_strip' if f == 'strip' else ''}{formats[f]}")
        rendering.render(replay, path, f, **playback)
        typer.echo(f"wrote {path} ({f})")


def register(app: typer.Typer) -> None:
    """Add the commands to the `morpho` app."""
    app.command()(guard(show))
    app.command()(guard(render))
