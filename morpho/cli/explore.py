"""`morpho explore`: the options, then the talking of `morpho evolve` per iteration; the
exploration in its folder and the lines' content are `morpho.apps.explore_run`'s."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Annotated

import typer

from .._settings import default_of
from ..apps import explore_run as runs
from ..apps.explore import MEASURES, ExploreResult, ExploreSettings, ExploreState, IterationRecord
from ..apps.explore import explore as run_explore
from ..runfolder import StopRequest
from . import options as opt
from ._common import engine_name, guard, open_run, run_talking, running

__all__ = ["explore"]


DescriptorsOpt = Annotated[
    str | None,
    typer.Option(
        help=f"Two archive axes, comma-separated, of: {', '.join(MEASURES)}.  "
        + opt.default_text(",".join(default_of(ExploreSettings, "measures")))
    ),
]
OutOpt = Annotated[
    Path | None, opt.out_option("Output folder.", "runs/NAME-explore-YYYYmmdd-HHMMSS")
]
PlayersOpt = Annotated[
    bool, typer.Option(help="Write a player per elite for archive.html (elites/).")
]


@guard
def explore(
    morphology: opt.MaybeMorphologyArg = None,
    experiment: opt.Experiment = None,
    iterations: Annotated[int | None, opt.setting(ExploreSettings, "iterations")] = None,
    batch: Annotated[int | None, opt.setting(ExploreSettings, "batch")] = None,
    cells: Annotated[int | None, opt.setting(ExploreSettings, "cells")] = None,
    descriptors: DescriptorsOpt = None,
    trial_time: opt.TrialTime = None,
    seed: Annotated[int | None, opt.setting(ExploreSettings, "seed")] = None,
    workers: Annotated[
        int | None, opt.setting(ExploreSettings, "workers", shown="all cores")
    ] = None,
    scheduler: Annotated[str | None, opt.setting(ExploreSettings, "scheduler")] = None,
    engine: opt.Engine = None,
    dt: opt.Dt = None,
    out: OutOpt = None,
    force: opt.Force = False,
    resume: opt.Resume = None,
    crosscheck_every: Annotated[
        int | None, opt.setting(ExploreSettings, "crosscheck_every")
    ] = None,
    gap_tolerance: Annotated[float | None, opt.setting(ExploreSettings, "gap_tolerance")] = None,
    players: PlayersOpt = True,
    quiet: opt.Quiet = False,
) -> None:
    """Map which behaviours a morphology can do: a MAP-Elites archive (pyribs) over two
    behaviour descriptors, each cell holding the fittest genome found with that behaviour.

    Writes OUT/archive.csv (one row per elite), OUT/archive.png (heatmap), OUT/progress.csv and
    OUT/progress.png (coverage and QD-score per iteration), OUT/archive.html (click a cell to
    play its elite), OUT/run.json and, after every iteration, OUT/checkpoint.json. Ctrl-C stops
    after the current iteration; --resume OUT continues to exactly the archive of an
    uninterrupted run (--iterations may extend it). Needs pyribs: pip install 'morpho[explore]'.

    Example: morpho explore quadruped.json --experiment 3 --iterations 5 --batch 10 --out
    runs/map
    """
    started = time.perf_counter()
    measures = None if descriptors is None else tuple(map(str.strip, descriptors.split(",")))
    options = {
        "batch": batch,
        "cells": cells,
        "descriptors": measures,
        "seed": seed,
        "trial_time": trial_time,
        "engine": engine_name(engine),
        "dt": dt,
        "crosscheck_every": crosscheck_every,
        "gap_tolerance": gap_tolerance,
    }
    where = (workers, scheduler, out, resume, force)
    run = open_run(runs.KIND, morphology, experiment, options, iterations, *where)
    if run is None:
        return
    mode = "quiet" if quiet else "lines" if not sys.stdout.isatty() else "bar"
    with running("explore", run) as stop:
        if not quiet:
            typer.echo(runs.start_line(run))
        result = _talking(run, mode, stop)
        stop.writing = True  # a signal now exits once the files are written
        if not quiet:
            elites = f" and {len(result.state.index)} elite players" if players else ""
            typer.echo(
                f"writing archive.csv, progress.csv, the pictures, archive.html{elites} "
                f"into {run.out}/"
            )
        runs.write_outputs(result, run.out, run.info, players)
    _report_result(result, run, time.perf_counter() - started, stop)


def _report_result(
    result: ExploreResult, run: runs.ExploreRun, seconds: float, stop: StopRequest
) -> None:
    """The closing lines, and how to resume (exit status 130/143 when a signal stopped it)."""
    for line, warning in runs.result_lines(run, result, seconds):
        typer.echo(line, err=warning)
    if not result.complete or stop():
        typer.echo(
            f"interrupted after iteration {result.state.history[-1].iteration}. "
            f"Resume with: morpho explore --resume {run.out}",
            err=True,
        )
        raise typer.Exit(stop.exit_code)


def _talking(run: runs.ExploreRun, mode: str, stop: StopRequest) -> ExploreResult:
    """The exploration, a line per iteration (`run_talking`)."""
    robot, settings, state = run.robot, run.settings, run.state

    def values(record: IterationRecord, st: ExploreState) -> dict[str, str]:
        qd, best = f"{record.qd_score:.2f}", f"{record.best:.3f}"
        return {"cov": f"{record.coverage:.1%}", "qd": qd, "best": best}

    return run_talking(
        mode,
        lambda each, stage: run_explore(robot, settings, each, state, stop, on_stage=stage),
        run.saved,
        lambda record, st: runs.iteration_line(run, record),
        ("iteration", settings.iterations, state.iterations_done if state else 0, _BAR),
        values,
    )


#: The progress bar's fields and their labels.
_BAR = {"cov": "cov", "qd": "QD", "best": "best"}
