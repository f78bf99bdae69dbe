"""`morpho evolve`: a run with progress, checkpoints, clean interruption and resume.

It talks: a start line (robot, experiment, genes, engine, workers, folder, estimated time), then
a progress bar on a terminal or one plain line per generation (every `--log-every`) when stdout
is a pipe or a log file, and a closing line with the next command. history.csv and best.json are
rewritten (atomically) after every generation, fitness.png too unless drawing it would cost more
than a fifth of the run (`_PlotPacer`), so a running evolution can be watched in its folder.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import replace
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any

import typer

from .. import bundled
from .._files import atomic_write
from ..checkpoint import fingerprint, read_checkpoint, write_checkpoint
from ..crosscheck import CHAOS_SHIFT, CHAOS_TOLERANCE
from ..engines import DEFAULT_ENGINE, check_engine
from ..errors import MorphoError
from ..evaluate import default_workers
from ..evolution import (
    CROSSCHECK_LEVELS,
    EvolutionResult,
    EvolutionSettings,
    EvolutionState,
    GenerationRecord,
    is_crosscheck,
    result_of,
)
from ..evolution import evolve as run_evolution
from ..ga import GASettings
from ..genome import GenomeLayout
from ..morphology import Morphology
from ..render import render_run
from ..report import best_record, choice, history_csv, plot_fitness, read_run_info, write_run
from ..runfolder import RunFolder, checkpoint_fingerprint, stop_message
from ._common import (
    DtOpt,
    EngineOpt,
    ExperimentOpt,
    GapToleranceOpt,
    GenerationsOpt,
    PopulationOpt,
    QuietOpt,
    ReferenceStepOpt,
    SchedulerOpt,
    StopRequest,
    TrialTimeOpt,
    UserError,
    WorkersOpt,
    check_work,
    default_of,
    default_text,
    engine_name,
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

__all__ = ["register"]


def reference_step_of(settings: EvolutionSettings) -> float:
    """The reference's internal step [s] in a run: the engine's on the reference engine, else
    the cross-check's (what --reference-step sets)."""
    if settings.trial.engine == check_engine():
        return settings.trial.numerics.reference_max_step
    return settings.crosscheck_step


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
        "crosscheck": settings.crosscheck,
        "crosscheck_every": settings.crosscheck_every,
        "gap_tolerance": settings.gap_tolerance,
        "population": settings.ga.population,
        "elite": settings.ga.elite,
        "seed": settings.seed,
        "trial_time": settings.trial.time_for(robot),
        "engine": settings.trial.engine,
        "dt": settings.trial.numerics.dt,
        "reference_step": reference_step_of(settings),
    }
    for name, value in given(**options).items():
        if value != stored[name]:
            raise UserError(
                f"--resume {resume}: the run was made with --{name.replace('_', '-')} "
                f"{stored[name]}, not {value}"
            )
    done = state.generations_done
    if generations is not None and generations < done:
        raise UserError(
            f"--resume {resume}: --generations {generations} is fewer than the {done} "
            f"generations the run has evolved (0 to {done - 1}); give --generations "
            f"{done + 1} or more to extend it"
        )
    if generations is not None:
        settings = replace(settings, generations=generations)
    return state, robot, settings


