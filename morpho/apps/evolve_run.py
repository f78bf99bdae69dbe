"""An evolve run in its run folder: what `morpho evolve` does besides parsing and talking.

`KIND` declares evolve's runs for the life cycle `folder_run` shares with explore (`begin`:
a fresh run claimed in its folder, or a resumed one checked against its checkpoint):
`settings_of` builds a fresh run's settings from the options as given (the inverse of
`reference_step_of` and of `_stored`, a checkpoint's settings by option), `check_work` refuses a
run that cannot work (no genes, too many steps, too little memory), `check_given` options that
do not go together. The `EvolveRun` it makes saves a checkpoint and refreshes history.csv,
best.json and fitness.png after every generation (`EvolveRun.saved`, fitness.png paced by
`PlotPacer`), and `write_outputs` writes the final files. What `morpho evolve` says of it is
built here too: `start_line` (with `estimate`, its time guess), `generation_line` and
`check_text` per generation, `result_lines` at the end.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .._files import atomic_write
from ..checkpoint import read_checkpoint, write_checkpoint
from ..engines import DEFAULT_ENGINE, ReferenceNumerics, check_engine
from ..errors import MorphoError, OptionError
from ..evaluate import chunks_per_worker, default_workers, evaluate_batch
from ..evolution import (
    CROSSCHECK_LEVELS,
    EvolutionResult,
    EvolutionSettings,
    EvolutionState,
    GenerationRecord,
    is_crosscheck,
    result_of,
)
from ..genome import GenomeLayout
from ..morphology import Morphology
from ..render import render_run
from ..report import (
    best_record,
    check_lines,
    check_trial_time,
    choice,
    history_csv,
    plot_fitness,
    write_run,
)
from ..runfolder import duration_text, evaluated_on, resumed_text
from ..trial import TrialSettings, numerics_of, trial_steps
from .folder_run import FolderRun, RunKind

__all__ = [
    "BYTES_PER_INDIVIDUAL",
    "KIND",
    "EvolveRun",
    "PlotPacer",
    "available_memory",
    "check_genes",
    "check_given",
    "check_text",
    "check_work",
    "estimate",
    "final_files",
    "generation_line",
    "reference_step_of",
    "result_lines",
    "settings_of",
    "start_line",
    "write_outputs",
]

#: Memory a generation holds per individual [bytes], besides 64 bytes per gene (its genome's
#: copies): its evaluation record and trial summary, measured at 1.4 KiB retained and 1.7 KiB
#: at the peak for the quadruped (CPython 3.11, tracemalloc), with room to spare.
BYTES_PER_INDIVIDUAL = 4 * 1024
#: Simulated seconds of the probe batch that times a trial for the start line's estimate.
PROBE_TIME = 2.0
#: Trials of a run's end besides its generations, for the estimate: the result's perturbation
#: spread (7) and the last champions' chaos tests (a few).
FINAL_TRIALS = 10


def reference_step_of(settings: EvolutionSettings) -> float:
    """The reference's internal step [s] in a run: the engine's own on the reference engine
    (what --reference-step sets), else the cross-check's (--crosscheck-step)."""
    if settings.trial.engine == check_engine():
        return ReferenceNumerics.adopt(settings.trial.numerics).max_step
    return settings.crosscheck_step


def check_steps(engine: str | None, reference_step: Any, crosscheck_step: Any) -> None:
    """OptionError for a step option that means nothing on `engine` (None: the default):
    --reference-step is the reference engine's own internal step, --crosscheck-step the
    cross-check's of a run on another engine (one option per meaning)."""
    on_reference = (engine or DEFAULT_ENGINE) == check_engine()
    if reference_step is not None and not on_reference:
        raise OptionError(
            "--reference-step: the reference engine's own internal step, for --engine "
            f"{check_engine()}; the cross-check's step is --crosscheck-step"
        )
    if crosscheck_step is not None and on_reference:
        raise OptionError(
            "--crosscheck-step: a run on the reference engine is not cross-checked; its own "
            "internal step is --reference-step"
        )


