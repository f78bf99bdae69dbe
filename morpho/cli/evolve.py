"""`morpho evolve`: a run with progress, checkpoints, clean interruption and resume.

It talks: a start line (robot, experiment, genes, engine, workers, folder, estimated time), then
a progress bar on a terminal or one plain line per generation (every `--log-every`) when stdout
is a pipe or a log file, and a closing line with the next command. What the run does in its
folder (start or resume, checks, the files after every generation and at the end, the time
estimate) is `morpho.apps.evolve_run`'s; this module parses the options and prints.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from ..apps import evolve_run as runs
from ..engines import ENGINES, check_engine
from ..errors import MorphoError
from ..evolution import (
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
from ..report import check_lines, choice
from ..runfolder import StopRequest
from ._common import (
    CrosscheckStepOpt,
    DtOpt,
    EngineOpt,
    ExperimentOpt,
    ForceOpt,
    GapToleranceOpt,
    GenerationsOpt,
    MaybeMorphologyArg,
    PopulationOpt,
    QuietOpt,
    ReferenceStepOpt,
    SchedulerOpt,
    TrialTimeOpt,
    WorkersOpt,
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

__all__ = ["register"]

SeedOpt = Annotated[int | None, setting(EvolutionSettings, "seed", "Random seed.", min=0)]
EliteOpt = Annotated[int | None, setting(GASettings, "elite", "Elites copied unchanged.", min=0)]
OutOpt = Annotated[Path | None, out_option("Run folder.", "runs/NAME-YYYYmmdd-HHMMSS")]
ResumeOpt = Annotated[
    Path | None, typer.Option(help="Continue the run in this folder from its checkpoint.")
]
CrosscheckOpt = Annotated[
    str | None,
    setting(
        EvolutionSettings,
        "crosscheck",
        "What is also scored on the reference engine: all (every individual, and the "
        "champions), champions, off.",
    ),
]
CrosscheckEveryOpt = Annotated[
    int | None,
    setting(
        EvolutionSettings,
        "crosscheck_every",
        "Re-run new champions on the reference engine every N generations and at the end "
        "(0 = never).",
        min=0,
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
PeriodicOpt = Annotated[
    bool | None,
    typer.Option(
        "--periodic/--no-periodic",
        help="The periodic shortcut: a trial whose state repeats after whole periods is "
        "extrapolated.  "
        + default_text(f"on for {', '.join(n for n, r in ENGINES.items() if r.periodic)}"),
    ),
]


def evolve(
    morphology: MaybeMorphologyArg = None,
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
    crosscheck_step: CrosscheckStepOpt = None,
    periodic: PeriodicOpt = None,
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
        "crosscheck_step": crosscheck_step,
        "periodic": periodic,
        "crosscheck": crosscheck,
        "crosscheck_every": crosscheck_every,
        "gap_tolerance": gap_tolerance,
    }
    run = runs.begin(
        morphology,
        experiment,
        options,
        generations=generations,
        workers=workers,
        scheduler=scheduler,
        out=out,
        resume_from=resume,
        force=force,
        command=sys.argv,
    )
    if run.finished:
        nothing_to_do(run.out, "run", run.state.generations_done if run.state else 0, "generation")
        return
    mode = "quiet" if quiet else "lines" if log_every or not sys.stdout.isatty() else "bar"
    with running("evolve", run) as stop:
        if not quiet:
            typer.echo(_start_line(run.robot, run.settings, run.experiment, run.out, run.state))
        result = _talking(run.robot, run.settings, mode, log_every or 1, run, stop)
        stop.writing = True
        if mode != "quiet":
            typer.echo(f"writing the run's files ({runs.final_files(render)}) into {run.out}/")
        runs.write_outputs(result, run.out, run.info, render)
    _report_result(result, run.out, render, stop)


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
    for line, warning in check_lines(result, out):
        typer.echo(line, err=warning)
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


def _check_text(state: EvolutionState) -> str:
    """'ref 0.91': the latest cross-checked champion's reference fitness, and how many distinct
    champions the cross-check flagged so far."""
    checked = [c for c in map(state.check_of, state.history) if is_crosscheck(c)]
    if not checked:
        return ""
    flagged = sum(1 for c in state.checks.values() if "fitness_gap" in c["flags"])
    text = f"ref {checked[-1]['reference_fitness']:.3f}"
    return text + (f" [red]{flagged} flagged[/red]" if flagged else "")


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


def _talking(
    robot: Morphology, settings: EvolutionSettings, mode: str, every: int, run: Any, stop: Any
) -> EvolutionResult:
    """The evolution, a line every `every` generations and at the last (`run_talking`)."""
    total, state = settings.generations, run.state

    def line(record: GenerationRecord, st: EvolutionState) -> str | None:
        done = st.generations_done
        return _generation_line(record, st, total) if done % every == 0 or done == total else None

    def values(record: GenerationRecord, st: EvolutionState) -> dict[str, str]:
        return {
            "best": f"{record.best:.3f}",
            "mean": f"{record.mean:.3f}",
            "check": _check_text(st),
        }

    return run_talking(
        mode,
        lambda each, stage: run_evolution(robot, settings, each, state, stop, on_stage=stage),
        run.saved,
        line,
        ("generation", total, state.generations_done if state else 0, _BAR),
        values,
    )


#: The progress bar's fields and their labels.
_BAR = {"best": "best", "mean": "mean", "check": ""}


def register(app: typer.Typer) -> None:
    """Add the command to the `morpho` app."""
    app.command()(guard(evolve))
