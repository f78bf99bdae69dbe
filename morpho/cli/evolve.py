"""`morpho evolve`: the options, then a start line, a progress bar on a terminal or a plain line
per generation (`--log-every`) when piped, and the closing lines; the run in its folder and the
lines' content are `morpho.apps.evolve_run`'s."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from ..apps import evolve_run as runs
from ..engines import ENGINES
from ..evolution import EvolutionResult, EvolutionSettings, EvolutionState, GenerationRecord
from ..evolution import evolve as run_evolution
from ..ga import GASettings
from ..runfolder import StopRequest
from ..trial import TrialSettings
from . import options as opt
from ._common import engine_name, guard, open_run, run_talking, running

__all__ = ["evolve"]

OutOpt = Annotated[Path | None, opt.out_option("Run folder.", "runs/NAME-YYYYmmdd-HHMMSS")]
RenderOpt = Annotated[
    bool, typer.Option(help="Also render the champion: champion.gif, champion.html, champion.mp4.")
]
LogEveryOpt = Annotated[
    int | None,
    typer.Option(
        min=1,
        help="Print a plain line every N generations (instead of the progress bar).  "
        + opt.default_text("1 when stdout is not a terminal; the bar on a terminal"),
    ),
]
PeriodicOpt = Annotated[
    bool | None,
    opt.setting(
        TrialSettings,
        "periodic",
        "--periodic/--no-periodic",
        shown=f"on for {', '.join(n for n, r in ENGINES.items() if r.periodic)}",
    ),
]


@guard
def evolve(
    morphology: opt.MaybeMorphologyArg = None,
    experiment_choice: opt.Experiment = None,
    generations: opt.Generations = None,
    population: opt.Population = None,
    trial_time: opt.TrialTime = None,
    seed: Annotated[int | None, opt.setting(EvolutionSettings, "seed")] = None,
    workers: Annotated[
        int | None, opt.setting(EvolutionSettings, "workers", shown="all cores")
    ] = None,
    scheduler: opt.Scheduler = None,
    elite: Annotated[int | None, opt.setting(GASettings, "elite")] = None,
    engine: opt.Engine = None,
    dt: opt.Dt = None,
    reference_step: opt.ReferenceStep = None,
    crosscheck_step: opt.CrosscheckStep = None,
    periodic: PeriodicOpt = None,
    out: OutOpt = None,
    resume: opt.Resume = None,
    crosscheck: Annotated[str | None, opt.setting(EvolutionSettings, "crosscheck")] = None,
    crosscheck_every: Annotated[
        int | None, opt.setting(EvolutionSettings, "crosscheck_every")
    ] = None,
    gap_tolerance: Annotated[float | None, opt.setting(EvolutionSettings, "gap_tolerance")] = None,
    render: RenderOpt = False,
    quiet: opt.Quiet = False,
    log_every: LogEveryOpt = None,
    force: opt.Force = False,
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
    where = (workers, scheduler, out, resume, force)
    run = open_run(runs.KIND, morphology, experiment_choice, options, generations, *where)
    if run is None:
        return
    mode = "quiet" if quiet else "lines" if log_every or not sys.stdout.isatty() else "bar"
    with running("evolve", run) as stop:
        if not quiet:
            typer.echo(runs.start_line(run))
        result = _talking(run, mode, log_every or 1, stop)
        stop.writing = True
        if mode != "quiet":
            typer.echo(f"writing the run's files ({runs.final_files(render)}) into {run.out}/")
        runs.write_outputs(result, run.out, run.info, render)
    _report_result(result, run.out, render, stop)


def _report_result(result: EvolutionResult, out: Path, render: bool, stop: StopRequest) -> None:
    """The closing lines: the result, its checks, what to do next or how to resume (exit
    status 130/143 when a signal stopped the run)."""
    for line, warning in runs.result_lines(result, out):
        typer.echo(line, err=warning)
    if result.complete:
        if render:
            typer.echo(f"next: open {out}/champion.html (the champion in a browser player)")
        else:
            typer.echo(f"next: morpho render {out}   (the champion as GIF, film strip and player)")
    if not result.complete:
        typer.echo(
            f"interrupted after generation {result.history[-1].generation}. "
            f"Resume with: morpho evolve --resume {out}",
            err=True,
        )
        raise typer.Exit(stop.exit_code)
    if stop.signum is not None:
        typer.echo("interrupted while writing the run's files; they are complete", err=True)
        raise typer.Exit(stop.exit_code)


def _talking(run: runs.EvolveRun, mode: str, every: int, stop: StopRequest) -> EvolutionResult:
    """The evolution, a line every `every` generations and at the last (`run_talking`)."""
    robot, settings, state = run.robot, run.settings, run.state
    total = settings.generations

    def line(record: GenerationRecord, st: EvolutionState) -> str | None:
        done = st.generations_done
        return (
            runs.generation_line(record, st, total) if done % every == 0 or done == total else None
        )

    def values(record: GenerationRecord, st: EvolutionState) -> dict[str, str]:
        return {
            "best": f"{record.best:.3f}",
            "mean": f"{record.mean:.3f}",
            "check": runs.check_text(st, markup=True),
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