def evolve(
    morphology: Annotated[
        str | None, typer.Argument(help="Morphology file, or a bundled name.")
    ] = None,
    experiment_choice: ExperimentOpt = None,
    generations: GenerationsOpt = None,
    population: PopulationOpt = None,
    trial_time: TrialTimeOpt = None,
    seed: Annotated[
        int | None,
        typer.Option(
            min=0, help="Random seed.  " + default_text(default_of(EvolutionSettings, "seed"))
        ),
    ] = None,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    elite: Annotated[
        int | None,
        typer.Option(
            min=0, help="Elites copied unchanged.  " + default_text(default_of(GASettings, "elite"))
        ),
    ] = None,
    engine: EngineOpt = None,
    dt: DtOpt = None,
    reference_step: ReferenceStepOpt = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Run folder.  " + default_text("runs/NAME-YYYYmmdd-HHMMSS")
        ),
    ] = None,
    resume: Annotated[
        Path | None,
        typer.Option(help="Continue the run in this folder from its checkpoint."),
    ] = None,
    crosscheck: Annotated[
        str | None,
        typer.Option(
            help="What is also scored on the reference engine: all (every individual, and the "
            "champions), champions, off.  "
            + default_text(default_of(EvolutionSettings, "crosscheck")),
        ),
    ] = None,
    crosscheck_every: Annotated[
        int | None,
        typer.Option(
            min=0,
            help="Re-run new champions on the reference engine every N generations and at the "
            "end (0 = never).  " + default_text(default_of(EvolutionSettings, "crosscheck_every")),
        ),
    ] = None,
    gap_tolerance: GapToleranceOpt = None,
    render: Annotated[
        bool,
        typer.Option(help="Also render the champion: champion.gif, champion.html, champion.mp4."),
    ] = False,
    quiet: QuietOpt = False,
    log_every: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Print a plain line every N generations (instead of the progress bar).  "
            + default_text("1 when stdout is not a terminal; the bar on a terminal"),
        ),
    ] = None,
    force: Annotated[
        bool,
        typer.Option(
            help="Start the run in --out even if the folder is not empty (morpho's files "
            "there are replaced)."
        ),
    ] = False,
) -> None:
    """Evolve a morphology's behaviour with the paper's real-coded GA.

    Writes OUT/history.csv, OUT/best.json and OUT/fitness.png (refreshed as generations
    finish), OUT/run.json, the champion's film strip OUT/champion_strip.png and, after every
    generation, OUT/checkpoint.json. Ctrl-C (or
    SIGTERM) stops after the current generation with a valid checkpoint; --resume OUT continues
    to exactly the history of an uninterrupted run (--generations may extend it).

    Example: morpho evolve quadruped --experiment 3 --generations 5 --population 20 --seed 1
    -o runs/try
    """
    experiment = experiment_number(experiment_choice)
    engine_id = engine_name(engine)
    options = {
        "population": population,
        "elite": elite,
        "seed": seed,
        "trial_time": trial_time,
        "engine": engine_id,
        "dt": dt,
        "reference_step": reference_step,
        "crosscheck": crosscheck,
        "crosscheck_every": crosscheck_every,
        "gap_tolerance": gap_tolerance,
    }
    if crosscheck is not None and crosscheck not in CROSSCHECK_LEVELS:
        raise UserError(
            f"--crosscheck: must be one of {', '.join(CROSSCHECK_LEVELS)}, not {crosscheck!r}"
        )
    state = None
    if resume is not None:
        if out is not None and out != resume:
            raise UserError("--out and --resume name different folders; give only --resume")
        if experiment is not None and morphology is None:
            raise UserError("--experiment on --resume needs the MORPHOLOGY too (to check it)")
        if force:
            raise UserError("--force starts a run over; it does not go with --resume")
        folder = RunFolder.reopen(resume, "evolve")
        with folder.held():  # the checkpoint is read under the lock: no writer is saving it
            state, robot, settings = _resolve_resume(
                resume, morphology, experiment, options, generations
            )
            settings = replace(settings, workers=workers or default_workers(), scheduler=scheduler)
            source_of = f"{resume}/checkpoint.json"
            check_work(robot, settings, source=source_of, field="$.morphology.genes")
            folder.mark(
                fingerprint(robot.model_dump(mode="json"), settings.determining()),
                resumed=checkpoint_fingerprint(resume),
            )
            previous = read_run_info(resume)
            if previous.get("complete") and state.generations_done >= settings.generations:
                folder.release()
                _nothing_to_do(resume, state.generations_done)
                return
        out = resume
        source = previous.get("morphology_source", "")
        experiment = previous.get("experiment", experiment)
    else:
        if morphology is None:
            raise UserError("give a MORPHOLOGY file (or --resume RUN_FOLDER)")
        robot = load(morphology, experiment)
        source = str(bundled.resolve(morphology))
        on_reference = (engine_id or DEFAULT_ENGINE) == check_engine()
        settings = EvolutionSettings.of(
            experiment,
            generations=generations,
            population=population,
            elite=elite,
            trial=trial_settings(
                engine_id, dt, trial_time, reference_step if on_reference else None
            ),
            workers=workers or default_workers(),
            **given(
                crosscheck_step=None if on_reference else reference_step,
                seed=seed,
                scheduler=scheduler,
                crosscheck=crosscheck,
                crosscheck_every=crosscheck_every,
                gap_tolerance=gap_tolerance,
            ),
        )
        # every check before anything is written
        check_work(robot, settings, source=source_name(morphology, experiment))
        out = out or Path("runs") / f"{slug(robot.name)}-{datetime.now():%Y%m%d-%H%M%S}"
        stored = fingerprint(robot.model_dump(mode="json"), settings.determining())
        folder = RunFolder.claim(out, "evolve", stored, force)
    started = datetime.now().isoformat(timespec="seconds")
    info = {
        "command": sys.argv,
        "morphology_source": source,
        "experiment": experiment,
        "started": started,
    }
    pacer = _PlotPacer()

    def checkpoint(record: GenerationRecord, st: EvolutionState) -> None:
        write_checkpoint(out, st, robot, settings)
        folder.checkpoint_saved(info)
        _refresh_outputs(robot, settings, st, out, pacer)

    mode = "quiet" if quiet else "lines" if log_every or not sys.stdout.isatty() else "bar"
    stop = StopRequest()
    with stop, folder.running():
        try:
            if not quiet:
                typer.echo(_start_line(robot, settings, experiment, out, state))
            result = _run_with_progress(
                robot, settings, mode, log_every or 1, state, checkpoint, stop
            )
            stop.writing = True
            if mode != "quiet":
                typer.echo(f"writing the run's files ({_files_text(render)}) into {out}/")
            _write_outputs(result, out, info, render)
        except KeyboardInterrupt:
            typer.echo(stop_message("evolve", out, folder.saved, stop.writing), err=True)
            raise typer.Exit(stop.exit_code) from None
    last = result.history[-1]
    chaotic = " (chaotic: its fitness is not a property of the model)"
    typer.echo(
        f"result: fitness {result.chosen.fitness:.4f} (generation {result.chosen_generation})"
        f"{chaotic if result.is_chaotic(result.chosen_genome) else ''}; "
        f"generation {last.generation} mean {last.mean:.4f}; {result.wall_time:.1f} s; "
        f"wrote {out}/"
    )
    if result.chosen_generation != result.best_generation or result.is_flagged(
        result.chosen_genome
    ):
        typer.echo(f"note: result chosen: {choice(result)}", err=True)
    _report_crosscheck(result, out)
    if result.complete:
        if render:
            typer.echo(f"next: open {out}/champion.html (the champion in a browser player)")
        else:
            typer.echo(f"next: morpho render {out}   (the champion as GIF, film strip and player)")
    if not result.complete:
        typer.echo(
            f"interrupted after generation {last.generation}. "
            f"Resume with: morpho evolve --resume {out}",
            err=True,
        )
        raise typer.Exit(stop.exit_code)
    if stop.signum is not None:
        typer.echo("interrupted while writing the run's files; they are complete", err=True)
        raise typer.Exit(stop.exit_code)


