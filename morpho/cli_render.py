"""Commands that show what evolved: `show`, `render` and `reproduce` (added to `morpho.cli`)."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Annotated

import typer

from .cli import (
    ExperimentOpt,
    GenerationsOpt,
    GenomeOpt,
    PopulationOpt,
    TrialTimeOpt,
    UserError,
    _guard,
    _load,
    progress_bar,
    read_genome,
)
from .experiments import EXPERIMENTS

__all__ = ["register"]

OutOpt = Annotated[Path | None, typer.Option("--out", "-o", help="Output file.")]


def _check_out(out: Path, suffixes: tuple[str, ...]) -> None:
    if out.suffix.lower() not in suffixes:
        raise UserError(f"--out {out}: expected a file ending in {' or '.join(suffixes)}")
    if out.is_dir():
        raise UserError(f"--out {out}: is a folder")
    if not out.parent.is_dir():
        raise UserError(f"--out {out}: folder {out.parent} does not exist")


def show(
    morphology: Annotated[str, typer.Argument(help="Morphology file, or a bundled name.")],
    out: OutOpt = None,
    genome: GenomeOpt = None,
    experiment: ExperimentOpt = None,
) -> None:
    """Draw a morphology: numbered masses, springs, muscles, floor, field and goal.

    Masses carry their ids from the file, muscles m1..mN in the order of phi_i, R_i.
    Writes NAME.png (or --out).

    Example: morpho show morphologies/quadruped.json -o quadruped.png
    """
    from .draw import show as draw_show

    robot = _load(morphology, experiment)
    params = read_genome(genome, robot)
    out = out or Path(f"{Path(morphology).name.removesuffix('.json')}.png")
    _check_out(out, (".png",))
    draw_show(robot, out, params)
    typer.echo(f"wrote {out}")


def render(
    target: Annotated[
        str, typer.Argument(help="A run folder, or a morphology file (or bundled name).")
    ],
    genome: GenomeOpt = None,
    experiment: ExperimentOpt = None,
    trial_time: TrialTimeOpt = None,
    out: OutOpt = None,
    fmt: Annotated[
        str | None,
        typer.Option(
            "--format",
            "-f",
            help="gif, mp4 (needs ffmpeg), html (player) or strip (film-strip PNG); "
            "default: from --out's suffix, or every format when --out is not given.",
        ),
    ] = None,
    speed: Annotated[float, typer.Option(min=0.01, help="Playback speed of GIF/MP4.")] = 1.0,
) -> None:
    """Render a trial: animated GIF (MP4 with ffmpeg), film strip, HTML player.

    A run folder renders its champion into the folder (champion.gif, champion_strip.png,
    champion.html, champion.mp4 when ffmpeg is present).

    Example: morpho render runs/try; morpho render quadruped --genome runs/try/best.json -o a.gif
    """
    from . import animate

    by_suffix = {v: k for k, v in animate.FORMATS.items()}
    if fmt is not None and fmt not in animate.FORMATS:
        raise UserError(
            f"--format: unknown format {fmt!r}; choose one of {', '.join(animate.FORMATS)}"
        )
    if out is not None:
        fmt = fmt or by_suffix.get(out.suffix.lower())
        if fmt is None:
            raise UserError(f"--out {out}: cannot tell the format from the suffix; add --format")
        _check_out(out, (animate.FORMATS[fmt],))
    formats = (
        (fmt,) if fmt else ("gif", "strip", "html") + (("mp4",) if shutil.which("ffmpeg") else ())
    )
    if fmt == "mp4" and not shutil.which("ffmpeg"):
        raise UserError("--format mp4 needs the ffmpeg program, which is not installed")

    run_dir = Path(target)
    if run_dir.is_dir():
        if genome or experiment or trial_time:
            raise UserError(
                "--genome, --experiment and --trial-time apply to a morphology, not a run folder"
            )
        if out is None:
            for f, path in animate.render_run(run_dir, formats, speed=speed).items():
                typer.echo(f"wrote {path} ({f})")
            return
        replay = animate.load_run(run_dir)
    else:
        robot = _load(target, experiment)
        replay = animate.Replay.run(robot, read_genome(genome, robot), trial_time=trial_time)
    stem = Path(target).name.removesuffix(".json")
    for f in formats:
        path = out or Path(f"{stem}{'_strip' if f == 'strip' else ''}{animate.FORMATS[f]}")
        animate.render(replay, path, f, speed=speed)
        typer.echo(f"wrote {path} ({f})")


def _experiments(text: str) -> tuple[int, ...]:
    try:
        out = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise UserError(f"--experiments {text!r}: expected numbers like 1,2,3,4") from None
    if not out or any(e not in EXPERIMENTS for e in out):
        raise UserError(f"--experiments {text!r}: choose among {', '.join(map(str, EXPERIMENTS))}")
    return out


def reproduce(
    experiments: Annotated[str, typer.Option(help="Comma-separated experiments.")] = "1,2,3,4",
    seeds: Annotated[int, typer.Option(min=1, help="Runs (seeds 0..N-1) per experiment.")] = 5,
    generations: GenerationsOpt = None,
    population: PopulationOpt = None,
    trial_time: TrialTimeOpt = None,
    workers: Annotated[
        int | None, typer.Option(min=1, help="Runs in parallel (default: all cores).")
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(help="Evaluate on a Dask cluster, e.g. tcp://HOST:8786 (needs morpho[dask])."),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Folder (default: runs/reproduce-DATE).")
    ] = None,
) -> None:
    """Run the paper's experiments over several seeds; report them beside the paper's results.

    Writes OUT/report.md with figures, and the run folders OUT/expN/seedS/. Run again with
    the same --out and settings to continue an interrupted reproduction: finished runs are kept.

    Example (a quick look, not the paper's size): morpho reproduce --seeds 2 --generations 10
    --population 20 --trial-time 30 --out runs/repro
    """
    from datetime import datetime

    from .evaluate import default_workers
    from .reproduce import ReproduceSettings
    from .reproduce import reproduce as run_reproduce

    settings = ReproduceSettings(
        experiments=_experiments(experiments),
        seeds=seeds,
        generations=generations,
        population=population,
        trial_time=trial_time,
        workers=workers or default_workers(),
        scheduler=scheduler,
    )
    out = out or Path("runs") / f"reproduce-{datetime.now():%Y%m%d-%H%M%S}"
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    ours = (out / "summary.json").exists() or any(out.glob("exp*/seed*/result.json"))
    if out.is_dir() and any(out.iterdir()) and not ours:
        raise UserError(f"--out {out}: folder is not empty and holds no reproduction")
    with progress_bar("runs") as progress:
        task = progress.add_task("reproduce", total=len(settings.experiments) * seeds)
        report = run_reproduce(
            settings, out, lambda done, total: progress.update(task, completed=done)
        )
    typer.echo(f"wrote {report}")


def register(app: typer.Typer) -> None:
    """Add the commands to the `morpho` app."""
    app.command()(_guard(show))
    app.command()(_guard(render))
    app.command()(_guard(reproduce))
