"""`morpho evolve`: a run with progress, checkpoints, clean interruption and resume."""

from __future__ import annotations

import json
import signal
import sys
from dataclasses import replace
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any

import typer

from .. import bundled
from ..checkpoint import read_checkpoint, write_checkpoint
from ..crosscheck import DEFAULT_TOLERANCE
from ..evaluate import default_workers
from ..evolution import EvolutionResult, EvolutionSettings, EvolutionState, GenerationRecord
from ..evolution import evolve as run_evolution
from ..ga import GASettings
from ..morphology import Morphology
from ..render import render_run
from ..report import write_run
from ._common import (
    DtOpt,
    EngineOpt,
    ExperimentOpt,
    GenerationsOpt,
    PopulationOpt,
    SchedulerOpt,
    TrialTimeOpt,
    UserError,
    WorkersOpt,
    default_of,
    given,
    guard,
    load,
    prepare_out_folder,
    progress_bar,
    trial_settings,
)

__all__ = ["register"]


class _StopRequest:
    """SIGINT/SIGTERM handler: the first signal asks the run to stop after the current
    generation; a second one abandons the generation at once."""

    EXIT: dict[int, int] = {signal.SIGINT: 130, signal.SIGTERM: 143}

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def __call__(self) -> bool:
        return self.signum is not None

    def _handle(self, signum: int, frame: object) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum
        typer.echo(
            "\nstopping after this generation (signal again to abandon it at once)", err=True
        )

    def __enter__(self) -> _StopRequest:
        for sig in self.EXIT:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)

    @property
    def exit_code(self) -> int:
        return self.EXIT.get(self.signum or signal.SIGINT, 130)


def _resolve_resume(
    resume: Path,
    morphology: str | None,
    experiment: int | None,
    options: dict[str, Any],
    generations: int | None,
) -> tuple[EvolutionState, Morphology, EvolutionSettings]:
    """State, morphology and settings of the run folder `resume`, checked against what the
    user typed (every explicitly given option must agree with the checkpoint)."""
    state, robot, settings = read_checkpoint(resume)
    if morphology is not None and load(morphology, experiment) != robot:
        raise UserError(f"--resume {resume}: the checkpoint is of another morphology or experiment")
    stored = {
        "crosscheck_every": settings.crosscheck_every,
        "gap_tolerance": settings.gap_tolerance,
        "population": settings.ga.population,
        "elite": settings.ga.elite,
        "seed": settings.seed,
        "trial_time": settings.trial.time_for(robot),
        "engine": settings.trial.engine,
        "dt": settings.trial.numerics.dt,
    }
    for name, value in given(**options).items():
        if value != stored[name]:
            raise UserError(
                f"--resume {resume}: the run was made with --{name.replace('_', '-')} "
                f"{stored[name]}, not {value}"
            )
    if generations is not None:
        settings = replace(settings, generations=generations)
    return state, robot, settings


def evolve(
    morphology: Annotated[
        str | None, typer.Argument(help="Morphology file, or a bundled name.")
    ] = None,
    experiment: ExperimentOpt = None,
    generations: GenerationsOpt = None,
    population: PopulationOpt = None,
    trial_time: TrialTimeOpt = None,
    seed: Annotated[
        int | None,
        typer.Option(min=0, help=f"Random seed (default {default_of(EvolutionSettings, 'seed')})."),
    ] = None,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    elite: Annotated[
        int | None,
        typer.Option(
            min=0, help=f"Elites copied unchanged (default {default_of(GASettings, 'elite')})."
        ),
    ] = None,
    engine: EngineOpt = None,
    dt: DtOpt = None,
    out: Annotated[
        Path | None, typer.Option(help="Run folder (default: runs/NAME-YYYYmmdd-HHMMSS).")
    ] = None,
    resume: Annotated[
        Path | None,
        typer.Option(help="Continue the run in this folder from its checkpoint."),
    ] = None,
    crosscheck_every: Annotated[
        int | None,
        typer.Option(
            min=0,
            help="Re-run new champions on the reference engine every N generations and at the "
            f"end (default {default_of(EvolutionSettings, 'crosscheck_every')}; 0 = never).",
        ),
    ] = None,
    gap_tolerance: Annotated[
        float | None,
        typer.Option(
            min=0.0,
            help=f"Fitness gap to the reference that flags a champion (default "
            f"{DEFAULT_TOLERANCE}).",
        ),
    ] = None,
    render: Annotated[
        bool,
        typer.Option(help="Also render the champion: champion.gif, champion.html, champion.mp4."),
    ] = False,
    quiet: Annotated[bool, typer.Option(help="No progress display.")] = False,
) -> None:
    """Evolve a morphology's behaviour with the paper's real-coded GA.

    Writes OUT/history.csv, OUT/best.json, OUT/fitness.png, OUT/run.json, the champion's film
    strip OUT/champion_strip.png and, after every generation, OUT/checkpoint.json. Ctrl-C (or
    SIGTERM) stops after the current generation with a valid checkpoint; --resume OUT continues
    to exactly the history of an uninterrupted run (--generations may extend it).

    Example: morpho evolve quadruped.json --experiment 3 --generations 5 --population 20
    --seed 1 --out runs/try
    """
    from .._files import atomic_write

    options = {
        "population": population,
        "elite": elite,
        "seed": seed,
        "trial_time": trial_time,
        "engine": engine,
        "dt": dt,
        "crosscheck_every": crosscheck_every,
        "gap_tolerance": gap_tolerance,
    }
    state = None
    if resume is not None:
        if out is not None and out != resume:
            raise UserError("--out and --resume name different folders; give only --resume")
        if experiment is not None and morphology is None:
            raise UserError("--experiment on --resume needs the MORPHOLOGY too (to check it)")
        state, robot, settings = _resolve_resume(
            resume, morphology, experiment, options, generations
        )
        out = resume
        settings = replace(settings, workers=workers or default_workers(), scheduler=scheduler)
        try:
            previous = json.loads((resume / "run.json").read_text())
        except (OSError, ValueError):
            previous = {}  # the first session never reached its end (e.g. it was killed)
        source = previous.get("morphology_source", "")
        experiment = previous.get("experiment", experiment)
    else:
        if morphology is None:
            raise UserError("give a MORPHOLOGY file (or --resume RUN_FOLDER)")
        robot = load(morphology, experiment)
        source = str(bundled.resolve(morphology))
        settings = EvolutionSettings.of(
            experiment,
            generations=generations,
            population=population,
            elite=elite,
            trial=trial_settings(engine, dt, trial_time),
            workers=workers or default_workers(),
            **given(
                seed=seed,
                scheduler=scheduler,
                crosscheck_every=crosscheck_every,
                gap_tolerance=gap_tolerance,
            ),
        )
        out = out or Path("runs") / f"{robot.name}-{datetime.now():%Y%m%d-%H%M%S}"
        prepare_out_folder(out, "morpho run", lambda folder: (folder / "run.json").exists())
    started = datetime.now().isoformat(timespec="seconds")
    info = {
        "command": sys.argv,
        "morphology_source": source,
        "experiment": experiment,
        "started": started,
    }
    if resume is None:  # so that a run killed before its end can still be resumed with its info
        atomic_write(out / "run.json", json.dumps({**info, "complete": False}, indent=2) + "\n")

    def checkpoint(record: GenerationRecord, st: EvolutionState) -> None:
        write_checkpoint(out, st, robot, settings)

    stop = _StopRequest()
    with stop:
        try:
            result = _run_with_progress(robot, settings, quiet, state, checkpoint, stop)
        except KeyboardInterrupt:
            typer.echo(
                f"abandoned the current generation; the checkpoint in {out}/ is valid. "
                f"Resume with: morpho evolve --resume {out}",
                err=True,
            )
            raise typer.Exit(stop.exit_code) from None
    write_run(result, out, info)
    formats: tuple[str, ...] = ("strip",)
    if render:
        formats += ("gif", "html", "mp4")
    render_run(out, formats)
    last = result.history[-1]
    typer.echo(
        f"best fitness {result.best.fitness:.4f} (generation {result.best_generation}); "
        f"generation {last.generation} mean {last.mean:.4f}; {result.wall_time:.1f} s; "
        f"wrote {out}/"
    )
    _report_crosscheck(result, out)
    if not result.complete:
        typer.echo(
            f"interrupted after generation {last.generation}. "
            f"Resume with: morpho evolve --resume {out}",
            err=True,
        )
        raise typer.Exit(stop.exit_code)