def _nothing_to_do(out: Path, done: int) -> None:
    """Say that a resumed run is already complete (exit status 0)."""
    typer.echo(
        f"nothing to do: {out} holds a complete run of {done} generations (0 to {done - 1}) "
        f"and its files; give --generations {done + 1} or more to extend it",
        err=True,
    )


def _files_text(render: bool) -> str:
    """The files `_write_outputs` writes, for the line before it starts."""
    files = "history.csv, best.json, fitness.png, run.json, the film strip"
    return files + (", GIF, player and MP4" if render else "")


def _write_outputs(result: EvolutionResult, out: Path, info: dict[str, Any], render: bool) -> None:
    """history.csv, best.json, fitness.png, run.json, the film strip (and with `render` the
    GIF, HTML player and MP4)."""
    write_run(result, out, info)
    formats: tuple[str, ...] = ("strip",)
    if render:
        formats += ("gif", "html", "mp4")
    render_run(out, formats)


def _check_text(state: EvolutionState) -> str:
    """'ref 0.91': the latest cross-checked champion's reference fitness, and how many distinct
    champions the cross-check flagged so far."""
    checked = [c for c in map(state.check_of, state.history) if is_crosscheck(c)]
    if not checked:
        return ""
    flagged = sum(1 for c in state.checks.values() if "fitness_gap" in c["flags"])
    text = f"ref {checked[-1]['reference_fitness']:.3f}"
    return text + (f" [red]{flagged} flagged[/red]" if flagged else "")


