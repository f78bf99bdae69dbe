"""`morpho reproduce`: the paper's experiments over several seeds, with a report."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .._settings import default_of
from ..apps.reproduce import ReproduceSettings, claim_folder, start_line
from ..apps.reproduce import reproduce as run_reproduce
from ..engines import Numerics
from ..evaluate import default_workers
from ..report import check_trial_time
from ..runfolder import locked, sigterm_interrupts
from . import options as opt
from ._common import UserError, engine_name, given, guard, renamed_option, report_runs

__all__ = ["reproduce"]


def _experiments(text: str) -> tuple[int, ...]:
    """1,3 -> (1, 3); an empty part (1,,2) or one not a number refused (which numbers are
    experiments is `ReproduceSettings`' to check)."""
    parts = [part.strip() for part in text.split(",")]
    if not all(part.isdecimal() and part.isascii() for part in parts):
        raise UserError(f"--experiments {text!r}: expected numbers like 1,2,3,4")
    return tuple(map(int, parts))


@guard
def reproduce(
    robot: opt.MaybeMorphologyArg = None,
    experiments: Annotated[
        str | None,
        typer.Option(
            "--experiments",
            "--experiment",
            "-e",
            help="Comma-separated experiments (also -e/--experiment, as evolve spells it: "
            "-e 3 or -e 3,4).  "
            + opt.default_text(",".join(map(str, default_of(ReproduceSettings, "experiments")))),
        ),
    ] = None,
    seeds: Annotated[int | None, opt.setting(ReproduceSettings, "seeds")] = None,
    generations: opt.Generations = None,
    population: opt.Population = None,
    trial_time: opt.TrialTime = None,
    engine: opt.Engine = None,
    parallel_runs: opt.ParallelRuns = None,
    workers: Annotated[int | None, typer.Option(min=1, hidden=True)] = None,
    scheduler: opt.Scheduler = None,
    out: Annotated[Path | None, opt.out_option("Folder.", "runs/reproduce-DATE")] = None,
    quiet: opt.Quiet = False,
) -> None:
    """Run the paper's experiments over several seeds; report them beside the paper's results.

    Writes the run folders OUT/ENGINE/expN/seedS/ and OUT/report.md with figures, from every
    finished run of the same size in OUT: run again with another --engine (or more
    --experiments) into the same OUT and the report sets the engines side by side, claim by
    claim. Run again with the same --out and settings to continue an interrupted reproduction:
    finished runs are kept.

    A folder holding a finished run of another size is refused (one line), never replaced.
    Piped, it prints a start line and one line per finished run.

    ROBOT is the bundled quadruped unless named: `morpho reproduce quadruped_low` reproduces the
    paper on the study's low, long quadruped (docs/study/).

    Example (a quick look, not the paper's size): morpho reproduce --seeds 2 --generations 10
    --population 20 --trial-time 30 --out runs/repro
    """
    check_trial_time(trial_time, Numerics().dt)
    settings = ReproduceSettings(
        generations=generations,
        population=population,
        trial_time=trial_time,
        workers=renamed_option(parallel_runs, workers, "--parallel-runs", "--workers", "reproduce ")
        or default_workers(),
        scheduler=scheduler,
        **given(
            experiments=None if experiments is None else _experiments(experiments),
            seeds=seeds,
            engine=engine_name(engine),
            morphology=robot,
        ),
    )
    out = claim_folder(settings, out)
    if not quiet:
        typer.echo(start_line(settings, out))
    total = len(settings.experiments) * settings.seeds
    with locked(out), sigterm_interrupts(), report_runs(total, quiet) as on_done:
        report = run_reproduce(settings, out, on_done)
    typer.echo(f"wrote {report}")