def settings_of(
    experiment: int | None,
    options: dict[str, Any],
    generations: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
) -> EvolutionSettings:
    """A fresh run's settings from the options given (`options` by the option's name, as
    `_stored` names a checkpoint's: None for one not given, which takes the experiment's
    preset or the library's default); `workers` defaults to all cores. OptionError for a trial
    shorter than one step, or a step option of another engine (`check_steps`)."""
    engine, reference_step = options.get("engine"), options.get("reference_step")
    check_steps(engine, reference_step, options.get("crosscheck_step"))
    numerics = numerics_of(engine, options.get("dt"), reference_step)
    trial_time = options.get("trial_time")
    check_trial_time(trial_time, numerics.dt)
    periodic = options.get("periodic")
    given = _given(engine=engine, trial_time=trial_time, periodic=periodic)
    trial = TrialSettings(numerics=numerics, **given)
    return EvolutionSettings.of(
        experiment,
        generations=generations,
        population=options.get("population"),
        elite=options.get("elite"),
        trial=trial,
        workers=workers or default_workers(),
        **_given(
            crosscheck_step=options.get("crosscheck_step"),
            seed=options.get("seed"),
            scheduler=scheduler,
            crosscheck=options.get("crosscheck"),
            crosscheck_every=options.get("crosscheck_every"),
            gap_tolerance=options.get("gap_tolerance"),
        ),
    )


def _given(**options: Any) -> dict[str, Any]:
    """The options given (not None)."""
    return {k: v for k, v in options.items() if v is not None}


def check_genes(robot: Morphology, source: str, field: str = "$.genes") -> GenomeLayout:
    """The robot's genome layout; OptionError naming `source` (e.g. `robot.json (--experiment
    3)`) and the genes' `field` in it if it has no gene to evolve."""
    layout = GenomeLayout.of(robot)
    if layout.size == 0:
        why = "every gene is fixed, or the robot has no muscles for phi and R"
        raise OptionError(f"{source}: {field}: leaves nothing to evolve ({why})")
    return layout


def check_work(
    robot: Morphology,
    settings: EvolutionSettings,
    source: str = "the morphology",
    field: str = "$.genes",
    available: int | None = None,
) -> None:
    """Refuse, before anything is written, a run that cannot work: no genes to evolve (named
    as in `source`, e.g. `robot.json (--experiment 3)`), a trial of too many steps, a
    population needing more than half the `available` memory [bytes] (default: what the
    system says is available). OptionError/SettingsError."""
    layout = check_genes(robot, source, field)
    trial_steps(settings.trial.time_for(robot), settings.trial.numerics.dt)
    need = settings.ga.population * (BYTES_PER_INDIVIDUAL + 64 * layout.size)
    have = available_memory() if available is None else available
    if have is not None and need > have / 2:
        raise OptionError(
            f"--population {settings.ga.population}: a generation needs about "
            f"{need / 1e9:.3g} GB of memory ({BYTES_PER_INDIVIDUAL // 1024} KiB per individual), "
            f"more than half of the {have / 1e9:.3g} GB available"
        )


def available_memory() -> int | None:
    """Bytes of memory available (Linux's MemAvailable), None if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


class PlotPacer:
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


@dataclass
class EvolveRun(FolderRun[EvolutionSettings, EvolutionState]):
    """An evolve run claimed in its folder and ready to evolve (`folder_run.FolderRun`), with
    the pacer of its fitness.png."""

    pacer: PlotPacer = field(default_factory=PlotPacer)

    def saved(self, record: GenerationRecord, state: EvolutionState) -> None:
        """After each generation: the checkpoint (and run.json the first time), history.csv and
        best.json, and fitness.png when the pacer says it is due."""
        write_checkpoint(self.out, state, self.robot, self.settings)
        self.folder.checkpoint_saved(self.info)
        refresh_outputs(self.robot, self.settings, state, self.out, self.pacer)


def _stored(robot: Morphology, settings: EvolutionSettings) -> dict[str, Any]:
    """A checkpoint's settings by the name of the option that sets each."""
    return {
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
        "crosscheck_step": settings.crosscheck_step,
        "periodic": settings.trial.periodic,
    }


