"""`morpho explore`: a MAP-Elites archive with progress, checkpoints, clean interruption and
resume (the run-folder machinery of `morpho evolve`)."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any

import typer

from .. import bundled
from .._files import atomic_write
from ..checkpoint import fingerprint
from ..crosscheck import DEFAULT_TOLERANCE
from ..evaluate import default_workers
from ..explore import (
    MAX_BATCH,
    MAX_CELLS,
    MAX_ITERATIONS,
    MEASURES,
    ExploreResult,
    ExploreSettings,
    ExploreState,
    IterationRecord,
    read_checkpoint,
    require_ribs,
    write_checkpoint,
    write_tables,
)
from ..explore import explore as run_explore
from ..genome import GenomeLayout
from ..morphology import Morphology
from ..report import read_run_info
from ..runfolder import RunFolder, checkpoint_fingerprint, stop_message
from ..trial import trial_steps
from ._common import (
    BYTES_PER_INDIVIDUAL,
    DtOpt,
    EngineOpt,
    ExperimentOpt,
    QuietOpt,
    SchedulerOpt,
    StopRequest,
    TrialTimeOpt,
    UserError,
    WorkersOpt,
    available_memory,
    check_genes,
    default_of,
    default_text,
    evaluated_on,
    experiment_number,
    given,
    guard,
    load,
    progress_bar,
    resumed_text,
    slug,
    source_name,
    trial_settings,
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


def _resolve_resume(
    resume: Path, morphology: str | None, experiment: int | None, options: dict[str, Any]
) -> tuple[ExploreState, Morphology, ExploreSettings]:
    """State, morphology and settings of the folder `resume`; every option the user gave must
    agree with the checkpoint."""
    state, robot, settings = read_checkpoint(resume)
    if morphology is not None and load(morphology, experiment) != robot:
        raise UserError(f"--resume {resume}: the checkpoint is of another morphology or experiment")
    stored: dict[str, Any] = {
        "batch": settings.batch,
        "cells": settings.cells,
        "descriptors": settings.measures,
        "seed": settings.seed,
        "trial_time": settings.trial.time_for(robot),
        "engine": settings.trial.engine,
        "dt": settings.trial.numerics.dt,
        "crosscheck_every": settings.crosscheck_every,
        "gap_tolerance": settings.gap_tolerance,
    }
    for name, value in given(**options).items():
        if value != stored[name]:
            shown = ",".join(settings.measures) if name == "descriptors" else stored[name]
            raise UserError(
                f"--resume {resume}: the run was made with --{name.replace('_', '-')} {shown}"
            )
    return state, robot, settings


def check_explore_work(
    robot: Morphology, settings: ExploreSettings, source: str, available: int | None = None
) -> None:
    """Refuse, before anything is written, an exploration that cannot work: no genes (named
    as in `source`), a trial of too many steps, an iteration's genomes and recorded trials or
    the archive's grid needing more than half the `available` memory [bytes] (default: what
    the system says). UserError/SettingsError, one line."""
    layout = check_genes(robot, source)
    trial_time = settings.trial.time_for(robot)
    trial_steps(trial_time, settings.trial.numerics.dt)
    samples = trial_time / settings.trial.sample_interval + 2
    per_genome = BYTES_PER_INDIVIDUAL + 64 * layout.size + samples * (16 * len(robot.masses) + 8)
    genomes = 2 * settings.batch * per_genome
    grid = settings.cells**2 * (layout.size + 8) * 8  # a solution, objective, measures, index
    have = available_memory() if available is None else available
    for option, value, need in (
        ("--batch", settings.batch, genomes),
        ("--cells", settings.cells, grid),
    ):
        if have is not None and need > have / 2:
            raise UserError(
                f"{option} {value}: needs about {need / 1e9:.3g} GB of memory, more than half "
                f"of the {have / 1e9:.3g} GB available"
            )


def explore(
    morphology: Annotated[
        str | None, typer.Argument(help="Morphology file, or a bundled name.")
    ] = None,
    experiment: ExperimentOpt = None,
    iterations: Annotated[
        int | None,
        typer.Option(
            min=1,
            max=MAX_ITERATIONS,
            help="Iterations.  " + default_text(default_of(ExploreSettings, "iterations")),
        ),
    ] = None,
    batch: Annotated[
        int | None,
        typer.Option(
            min=1,
            max=MAX_BATCH,
            help="Genomes per emitter per iteration; two emitters.  "
            + default_text(default_of(ExploreSettings, "batch")),
        ),
    ] = None,
    cells: Annotated[
        int | None,
        typer.Option(
            min=1,
            max=MAX_CELLS,
            help="Cells per descriptor axis.  "
            + default_text(default_of(ExploreSettings, "cells")),
        ),
    ] = None,
    descriptors: Annotated[
        str | None,
        typer.Option(
            help=f"Two archive axes, comma-separated, of: {', '.join(MEASURES)}.  "
            + default_text(",".join(default_of(ExploreSettings, "measures"))),
        ),
    ] = None,
    trial_time: TrialTimeOpt = None,
    seed: Annotated[
        int | None,
        typer.Option(
            min=0, help="Random seed.  " + default_text(default_of(ExploreSettings, "seed"))
        ),
    ] = None,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    engine: EngineOpt = None,
    dt: DtOpt = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="Output folder.  " + default_text("runs/NAME-explore-YYYYmmdd-HHMMSS"),
        ),
    ] = None,
    force: Annotated[
        bool,
        typer.Option(
            help="Start in --out even if the folder is not empty (morpho's files there are "
            "replaced)."
        ),
    ] = False,
    resume: Annotated[
        Path | None, typer.Option(help="Continue the exploration in this folder.")
    ] = None,
    crosscheck_every: Annotated[
        int | None,
        typer.Option(
            min=0,
            help="Re-run new elites on the reference engine every N iterations and at the end "
            "(0 = never).  " + default_text(default_of(ExploreSettings, "crosscheck_every")),
        ),
    ] = None,
    gap_tolerance: Annotated[
        float | None,
        typer.Option(
            min=0.0, help="Fitness gap that flags an elite.  " + default_text(DEFAULT_TOLERANCE)
        ),
    ] = None,
    players: Annotated[
        bool, typer.Option(help="Write a player per elite for archive.html (elites/).")
    ] = True,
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
    experiment_n = experiment_number(experiment)
    options = {
        "batch": batch,
        "cells": cells,
        "descriptors": _measures(descriptors),
        "seed": seed,
        "trial_time": trial_time,
        "engine": engine,
        "dt": dt,
        "crosscheck_every": crosscheck_every,
        "gap_tolerance": gap_tolerance,
    }
    state = None
    place: dict[str, Any] = {"workers": workers or default_workers(), "scheduler": scheduler}
    if resume is not None:
        if out is not None and out != resume:
            raise UserError("--out and --resume name different folders; give only --resume")
        if experiment is not None and morphology is None:
            raise UserError("--experiment on --resume needs the MORPHOLOGY too (to check it)")
        if force:
            raise UserError("--force starts a run over; it does not go with --resume")
        folder = RunFolder.reopen(resume, "explore")
        with folder.held():  # the checkpoint is read under the lock: no writer is saving it
            state, robot, settings = _resolve_resume(resume, morphology, experiment_n, options)
            done = state.iterations_done
            if iterations is not None and iterations < done:
                raise UserError(
                    f"--resume {resume}: --iterations {iterations} is fewer than the {done} "
                    f"iterations the exploration has run (0 to {done - 1}); give --iterations "
                    f"{done + 1} or more to extend it"
                )
            settings = replace(settings, **place, **given(iterations=iterations))
            check_explore_work(robot, settings, f"{resume}/checkpoint.json")
            require_ribs()  # after the checks (a refusal never waits for it), before any write
            folder.mark(
                fingerprint(robot.model_dump(mode="json"), settings.determining()),
                resumed=checkpoint_fingerprint(resume),
            )
            previous = read_run_info(resume)
            if previous.get("complete") and done >= settings.iterations:
                folder.release()
                typer.echo(
                    f"nothing to do: {resume} holds a complete exploration of {done} iterations "
                    f"(0 to {done - 1}) and its files; give --iterations {done + 1} or more to "
                    "extend it",
                    err=True,
                )
                return
        out = resume
        source = previous.get("morphology_source", "")
        experiment_n = previous.get("experiment", experiment_n)
    else:
        if morphology is None:
            raise UserError("give a MORPHOLOGY file (or --resume FOLDER)")
        robot = load(morphology, experiment_n)
        source = str(bundled.resolve(morphology))
        settings = ExploreSettings(
            trial=trial_settings(engine, dt, trial_time),
            **place,
            **given(
                iterations=iterations,
                batch=batch,
                cells=cells,
                measures=options["descriptors"],
                seed=seed,
                crosscheck_every=crosscheck_every,
                gap_tolerance=gap_tolerance,
            ),
        )
        check_explore_work(robot, settings, source_name(morphology, experiment_n))
        out = out or Path("runs") / f"{slug(robot.name)}-explore-{datetime.now():%Y%m%d-%H%M%S}"
        stored = fingerprint(robot.model_dump(mode="json"), settings.determining())
        require_ribs()  # after the checks (a refusal never waits for it), before any write
        folder = RunFolder.claim(out, "explore", stored, force)  # after every check
    info = {
        "command": sys.argv,
        "morphology_source": source,
        "experiment": experiment_n,
        "started": datetime.now().isoformat(timespec="seconds"),
    }

    def checkpoint(record: IterationRecord, st: ExploreState) -> None:
        write_checkpoint(out, st, robot, settings)
        folder.checkpoint_saved(info)

    mode = "quiet" if quiet else "lines" if not sys.stdout.isatty() else "bar"
    stop = StopRequest()
    with stop, folder.running():
        try:
            if not quiet:
                typer.echo(_start_line(robot, settings, experiment_n, out, state))
            result = _run_with_progress(robot, settings, mode, state, checkpoint, stop)
            stop.writing = True  # a signal now exits once the files are written
            if not quiet:
                elites = f" and {len(result.state.index)} elite players" if players else ""
                typer.echo(
                    f"writing archive.csv, progress.csv, the pictures, archive.html{elites} "
                    f"into {out}/"
                )
            _write_outputs(result, out, info, players)
        except KeyboardInterrupt:
            typer.echo(stop_message("explore", out, folder.saved, stop.writing), err=True)
            raise typer.Exit(stop.exit_code) from None
    last = result.state.history[-1]
    checked = result.state.checks.values()
    flagged = sum(1 for c in checked if "fitness_gap" in c["flags"])
    typer.echo(
        f"{last.elites} elites, coverage {last.coverage:.1%}, QD-score {last.qd_score:.2f}, "
        f"best {last.best:.4f} after {last.evaluations} trials; "
        f"{_wall_text(time.perf_counter() - started, state)}; wrote {out}/"
    )
    if flagged:
        typer.echo(
            f"warning: {flagged} of {len(checked)} cross-checked elites differ from the "
            f"reference by more than {settings.gap_tolerance} in fitness (gap_flagged in "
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


def _write_outputs(result: ExploreResult, out: Path, info: dict[str, Any], players: bool) -> None:
    """archive.csv, progress.csv, the figures, archive.html (+ elites/) and run.json."""
    from ..render import archive

    write_tables(result, out)
    archive.heatmap(result, out / "archive.png")
    archive.progress(result, out / "progress.png")
    archive.page(result, out / "archive.html", players=players)
    last = result.state.history[-1]
    run = {
        **info,
        "complete": result.complete,
        "settings": result.settings.determining(),
        "iterations": result.settings.iterations,
        "trials": last.evaluations,
        "elites": last.elites,
        "coverage": last.coverage,
        "qd_score": last.qd_score,
        "best": last.best,
        "crosschecked": len(result.state.checks),
        "flagged": sum(1 for c in result.state.checks.values() if "fitness_gap" in c["flags"]),
        "wall_time": result.wall_time,
        "morphology": result.morphology.model_dump(mode="json"),
        "trial": result.settings.trial.to_json(),
    }
    atomic_write(out / "run.json", json.dumps(run, indent=2) + "\n")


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


def _run_with_progress(
    robot: Morphology,
    settings: ExploreSettings,
    mode: str,
    state: ExploreState | None,
    checkpoint: Any,
    stop: StopRequest,
) -> ExploreResult:
    """Run the exploration with `mode` "quiet" (no output), "lines" (a plain line per
    iteration) or "bar" (a rich progress bar)."""
    if mode == "quiet":
        return run_explore(robot, settings, checkpoint, state, stop)
    if mode == "lines":
        first = state.iterations_done if state else 0
        offset = state.history[-1].elapsed if state else 0.0

        def log(record: IterationRecord, st: ExploreState) -> None:
            checkpoint(record, st)
            typer.echo(_iteration_line(record, settings.iterations, first, offset))

        return run_explore(robot, settings, log, state, stop, on_stage=typer.echo)
    done = state.iterations_done if state else 0
    fields = "cov {task.fields[cov]}  QD {task.fields[qd]}  best {task.fields[best]}"
    with progress_bar("iteration", fields) as progress:
        task = progress.add_task(
            "explore", total=settings.iterations, completed=done, cov="-", qd="-", best="-"
        )

        def update(record: IterationRecord, st: ExploreState) -> None:
            checkpoint(record, st)
            progress.update(
                task,
                advance=1,
                cov=f"{record.coverage:.1%}",
                qd=f"{record.qd_score:.2f}",
                best=f"{record.best:.3f}",
            )

        return run_explore(robot, settings, update, state, stop, on_stage=progress.console.print)


def register(app: typer.Typer) -> None:
    """Add the command to the `morpho` app."""
    app.command()(guard(explore))