def _rank_text(rho: float) -> str:
    """Spearman's rho for a line; undefined (NaN) when one engine's fitnesses are all equal."""
    return "n/a (constant fitness)" if math.isnan(rho) else f"{rho:.3f}"


def _report_crosscheck(result: EvolutionResult, out: Path) -> None:
    """The champion's perturbation spread and reference cross-check, and flagged champions."""
    if result.spread:
        moves = ", ".join(f"{k} {v:.4f}" for k, v in result.spread.fitness.items())
        typer.echo(f"result under perturbations (spread {result.spread.spread:.4f}): {moves}")
    last = result.history[-1]
    if not math.isnan(last.gap_median):
        typer.echo(
            f"population cross-check, generation {last.generation}: median |gap| "
            f"{last.gap_median:.4f}, p90 {last.gap_p90:.4f}, {last.gap_over:.0%} above "
            f"{result.settings.gap_tolerance}, Spearman {_rank_text(last.rank_correlation)}"
        )
    if not result.checks:
        return
    check = result.check_of(result.chosen_genome)
    if is_crosscheck(check):
        typer.echo(
            f"cross-check: result's fitness {check['fitness']:.4f} on "
            f"{result.settings.trial.engine}, {check['reference_fitness']:.4f} on the reference "
            f"(gap {check['fitness_gap']:.4f}, RMS trajectory gap {check['rms_gap']:.3g} m)"
        )
    flagged = result.flagged()
    if flagged:
        distinct = sum(1 for c in result.checks.values() if "fitness_gap" in c["flags"])
        gens = ", ".join(str(r.generation) for r in flagged)
        typer.echo(
            f"warning: {distinct} of {sum(map(is_crosscheck, result.checks.values()))} "
            "distinct champions differ from the "
            f"reference by more than {result.settings.gap_tolerance} in fitness (champions of "
            f"generations {gens}): their gait may be a numerical artefact of the engine; see "
            f"the fitness_gap column of {out}/history.csv and `morpho crosscheck`",
            err=True,
        )
    chaotic = result.chaotic()
    if chaotic:
        gens = ", ".join(str(r.generation) for r in chaotic)
        typer.echo(
            f"warning: the champions of generations {gens} are chaotic (fitness moves by more "
            f"than {CHAOS_TOLERANCE} with the start positions moved by {CHAOS_SHIFT:g} m or at "
            f"half the step): their fitness is not worth quoting to three digits",
            err=True,
        )


