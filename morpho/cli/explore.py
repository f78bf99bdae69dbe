"""`morpho explore`: a MAP-Elites archive with progress, checkpoints, clean interruption and
resume (the run-folder machinery of `morpho evolve`). What the exploration does in its folder
(start or resume, checks against the checkpoint, the checkpoint after every iteration, the files
at the end) is `morpho.apps.explore_run`'s; this module parses the options and prints."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from ..apps import explore_run as runs
from ..apps.explore import (
    MAX_BATCH,
    MAX_CELLS,
    MAX_ITERATIONS,
    MEASURES,
    ExploreResult,
    ExploreSettings,
    ExploreState,
    IterationRecord,
)
from ..apps.explore import explore as run_explore
from ..crosscheck import DEFAULT_TOLERANCE
from ..genome import GenomeLayout
from ..morphology import Morphology
from ..runfolder import StopRequest
from ._common import (
    DtOpt,
    EngineOpt,
    ExperimentOpt,
    ForceOpt,
    MaybeMorphologyArg,
    QuietOpt,
    SchedulerOpt,
    TrialTimeOpt,
    UserError,
    WorkersOpt,
    default_of,
    default_text,
    engine_name,
    evaluated_on,
    experiment_number,
    guard,
    nothing_to_do,
    out_option,
    resumed_text,
    run_talking,
    running,
    setting,
)
from .evolve import duration_text as _duration

__all__ = ["register"]


def _measures(text: str | None) -> tuple[str, str] | None:
    if text is None:
        return None
    names = tuple(n.strip() for n in text.split(","))
    if len(names) != 2 or len(set(names)) != 2 or not set(names) <= set(MEASURES):
        raise UserError(
            f"--descriptors {text}: expected two different names of {', '.join(MEASURES)}, "
            "separated by a comma"
        )
    return names[0], names[1]


IterationsOpt = Annotated[
    int | None,
    setting(ExploreSettings, "iterations", "Iterations.", min=1, max=MAX_ITERATIONS),
]
BatchOpt = Annotated[
    int | None,
    setting(
        ExploreSettings,
        "batch",
        "Genomes per emitter per iteration; two emitters.",
        min=1,
        max=MAX_BATCH,
    ),
]
CellsOpt = Annotated[
    int | None,
    setting(ExploreSettings, "cells", "Cells per descriptor axis.", min=1, max=MAX_CELLS),
]
DescriptorsOpt = Annotated[
    str | None,
    typer.Option(
        help=f"Two archive axes, comma-separated, of: {', '.join(MEASURES)}.  "
        + default_text(",".join(default_of(ExploreSettings, "measures"))),
    ),
]
SeedOpt = Annotated[int | None, setting(ExploreSettings, "seed", "Random seed.", min=0)]
OutOpt = Annotated[Path | None, out_option("Output folder.", "runs/NAME-explore-YYYYmmdd-HHMMSS")]
ResumeOpt = Annotated[Path | None, typer.Option(help="Continue the exploration in this folder.")]
CrosscheckEveryOpt = Annotated[
    int | None,
    setting(
        ExploreSettings,
        "crosscheck_every",
        "Re-run new elites on the reference engine every N iterations and at the end (0 = never).",
        min=0,
    ),
]
GapToleranceOpt = Annotated[
    float | None,
    typer.Option(
        min=0.0, help="Fitness gap that flags an elite.  " + default_text(DEFAULT_TOLERANCE)
    ),
]
PlayersOpt = Annotated[
    bool, typer.Option(help="Write a player per elite for archive.html (elites/).")
]


def explore(
    morphology: MaybeMorphologyArg = None,
    experiment: ExperimentOpt = None,
    iterations: IterationsOpt = None,
    batch: BatchOpt = None,
    cells: CellsOpt = None,
    descriptors: DescriptorsOpt = None,
    trial_time: TrialTimeOpt = None,
    seed: SeedOpt = None,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    engine: EngineOpt = None,
    dt: DtOpt = None,
    out: OutOpt = None,
    force: ForceOpt = False,
    resume: ResumeOpt = None,
    crosscheck_every: CrosscheckEveryOpt = None,
    gap_tolerance: GapToleranceOpt = None,
    players: PlayersOpt = True,
    quiet: QuietOpt = False,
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
    options = {
        "batch": batch,
        "cells": cells,
        "descriptors": _measures(descriptors),
        "seed": seed,
        "trial_time": trial_time,
        "engine": engine_name(engine),
        "dt": dt,
        "crosscheck_every": crosscheck_every,
        "gap_tolerance": gap_tolerance,
    }
    run = runs.begin(
        morphology,
        experiment_number(experiment),
        options,
        iterations=iterations,
        workers=workers,
        scheduler=scheduler,
        out=out,
        resume_from=resume,
        force=force,
        command=sys.argv,
    )
    if run.finished:
        nothing_to_do(
            run.out, "exploration", run.state.iterations_done if run.state else 0, "iteration"
        )
        return
    mode = "quiet" if quiet else "lines" if not sys.stdout.isatty() else "bar"
    with running("explore", run) as stop:
        if not quiet:
            typer.echo(_start_line(run.robot, run.settings, run.experiment, run.out, run.state))
        result = _talking(run.robot, run.settings, mode, run, stop)
        stop.writing = True  # a signal now exits once the files are written
        if not quiet:
            elites = f" and {len(result.state.index)} elite players" if players else ""
            typer.echo(
                f"writing archive.csv, progress.csv, the pictures, archive.html{elites} "
                f"into {run.out}/"
            )
        runs.write_outputs(result, run.out, run.info, players)
    _report_result(result, run.out, time.perf_counter() - started, run.state, stop)


def _report_result(
    result: ExploreResult,
    out: Path,
    seconds: float,
    resumed: ExploreState | None,
    stop: StopRequest,
) -> None:
    """The closing lines: the archive's figures, flagged elites, how to resume (exit status
    130/143 when a signal stopped the exploration)."""
    last = result.state.history[-1]
    checked = len(result.state.checks)
    flagged = runs.flagged(result.state)
    typer.echo(
        f"{last.elites} elites, coverage {last.coverage:.1%}, QD-score {last.qd_score:.2f}, "
        f"best {last.best:.4f} after {last.evaluations} trials; "
        f"{_wall_text(seconds, resumed)}; wrote {out}/"
    )
    if flagged:
        typer.echo(
            f"warning: {flagged} of {checked} cross-checked elites differ from the "
            f"reference by more than {result.settings.gap_tolerance} in fitness (gap_flagged in "
            f"{out}/archive.csv): their gait may be a numerical artefact of the engine",
            err=True,
        )
    if not result.complete or stop():
        typer.echo(
            f"interrupted after iteration {last.iteration}. "
            f"Resume with: morpho explore --resume {out}",
            err=True,
        )
        raise typer.Exit(stop.exit_code)


def _wall_text(seconds: float, resumed: ExploreState | None) -> str:
    """This command's wall time [s], start-up and files included."""
    return f"{seconds:.1f} s" + (" this session" if resumed is not None else "")


