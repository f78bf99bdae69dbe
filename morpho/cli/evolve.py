"""`morpho evolve`: a run with progress, checkpoints, clean interruption and resume.

It talks: a start line (robot, experiment, genes, engine, workers, folder, estimated time), then
a progress bar on a terminal or one plain line per generation (every `--log-every`) when stdout
is a pipe or a log file, and a closing line with the next command. What the run does in its
folder (start or resume, checks, the files after every generation and at the end, the time
estimate) is `morpho.evolve_run`'s; this module parses the options and prints.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from .. import bundled
from .. import evolve_run as runs
from ..crosscheck import CHAOS_SHIFT, CHAOS_TOLERANCE
from ..engines import check_engine
from ..errors import MorphoError
from ..evolution import (
    CROSSCHECK_LEVELS,
    EvolutionResult,
    EvolutionSettings,
    EvolutionState,
    GenerationRecord,
    is_crosscheck,
)
from ..evolution import evolve as run_evolution
from ..ga import GASettings
from ..genome import GenomeLayout
from ..morphology import Morphology
from ..report import choice
from ..runfolder import stop_message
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
    default_of,
    default_text,
    engine_name,
    evaluated_on,
    experiment_number,
    guard,
    load,
    progress_bar,
    resumed_text,
    source_name,
)

__all__ = ["register"]

#: The reference's internal step [s] in a run (kept here for callers of the old name).
reference_step_of = runs.reference_step_of

SeedOpt = Annotated[
    int | None,
    typer.Option(
        min=0, help="Random seed.  " + default_text(default_of(EvolutionSettings, "seed"))
    ),
]
EliteOpt = Annotated[
    int | None,
    typer.Option(
        min=0, help="Elites copied unchanged.  " + default_text(default_of(GASettings, "elite"))
    ),
]
OutOpt = Annotated[
    Path | None,
    typer.Option("--out", "-o", help="Run folder.  " + default_text("runs/NAME-YYYYmmdd-HHMMSS")),
]
ResumeOpt = Annotated[
    Path | None, typer.Option(help="Continue the run in this folder from its checkpoint.")
]
CrosscheckOpt = Annotated[
    str | None,
    typer.Option(
        help="What is also scored on the reference engine: all (every individual, and the "
        "champions), champions, off.  " + default_text(default_of(EvolutionSettings, "crosscheck")),
    ),
]
CrosscheckEveryOpt = Annotated[
    int | None,
    typer.Option(
        min=0,
        help="Re-run new champions on the reference engine every N generations and at the "
        "end (0 = never).  " + default_text(default_of(EvolutionSettings, "crosscheck_every")),
    ),
]
RenderOpt = Annotated[
    bool, typer.Option(help="Also render the champion: champion.gif, champion.html, champion.mp4.")
]
LogEveryOpt = Annotated[
    int | None,
    typer.Option(
        min=1,
        help="Print a plain line every N generations (instead of the progress bar).  "
        + default_text("1 when stdout is not a terminal; the bar on a terminal"),
    ),
]
ForceOpt = Annotated[
    bool,
    typer.Option(
        help="Start the run in --out even if the folder is not empty (morpho's files "
        "there are replaced)."
    ),
]


def evolve(
    morphology: Annotated[
        str | None, typer.Argument(help="Morphology file, or a bundled name.")
    ] = None,
    experiment_choice: ExperimentOpt = None,
    generations: GenerationsOpt = None,
    population: PopulationOpt = None,
    trial_time: TrialTimeOpt = None,
    seed: SeedOpt = None,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    elite: EliteOpt = None,
    engine: EngineOpt = None,
    dt: DtOpt = None,
    reference_step: ReferenceStepOpt = None,
    out: OutOpt = None,
    resume: ResumeOpt = None,
    crosscheck: CrosscheckOpt = None,
    crosscheck_every: CrosscheckEveryOpt = None,
    gap_tolerance: GapToleranceOpt = None,
    render: RenderOpt = False,
    quiet: QuietOpt = False,
    log_every: LogEveryOpt = None,
    force: ForceOpt = False,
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
    options = {
        "population": population,
        "elite": elite,
        "seed": seed,
        "trial_time": trial_time,
        "engine": engine_name(engine),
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
    if resume is not None:
        _check_resume_options(morphology, experiment, out, resume, force)
        expected = None if morphology is None else (lambda: load(morphology, experiment))
        run = runs.resume(
            resume, sys.argv, expected, options, experiment, generations, workers, scheduler
        )
        if run.finished:
            _nothing_to_do(resume, run.state.generations_done if run.state else 0)
            return
    else:
        if morphology is None:
            raise UserError("give a MORPHOLOGY file (or --resume RUN_FOLDER)")
        robot = load(morphology, experiment)
        settings = runs.settings_of(experiment, options, generations, workers, scheduler)
        source, named = str(bundled.resolve(morphology)), source_name(morphology, experiment)
        run = runs.start(robot, settings, sys.argv, source, experiment, named, out, force)
    mode = "quiet" if quiet else "lines" if log_every or not sys.stdout.isatty() else "bar"
    stop = StopRequest()
    with stop, run.folder.running():
        try:
            if not quiet:
                typer.echo(_start_line(run.robot, run.settings, run.experiment, run.out, run.state))
            result = _run_with_progress(
                run.robot, run.settings, mode, log_every or 1, run.state, run.saved, stop
            )
            stop.writing = True
            if mode != "quiet":
                typer.echo(f"writing the run's files ({runs.final_files(render)}) into {run.out}/")
            runs.write_outputs(result, run.out, run.info, render)
        except KeyboardInterrupt:
            typer.echo(stop_message("evolve", run.out, run.folder.saved, stop.writing), err=True)
            raise typer.Exit(stop.exit_code) from None
    _report_result(result, run.out, render, stop)


def _check_resume_options(
    morphology: str | None, experiment: int | None, out: Path | None, resume: Path, force: bool
) -> None:
    """The options that do not go with --resume, refused before the folder is touched."""
    if out is not None and out != resume:
        raise UserError("--out and --resume name different folders; give only --resume")
    if experiment is not None and morphology is None:
        raise UserError("--experiment on --resume needs the MORPHOLOGY too (to check it)")
    if force:
        raise UserError("--force starts a run over; it does not go with --resume")


def _report_result(result: EvolutionResult, out: Path, render: bool, stop: StopRequest) -> None:
    """The closing lines: the result, its cross-check, what to do next or how to resume (exit
    status 130/143 when a signal stopped the run)."""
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
    inner = f", internal step {runs.reference_step_of(settings):.3g} s" if on_reference else ""
    try:
        about = f"about {duration_text(runs.estimate(robot, settings, state))}"
    except MorphoError:
        about = "time unknown"
    return (
        f"evolving {robot.name} ({what}): {layout.size} genes, population "
        f"{settings.ga.population} x {settings.generations} generations{done}, trial "
        f"{settings.trial.time_for(robot):g} s on {settings.trial.engine} (dt "
        f"{settings.trial.numerics.dt:.3g} s{inner}), {where}; writing {out}/; {about}"
    )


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
