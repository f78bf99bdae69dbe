"""An explore run in its run folder: what `morpho explore` does besides parsing and talking.

`KIND` declares explore's runs for the life cycle `folder_run` shares with evolve (`begin`: a
fresh exploration claimed in its folder, or a resumed one checked against its checkpoint,
`--iterations` extending it, never shortening it): `settings_of` builds a fresh exploration's
settings from the options as given, `check_work` refuses one that cannot work (no genes, too
many steps, too little memory), and only then is pyribs imported (`require_ribs`), before
anything is written. The `ExploreRun` it makes saves a checkpoint after every iteration
(`ExploreRun.saved`), and `write_outputs` writes the final files. What `morpho explore` says of
it is built here too: `start_line`, `iteration_line` per iteration, `result_lines` at the end.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._files import atomic_write
from ..errors import OptionError
from ..evaluate import default_workers
from ..genome import GenomeLayout
from ..morphology import Morphology
from ..report import check_trial_time
from ..runfolder import duration_text, evaluated_on, resumed_text
from ..trial import TrialSettings, numerics_of, trial_steps
from .evolve_run import BYTES_PER_INDIVIDUAL, available_memory, check_genes
from .explore import (
    ExploreResult,
    ExploreSettings,
    ExploreState,
    IterationRecord,
    archive,
    read_checkpoint,
    require_ribs,
    write_checkpoint,
    write_tables,
)
from .folder_run import FolderRun, RunKind

__all__ = [
    "KIND",
    "ExploreRun",
    "check_work",
    "flagged",
    "iteration_line",
    "result_lines",
    "settings_of",
    "start_line",
    "write_outputs",
]


def check_work(
    robot: Morphology,
    settings: ExploreSettings,
    source: str,
    field: str = "$.genes",
    available: int | None = None,
) -> None:
    """Refuse, before anything is written, an exploration that cannot work: no genes (`field`
    of `source`), a trial of too many steps, an iteration's genomes and recorded trials or
    the archive's grid needing more than half the `available` memory [bytes] (default: what
    the system says). OptionError/SettingsError, one line."""
    layout = check_genes(robot, source, field)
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
            raise OptionError(
                f"{option} {value}: needs about {need / 1e9:.3g} GB of memory, more than half "
                f"of the {have / 1e9:.3g} GB available"
            )


def settings_of(
    options: dict[str, Any],
    iterations: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
) -> ExploreSettings:
    """A fresh exploration's settings from `options` by the option's name as `resume` takes
    them (None for one not given: the library's default; `engine` a registered name), `workers`
    defaulting to all cores. OptionError for a trial shorter than one step."""
    engine, trial_time = options.get("engine"), options.get("trial_time")
    numerics = numerics_of(engine, options.get("dt"))
    check_trial_time(trial_time, numerics.dt)
    trial = TrialSettings(numerics=numerics, **_given(engine=engine, trial_time=trial_time))
    return ExploreSettings(
        trial=trial,
        workers=workers or default_workers(),
        scheduler=scheduler,
        **_given(
            iterations=iterations,
            batch=options.get("batch"),
            cells=options.get("cells"),
            measures=options.get("descriptors"),
            seed=options.get("seed"),
            crosscheck_every=options.get("crosscheck_every"),
            gap_tolerance=options.get("gap_tolerance"),
        ),
    )


def _given(**options: Any) -> dict[str, Any]:
    """The options given (not None)."""
    return {k: v for k, v in options.items() if v is not None}


@dataclass
class ExploreRun(FolderRun[ExploreSettings, ExploreState]):
    """An exploration claimed in its folder and ready to run (`folder_run.FolderRun`)."""

    def saved(self, record: IterationRecord, state: ExploreState) -> None:
        """After each iteration: the checkpoint (and run.json the first time)."""
        write_checkpoint(self.out, state, self.robot, self.settings)
        self.folder.checkpoint_saved(self.info)


def _stored(robot: Morphology, settings: ExploreSettings) -> dict[str, Any]:
    """A checkpoint's settings by the name of the option that sets each."""
    return {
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


#: `morpho explore`'s runs, for `folder_run.begin`, `start` and `resume`; pyribs is imported
#: after every check, before anything is written.
KIND: RunKind[ExploreSettings, ExploreState, ExploreRun] = RunKind(
    command="explore",
    noun="exploration",
    count="iterations",
    evolved="run",
    suffix="-explore",
    run=ExploreRun,
    done=lambda state: state.iterations_done,
    settings_of=lambda experiment, options, count, workers, scheduler: settings_of(
        options, count, workers, scheduler
    ),
    check_work=check_work,
    read_checkpoint=read_checkpoint,
    stored=_stored,
    before_writing=require_ribs,
)


def flagged(state: ExploreState) -> int:
    """How many cross-checked elites differ from the reference by more than the tolerance."""
    return sum(1 for c in state.checks.values() if c.flagged)


def write_outputs(result: ExploreResult, out: Path, info: dict[str, Any], players: bool) -> None:
    """archive.csv, progress.csv, the figures, archive.html (+ elites/) and run.json."""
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
        "flagged": flagged(result.state),
        "wall_time": result.wall_time,
        "morphology": result.morphology.model_dump(mode="json"),
        "trial": result.settings.trial.to_json(),
    }
    atomic_write(out / "run.json", json.dumps(run, indent=2) + "\n")


def start_line(run: ExploreRun) -> str:
    """What the exploration is and where it writes (as evolve's start line)."""
    robot, settings, state = run.robot, run.settings, run.state
    what = f"experiment {run.experiment}" if run.experiment else "the file's genes and fitness"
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
        f"{settings.trial.numerics.dt:.3g} s), {where}; writing {run.out}/"
    )


def iteration_line(run: ExploreRun, record: IterationRecord) -> str:
    """One plain line for a log: iteration, the archive's figures, time and time left (from
    this session's iterations: a resumed run's earlier ones are `run.state`'s)."""
    first = run.state.iterations_done if run.state else 0
    offset = run.state.history[-1].elapsed if run.state else 0.0
    total, done = run.settings.iterations, record.iteration + 1
    per_iteration = (record.elapsed - offset) / max(done - first, 1)
    left = f", about {duration_text(per_iteration * (total - done))} left" if done < total else ""
    return (
        f"iteration {record.iteration} ({done}/{total})  elites {record.elites}  coverage "
        f"{record.coverage:.1%}  QD {record.qd_score:.2f}  best {record.best:.4f}  "
        f"{record.elapsed:.1f} s{left}"
    )


def result_lines(run: ExploreRun, result: ExploreResult, seconds: float) -> list[tuple[str, bool]]:
    """An exploration's closing lines, as (line, is a warning): the archive's figures and this
    command's wall time `seconds` (start-up and files included), and the flagged elites."""
    out, last = run.out, result.state.history[-1]
    wall = f"{seconds:.1f} s" + (" this session" if run.state is not None else "")
    lines = [
        (
            f"{last.elites} elites, coverage {last.coverage:.1%}, QD-score {last.qd_score:.2f}, "
            f"best {last.best:.4f} after {last.evaluations} trials; {wall}; wrote {out}/",
            False,
        )
    ]
    if n := flagged(result.state):
        lines.append(
            (
                f"warning: {n} of {len(result.state.checks)} cross-checked elites differ from "
                f"the reference by more than {result.settings.gap_tolerance} in fitness "
                f"(gap_flagged in {out}/archive.csv): their gait may be a numerical artefact of "
                "the engine",
                True,
            )
        )
    return lines