def duration_text(seconds: float) -> str:
    """'40 s', '8 min', '2.5 h'."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


#: Simulated seconds of the probe trial that times one trial for the start line's estimate.
_PROBE_TIME = 2.0


def _estimate(robot: Morphology, settings: EvolutionSettings, state: EvolutionState | None):
    """Seconds the run should take: from the generations already run (a resume), else from a
    short probe trial scaled to the trial time, the population and the workers. A rough guide:
    trials that reach the goal or blow up end early, and engines batch trials faster."""
    from ..trial import run_trial

    left = settings.generations - (state.generations_done if state else 0)
    if state is not None and state.history:
        return state.history[-1].elapsed / state.generations_done * left
    trial_time = settings.trial.time_for(robot)
    probe = replace(settings.trial, trial_time=min(trial_time, _PROBE_TIME))
    run_trial(robot, None, probe)  # the first trial pays the engine's start-up
    t0 = time.perf_counter()
    run_trial(robot, None, probe)
    per_trial = (time.perf_counter() - t0) * trial_time / probe.time_for(robot)
    parallel = min(settings.workers, default_workers()) if settings.scheduler is None else 1
    trials = max(settings.ga.population - settings.ga.elite, 1)
    # Each generation: its new genomes on the workers, then its champion's behaviour here.
    return left * (trials / max(parallel, 1) + 1) * per_trial


def _start_line(
    robot: Morphology,
    settings: EvolutionSettings,
    experiment: int | None,
    out: Path,
    state: EvolutionState | None,
) -> str:
    """What the run is, where it writes and about how long it takes."""
    layout = GenomeLayout.of(robot)
    what = f"experiment {experiment}" if experiment else "the file's genes and fitness"
    done = (
        ""
        if state is None
        else resumed_text(
            state.generations_done, settings.generations, "generation", "the run's files"
        )
    )
    where = evaluated_on(settings.scheduler, settings.workers)
    on_reference = settings.trial.engine == check_engine()
    inner = f", internal step {reference_step_of(settings):.3g} s" if on_reference else ""
    try:
        about = f"about {duration_text(_estimate(robot, settings, state))}"
    except MorphoError:
        about = "time unknown"
    return (
        f"evolving {robot.name} ({what}): {layout.size} genes, population "
        f"{settings.ga.population} x {settings.generations} generations{done}, trial "
        f"{settings.trial.time_for(robot):g} s on {settings.trial.engine} (dt "
        f"{settings.trial.numerics.dt:.3g} s{inner}), {where}; writing {out}/; {about}"
    )


class _PlotPacer:
    """When to redraw fitness.png during a run: after the first generation, then only when the
    time since the last drawing is at least `RATIO` times the drawing's own time, so drawing
    costs at most 1/(RATIO+1) of the run (a drawing took 2-3 s on a loaded 2-core machine,
    against generations of about 2 s). The final drawing is `write_run`'s."""

    RATIO = 4.0

    def __init__(self) -> None:
        self._last_end: float | None = None
        self._cost = 0.0

    def due(self) -> bool:
        return (
            self._last_end is None
            or time.perf_counter() - self._last_end >= self.RATIO * self._cost
        )

    def drew(self, started: float) -> None:
        self._last_end = time.perf_counter()
        self._cost = self._last_end - started


def _refresh_outputs(
    robot: Morphology,
    settings: EvolutionSettings,
    state: EvolutionState,
    out: Path,
    pacer: _PlotPacer,
) -> None:
    """Rewrite history.csv and best.json (and fitness.png when due) from a running state."""

    result = result_of(robot, settings, state, state.history[-1].elapsed)
    atomic_write(out / "history.csv", history_csv(result))
    atomic_write(out / "best.json", json.dumps(best_record(result), indent=2) + "\n")
    if pacer.due():
        started = time.perf_counter()
        plot_fitness(result, out / "fitness.png")
        pacer.drew(started)


def _generation_line(record: GenerationRecord, st: EvolutionState, total: int) -> str:
    """One plain line for a log: generation, best so far, mean, cross-check, time."""
    done = st.generations_done
    left = record.elapsed / done * (total - done)
    check = _check_text(st).replace("[red]", "").replace("[/red]", "")
    return (
        f"generation {record.generation} ({done}/{total})  best {st.best.fitness:.4f} (of "
        f"generation {st.best_generation})  mean {record.mean:.4f}"
        + (f"  {check}" if check else "")
        + f"  {record.elapsed:.1f} s"
        + (f", about {duration_text(left)} left" if done < total else "")
    )


def _run_with_progress(
    robot: Morphology,
    settings: EvolutionSettings,
    mode: str,
    log_every: int,
    state: EvolutionState | None,
    checkpoint: Any,
    stop: StopRequest,
) -> EvolutionResult:
    """Run the evolution with `mode` "quiet" (no output), "lines" (a plain line every
    `log_every` generations and at the last) or "bar" (a rich progress bar)."""
    if mode == "quiet":
        return run_evolution(robot, settings, checkpoint, state, stop)
    if mode == "lines":

        def log(record: GenerationRecord, st: EvolutionState) -> None:
            checkpoint(record, st)
            done = st.generations_done
            if done % log_every == 0 or done == settings.generations:
                typer.echo(_generation_line(record, st, settings.generations))

        return run_evolution(robot, settings, log, state, stop, on_stage=typer.echo)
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

        return run_evolution(robot, settings, update, state, stop, on_stage=progress.console.print)


def register(app: typer.Typer) -> None:
    """Add the command to the `morpho` app."""
    app.command()(guard(evolve))
