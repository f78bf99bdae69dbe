"""`morpho reproduce`: the paper's experiments over several seeds, with a report."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Annotated

import typer

from ..evaluate import default_workers
from ..experiments import EXPERIMENTS
from ..reproduce import ReproduceSettings
from ..reproduce import reproduce as run_reproduce
from ._common import (
    EngineOpt,
    GenerationsOpt,
    PopulationOpt,
    QuietOpt,
    SchedulerOpt,
    TrialTimeOpt,
    UserError,
    default_of,
    default_text,
    engine_name,
    given,
    guard,
    prepare_out_folder,
    progress_bar,
)

__all__ = ["register"]


def _experiments(text: str) -> tuple[int, ...]:
    try:
        out = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise UserError(f"--experiments {text!r}: expected numbers like 1,2,3,4") from None
    if not out or any(e not in EXPERIMENTS for e in out):
        raise UserError(f"--experiments {text!r}: choose among {', '.join(map(str, EXPERIMENTS))}")
    return out


def _holds_a_reproduction(out: Path) -> bool:
    """A folder of morpho's reproductions (runs of any engine, or of morpho <= 0.2's layout)."""
    return (
        (out / "summary.json").exists()
        or any(out.glob("*/exp*/seed*/result.json"))
        or any(out.glob("exp*/seed*/result.json"))
    )


def reproduce(
    experiments: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated experiments.  "
            + default_text(",".join(map(str, default_of(ReproduceSettings, "experiments"))))
        ),
    ] = None,
    seeds: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Runs (seeds 0..N-1) per experiment.  "
            + default_text(default_of(ReproduceSettings, "seeds")),
        ),
    ] = None,
    generations: GenerationsOpt = None,
    population: PopulationOpt = None,
    trial_time: TrialTimeOpt = None,
    engine: EngineOpt = None,
    workers: Annotated[
        int | None, typer.Option(min=1, help="Runs in parallel.  " + default_text("all cores"))
    ] = None,
    scheduler: SchedulerOpt = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Folder.  " + default_text("runs/reproduce-DATE")),
    ] = None,
    quiet: QuietOpt = False,
) -> None:
    """Run the paper's experiments over several seeds; report them beside the paper's results.

    Writes the run folders OUT/ENGINE/expN/seedS/ and OUT/report.md with figures, from every
    finished run of the same size in OUT: run again with another --engine (or more
    --experiments) into the same OUT and the report sets the engines side by side, claim by
    claim. Run again with the same --out and settings to continue an interrupted reproduction:
    finished runs are kept.

    Example (a quick look, not the paper's size): morpho reproduce --seeds 2 --generations 10
    --population 20 --trial-time 30 --out runs/repro
    """
    settings = ReproduceSettings(
        generations=generations,
        population=population,
        trial_time=trial_time,
        workers=workers or default_workers(),
        scheduler=scheduler,
        **given(
            experiments=None if experiments is None else _experiments(experiments),
            seeds=seeds,
            engine=engine_name(engine),
        ),
    )
    out = out or Path("runs") / f"reproduce-{datetime.now():%Y%m%d-%H%M%S}"
    prepare_out_folder(out, "reproduction", _holds_a_reproduction)
    if quiet:
        report = run_reproduce(settings, out, None)
    else:
        with progress_bar("runs") as progress:
            task = progress.add_task("reproduce", total=len(settings.experiments) * settings.seeds)
            report = run_reproduce(
                settings, out, lambda done, total: progress.update(task, completed=done)
            )
    typer.echo(f"wrote {report}")


def register(app: typer.Typer) -> None:
    """Add the command to the `morpho` app."""
    app.command()(guard(reproduce))