def check_given(options: dict[str, Any], made: EvolutionSettings | None) -> None:
    """OptionError for a --crosscheck that is no level and, on a resume (`made`: the
    checkpoint's settings), for a step option of another engine than the run's."""
    crosscheck = options.get("crosscheck")
    if crosscheck is not None and crosscheck not in CROSSCHECK_LEVELS:
        raise OptionError(
            f"--crosscheck: must be one of {', '.join(CROSSCHECK_LEVELS)}, not {crosscheck!r}"
        )
    if made is not None:
        check_steps(
            made.trial.engine, options.get("reference_step"), options.get("crosscheck_step")
        )


#: `morpho evolve`'s runs, for `folder_run.begin`, `start` and `resume`.
KIND: RunKind[EvolutionSettings, EvolutionState, EvolveRun] = RunKind(
    command="evolve",
    noun="run",
    count="generations",
    evolved="evolved",
    suffix="",
    run=EvolveRun,
    done=lambda state: state.generations_done,
    settings_of=settings_of,
    check_work=check_work,
    read_checkpoint=read_checkpoint,
    stored=_stored,
    check_given=check_given,
)


def refresh_outputs(
    robot: Morphology,
    settings: EvolutionSettings,
    state: EvolutionState,
    out: Path,
    pacer: PlotPacer,
) -> None:
    """Rewrite history.csv and best.json (and fitness.png when due) from a running state."""
    result = result_of(robot, settings, state, state.history[-1].elapsed)
    atomic_write(out / "history.csv", history_csv(result))
    atomic_write(out / "best.json", json.dumps(best_record(result), indent=2) + "\n")
    if pacer.due():
        started = time.perf_counter()
        plot_fitness(result, out / "fitness.png")
        pacer.drew(started)


def final_files(render: bool) -> str:
    """The files `write_outputs` writes, for the line before it starts."""
    files = "history.csv, best.json, fitness.png, run.json, the film strip"
    return files + (", GIF, player and MP4" if render else "")


def write_outputs(result: EvolutionResult, out: Path, info: dict[str, Any], render: bool) -> None:
    """history.csv, best.json, fitness.png, run.json, the film strip (and with `render` the
    GIF, HTML player and MP4)."""
    write_run(result, out, info)
    formats: tuple[str, ...] = ("strip",)
    if render:
        formats += ("gif", "html", "mp4")
    render_run(out, formats)


def estimate(robot: Morphology, settings: EvolutionSettings, state: EvolutionState | None) -> float:
    """Seconds the run should take: from the generations already run (a resume), else from a
    probe: one evaluation batch of the size a worker gets (`chunks_per_worker` per worker) of
    random genomes over the gene box, evaluated as a worker does (with the cross-check of every
    individual when the run has it) for `PROBE_TIME` simulated seconds, scaled to the trial
    time, the population and the workers, plus the run's final checks (`FINAL_TRIALS`). An
    upper bound more than a forecast: trials that reach the goal, blow up or repeat a period
    end early, more so as the population evolves."""
    left = settings.generations - (state.generations_done if state else 0)
    if state is not None and state.history:
        return state.history[-1].elapsed / state.generations_done * left
    layout = GenomeLayout.of(robot)
    parallel = min(settings.workers, default_workers()) if settings.scheduler is None else 1
    trials = max(settings.ga.population - settings.ga.elite, 1)
    chunks = chunks_per_worker(settings.trial.engine) * parallel
    batch = max(1, min(trials, math.ceil(trials / chunks)))
    genomes = np.random.default_rng(0).uniform(layout.low, layout.high, (batch, layout.size))
    trial_time = settings.trial.time_for(robot)
    probe = replace(settings.trial, trial_time=min(trial_time, PROBE_TIME))
    reference = None
    if settings.population_checked:
        reference = replace(settings.reference_trial(), trial_time=probe.trial_time)
    terms = robot.environment.fitness
    # the first call pays the engine's start-up (a compiled kernel's first use compiles it)
    evaluate_batch(robot, layout, genomes[:1], probe, terms, reference)
    t0 = time.perf_counter()
    evaluate_batch(robot, layout, genomes, probe, terms, reference)
    per_trial = (time.perf_counter() - t0) / batch * trial_time / probe.time_for(robot)
    # Each generation: its new genomes on the workers, then its champion's behaviour here.
    return (left * (trials / parallel + 1) + FINAL_TRIALS) * per_trial


