"""Commands that show what evolved: `show` (a morphology) and `render` (a trial or a run)."""

from __future__ import annotations

from contextlib import nullcontext
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from .. import render as rendering
from ..experiments import load
from ..render import video
from . import options as opt
from ._common import experiment_number, guard, progress_bar, read_genome, replay_settings

__all__ = ["render", "show"]

OutOpt = Annotated[Path | None, opt.out_option("Output file.")]
ForceOpt = Annotated[
    bool, typer.Option(help="Replace --out if it exists, or write it inside a run folder.")
]
#: The choices of --format.
FormatChoice = Enum("FormatChoice", {f: f for f in rendering.FORMATS}, type=str)  # type: ignore[misc]


@guard
def show(
    morphology: opt.MorphologyArg,
    out: OutOpt = None,
    genome: opt.Genome = None,
    experiment: opt.Experiment = None,
    force: ForceOpt = False,
) -> None:
    """Draw a morphology: numbered masses, springs, muscles, floor, field and goal.

    Masses carry their ids from the file, muscles m1..mN in the order of phi_i, R_i. With
    --genome, draws the genome instead: each muscle's phase and amplitude on the robot and
    on a polar chart, k, T and A in the title. Writes NAME.png (or --out).

    Example: morpho show morphologies/quadruped.json -o quadruped.png
    """
    robot = load(morphology, experiment_number(experiment))
    params = read_genome(genome, robot)
    out = rendering.picture(morphology, robot, params, out, force)
    typer.echo(f"wrote {out}")


@guard
def render(
    target: Annotated[
        str, typer.Argument(help="A run folder, or a morphology file (or bundled name).")
    ],
    genome: opt.Genome = None,
    experiment: opt.Experiment = None,
    trial_time: opt.TrialTime = None,
    engine: opt.Engine = None,
    dt: opt.Dt = None,
    out: OutOpt = None,
    fmt_choice: Annotated[
        FormatChoice | None,
        typer.Option(
            "--format",
            "-f",
            help="gif, mp4, html (player), strip (film-strip PNG) or gait (footfall diagram and "
            "centre-of-mass curves, PNG).  "
            + opt.default_text(
                "from --out's suffix (.png: strip), or every format when --out is not given"
            ),
        ),
    ] = None,
    speed: Annotated[
        float | None,
        typer.Option(
            min=0.01,
            help="Playback speed of GIF/MP4.  "
            + opt.default_text(
                f"real time up to {video.TARGET_DURATION:g} s, else the smallest whole "
                f"speed-up that fits the trial into {video.TARGET_DURATION:g} s"
            ),
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    force: ForceOpt = False,
) -> None:
    """Render a trial: animated GIF and MP4, film strip, HTML player.

    A run folder renders its champion into the folder (champion.gif, champion_strip.png,
    champion.html, champion.mp4, champion_gait.png), with the run's engine, time step and
    trial time. A genome from a run (--genome RUN/best.json) is replayed with that run's
    settings too; --engine, --dt and --trial-time change them, with a warning.

    Example: morpho render runs/try; morpho render quadruped --genome runs/try/best.json -o a.gif
    """
    chosen = rendering.chosen_formats(fmt_choice and fmt_choice.value, out, force)
    what = rendering.target(target, genome, experiment_number(experiment))
    scoring = replay_settings(what.genome, what.robot, engine, dt, trial_time).trial
    replay = what.replay(scoring)
    paths = rendering.output_paths(what.path, chosen, out, run=what.run)
    bars = nullcontext(None) if quiet else progress_bar("{task.description}")  # per file
    with bars as progress:
        for f, path in paths.items():
            task = progress.add_task(path.name, total=None) if progress else None

            def report(done: int, total: int, task=task) -> None:
                if progress:
                    progress.update(task, completed=done, total=total)

            rendering.render(replay, path, f, speed=speed, progress=report)
            if progress and progress.tasks[-1].total is None:  # no frames: strip or player
                progress.update(task, total=1, completed=1)
    for f, path in paths.items():
        typer.echo(f"wrote {path} ({f})")