def _start_line(
    robot: Morphology,
    settings: ExploreSettings,
    experiment: int | None,
    out: Path,
    state: ExploreState | None,
) -> str:
    """What the exploration is and where it writes (as evolve's start line)."""
    what = f"experiment {experiment}" if experiment else "the file's genes and fitness"
    done = (
        ""
        if state is None
        else resumed_text(state.iterations_done, settings.iterations, "iteration", "the files")
    )
    where = evaluated_on(settings.scheduler, settings.workers)
    return (
        f"exploring {robot.name} ({what}): {GenomeLayout.of(robot).size} genes, 2 x "
        f"{settings.batch} genomes x {settings.iterations} iterations{done}, "
        f"{settings.cells}x{settings.cells} cells of {' x '.join(settings.measures)}, trial "
        f"{settings.trial.time_for(robot):g} s on {settings.trial.engine} (dt "
        f"{settings.trial.numerics.dt:.3g} s), {where}; writing {out}/"
    )


def _iteration_line(record: IterationRecord, total: int, first: int, offset: float) -> str:
    """One plain line for a log: iteration, the archive's figures, time and time left
    (`first`: the first iteration of this session, `offset`: the time of earlier ones [s])."""
    done = record.iteration + 1
    per_iteration = (record.elapsed - offset) / max(done - first, 1)
    left = f", about {_duration(per_iteration * (total - done))} left" if done < total else ""
    return (
        f"iteration {record.iteration} ({done}/{total})  elites {record.elites}  coverage "
        f"{record.coverage:.1%}  QD {record.qd_score:.2f}  best {record.best:.4f}  "
        f"{record.elapsed:.1f} s{left}"
    )


def _talking(
    robot: Morphology, settings: ExploreSettings, mode: str, run: Any, stop: StopRequest
) -> ExploreResult:
    """The exploration, a line per iteration (`run_talking`)."""
    state = run.state
    first = state.iterations_done if state else 0
    offset = state.history[-1].elapsed if state else 0.0

    def line(record: IterationRecord, st: ExploreState) -> str:
        return _iteration_line(record, settings.iterations, first, offset)

    def values(record: IterationRecord, st: ExploreState) -> dict[str, str]:
        qd, best = f"{record.qd_score:.2f}", f"{record.best:.3f}"
        return {"cov": f"{record.coverage:.1%}", "qd": qd, "best": best}

    return run_talking(
        mode,
        lambda each, stage: run_explore(robot, settings, each, state, stop, on_stage=stage),
        run.saved,
        line,
        ("iteration", settings.iterations, first, {"cov": "cov", "qd": "QD", "best": "best"}),
        values,
    )


def register(app: typer.Typer) -> None:
    """Add the command to the `morpho` app."""
    app.command()(guard(explore))