def _check_text(state: EvolutionState) -> str:
    """'ref 0.91': the latest cross-checked champion's reference fitness, and how many distinct
    champions the cross-check flagged so far."""
    checked = [c for c in map(state.check_of, state.history) if c]
    if not checked:
        return ""
    flagged = sum(1 for c in state.checks.values() if "fitness_gap" in c["flags"])
    text = f"ref {checked[-1]['reference_fitness']:.3f}"
    return text + (f" [red]{flagged} flagged[/red]" if flagged else "")


def _report_crosscheck(result: EvolutionResult, out: Path) -> None:
    """The champion's perturbation spread and reference cross-check, and flagged champions."""
    if result.spread:
        moves = ", ".join(f"{k} {v:.4f}" for k, v in result.spread.fitness.items())
        typer.echo(f"champion under perturbations (spread {result.spread.spread:.4f}): {moves}")
    if not result.checks:
        return
    check = result.check_of(result.best_genome)
    if check:
        typer.echo(
            f"cross-check: champion fitness {check['fitness']:.4f} on "
            f"{result.settings.trial.engine}, {check['reference_fitness']:.4f} on the reference "
            f"(gap {check['fitness_gap']:.4f}, RMS trajectory gap {check['rms_gap']:.3g} m)"
        )
    flagged = result.flagged()
    if flagged:
        distinct = sum(1 for c in result.checks.values() if "fitness_gap" in c["flags"])
        gens = ", ".join(str(r.generation) for r in flagged)
        typer.echo(
            f"warning: {distinct} of {len(result.checks)} distinct champions differ from the "
            f"reference by more than {result.settings.gap_tolerance} in fitness (champions of "
            f"generations {gens}): their gait may be a numerical artefact of the engine; see "
            f"the fitness_gap column of {out}/history.csv and `morpho crosscheck`",
            err=True,
        )


def _run_with_progress(
    robot: Morphology,
    settings: EvolutionSettings,
    quiet: bool,
    state: EvolutionState | None,
    checkpoint: Any,
    stop: _StopRequest,
) -> EvolutionResult:
    if quiet:
        return run_evolution(robot, settings, checkpoint, state, stop)
    done = state.generations_done if state else 0
    fields = "best {task.fields[best]}  mean {task.fields[mean]}  {task.fields[check]}"
    with progress_bar("generation", fields) as progress:
        task = progress.add_task(
            "evolve", total=settings.generations, completed=done, best="-", mean="-", check=""
        )

        def update(record: GenerationRecord, st: EvolutionState) -> None:
            checkpoint(record, st)
            progress.update(
                task,
                advance=1,
                best=f"{record.best:.3f}",
                mean=f"{record.mean:.3f}",
                check=_check_text(st),
            )

        return run_evolution(robot, settings, update, state, stop)


def register(app: typer.Typer) -> None:
    """Add the command to the `morpho` app."""
    app.command()(guard(evolve))