def start_line(run: EvolveRun) -> str:
    """What the run is, where it writes and about how long it takes."""
    robot, settings, state = run.robot, run.settings, run.state
    what = f"experiment {run.experiment}" if run.experiment else "the file's genes and fitness"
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
        about = f"about {duration_text(estimate(robot, settings, state))}"
    except MorphoError:
        about = "time unknown"
    return (
        f"evolving {robot.name} ({what}): {GenomeLayout.of(robot).size} genes, population "
        f"{settings.ga.population} x {settings.generations} generations{done}, trial "
        f"{settings.trial.time_for(robot):g} s on {settings.trial.engine} (dt "
        f"{settings.trial.numerics.dt:.3g} s{inner}), {where}; writing {run.out}/; {about}"
    )


def check_text(state: EvolutionState, markup: bool = False) -> str:
    """'ref 0.91': the latest cross-checked champion's reference fitness, and how many distinct
    champions the cross-check flagged so far (in red with rich `markup`)."""
    checked = [c for c in map(state.check_of, state.history) if is_crosscheck(c)]
    if not checked:
        return ""
    flagged = sum(1 for c in state.checks.values() if c.flagged)
    text = f"ref {checked[-1].reference_fitness:.3f}"
    if not flagged:
        return text
    return text + (f" [red]{flagged} flagged[/red]" if markup else f" {flagged} flagged")


def generation_line(record: GenerationRecord, state: EvolutionState, total: int) -> str:
    """One plain line for a log: generation, best so far, mean, cross-check, time."""
    done = state.generations_done
    left = record.elapsed / done * (total - done)
    check = check_text(state)
    return (
        f"generation {record.generation} ({done}/{total})  best {state.best.fitness:.4f} (of "
        f"generation {state.best_generation})  mean {record.mean:.4f}"
        + (f"  {check}" if check else "")
        + f"  {record.elapsed:.1f} s"
        + (f", about {duration_text(left)} left" if done < total else "")
    )


def result_lines(result: EvolutionResult, out: Path) -> list[tuple[str, bool]]:
    """A run's closing lines, as (line, is a warning): the result, why it was chosen when it is
    not simply the fittest, and its checks (`report.check_lines`)."""
    last = result.history[-1]
    chaotic = " (chaotic: its fitness is not a property of the model)"
    lines = [
        (
            f"result: fitness {result.chosen.fitness:.4f} (generation {result.chosen_generation})"
            f"{chaotic if result.is_chaotic(result.chosen_genome) else ''}; "
            f"generation {last.generation} mean {last.mean:.4f}; {result.wall_time:.1f} s; "
            f"wrote {out}/",
            False,
        )
    ]
    if result.chosen_generation != result.best_generation or result.is_flagged(
        result.chosen_genome
    ):
        lines.append((f"note: result chosen: {choice(result)}", True))
    return lines + check_lines(result, out)
