"""Reproduce the paper's four experiments: repeated seeded runs, set beside the reported results.

The unit of work is a *cell* (`Cell`): a robot, an experiment, a seed, a run size and an engine,
run with `morpho.evolve` into its own run folder, whose result.json caches the run under the
cell's key (`run_cell`): a cell whose folder holds the result of the same key is read back, not
run again, so an interrupted reproduction continues where it stopped; a folder holding the
finished run of another key is refused, never replaced (`check_folders`). `run_cells` runs
cells in parallel (one process per run). `morpho study` (`morpho.apps.study`) runs its grid of cells
through the same functions.

`reproduce` runs every (experiment, seed) pair of the bundled robot on one engine into
OUT/ENGINE/expN/seedS/ and writes OUT/report.md from *every* finished run of the same size in
OUT, whatever engine it ran on: reproductions on two engines into one folder are set side by
side, claim by claim; finished runs of other sizes are listed, grouped by size. The report is
built in three steps: `statistics` (the numbers), `summary` (summary.json) and `markdown`
(report.md, with its figures):

- fitness_expN.png: the population's mean fitness per generation, mean over seeds with the
  min-max band across seeds, one colour per engine (Figs 5, 6, 8, 10);
- behaviours.png: the behaviour classes of the final populations, pooled over seeds;
- typical_expN_ENGINE.png: a film strip of a typical individual: the fittest individual of the
  class most common among the top quarter (by fitness) of the pooled final populations.

The paper's claims checked (section 3.4): exp. 2 ends above exp. 1; exp. 3 ends near 0.97
(within `TOLERANCE_3`); exp. 4 stalls near 0.6 (within `TOLERANCE_4`); the typical behaviours
are jump, crawl, walk, run. Each is judged per engine with its margin (how far inside (+) or
outside (−) the claim the mean is) beside the seeds' spread; the report says whether it holds
on every engine, some or none. Beside them, each run's champions: the result it holds up,
whether the cross-check flagged it, how many of its distinct champions were flagged or chaotic.
"""

from __future__ import annotations

import collections
import hashlib
import json
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field

from .. import behaviour, bundled
from .._files import atomic_write, pyplot, read_json, save_figure
from .._settings import Settings, settings
from ..crosscheck import CHAOS_SHIFT, CHAOS_TOLERANCE
from ..engines import DEFAULT_ENGINE, check_engine_name
from ..errors import SettingsError, UnreadableFile
from ..evaluate import kill_workers, stop_signals_blocked, worker_pool
from ..evolution import EvolutionResult, EvolutionSettings, evolve, genome_key, is_crosscheck
from ..experiments import EXPERIMENTS, apply_experiment, source_name
from ..experiments import load as load_with_preset
from ..ga import GASettings
from ..genome import GenomeLayout
from ..morphology import Morphology
from ..render.pictures import film_strip
from ..report import write_run
from ..runfolder import default_folder, folder_kind, prepare_out_folder
from ..trial import TrialSettings, record_trial
from .evolve_run import check_work

__all__ = [
    "PAPER",
    "PAPER_SIZE",
    "Cell",
    "OnRunDone",
    "ReproduceSettings",
    "RunSize",
    "Statistics",
    "Verdict",
    "behaviour_figure",
    "check_folders",
    "claim_folder",
    "finished_runs",
    "fitness_figure",
    "holds_a_reproduction",
    "markdown",
    "mean_sd",
    "other_sizes",
    "read_result",
    "reproduce",
    "run_cell",
    "run_cells",
    "run_in_processes",
    "run_folder",
    "run_line",
    "size_warning",
    "start_line",
    "statistics",
    "summary",
    "typical_strip",
    "verdicts",
    "write_report",
]

#: What the paper reports for each experiment (section 3.4).
PAPER = {
    1: {"final_mean": "low, rising slowly (Fig. 5)", "behaviour": "jump"},
    2: {"final_mean": "above exp. 1 (Fig. 6)", "behaviour": "crawl"},
    3: {"final_mean": "about 0.97 (Fig. 8)", "behaviour": "walk"},
    4: {"final_mean": "stalls near 0.6 (Fig. 10)", "behaviour": "run"},
}
TOLERANCE_3 = 0.05  # |final mean - 0.97| allowed for "about 0.97"
TOLERANCE_4 = 0.10  # |final mean - 0.6| allowed for "near 0.6"
#: The paper's run size (Table 3): generations, population, trial time [s].
PAPER_SIZE = {"generations": 100, "population": 100, "trial_time": 100.0}
#: Most seeds per experiment (reproduce --seeds, a study plan's seeds): bounds the cells built.
MAX_SEEDS = 1000


@dataclass(frozen=True)
class RunSize:
    """The size of a run; None means the paper's value (Table 3). trial_time in s."""

    generations: int | None = None
    population: int | None = None
    trial_time: float | None = None

    def as_key(self) -> dict[str, Any]:
        return {
            "generations": self.generations,
            "population": self.population,
            "trial_time": self.trial_time,
        }

    def describe(self) -> str:
        """'generations 4, population 12, trial time 30 s' (Table 3's values named so)."""
        g, p, t = self.generations, self.population, self.trial_time
        return (
            f"generations {g if g is not None else 'Table 3 (100)'}, population "
            f"{p if p is not None else 'Table 3 (100)'}, trial time "
            f"{f'{t:g} s' if t is not None else 'Table 3 (100 s)'}"
        )


@dataclass(frozen=True)
class Cell:
    """One run: `robot` (before the experiment's preset) named `morphology`, experiment, seed,
    engine and size. `fitness` replaces the preset's terms (a study's alternative reading);
    `pinned` adds a digest of the prepared robot to the key, so that a changed variant is a
    new run, not a stale cache hit. `scheduler`: evaluate on this Dask cluster."""

    robot: Morphology
    morphology: str
    experiment: int
    seed: int
    engine: str = DEFAULT_ENGINE
    size: RunSize = field(default_factory=RunSize)
    fitness: tuple[str, ...] | None = None
    scheduler: str | None = None
    pinned: bool = False

    def prepared(self) -> Morphology:
        """The robot set up for the experiment (Tables 2-4), with `fitness` if given."""
        robot = apply_experiment(self.robot, self.experiment)
        if self.fitness is None:
            return robot
        data = robot.model_dump()
        data["environment"]["fitness"] = list(self.fitness)
        return Morphology.model_validate(data)

    def trial(self) -> TrialSettings:
        return TrialSettings(engine=self.engine, trial_time=self.size.trial_time)

    def settings(self) -> EvolutionSettings:
        """The run's settings: the experiment's preset at this size, on this engine's defaults."""
        return EvolutionSettings.of(
            self.experiment,
            generations=self.size.generations,
            population=self.size.population,
            trial=self.trial(),
            seed=self.seed,
            scheduler=self.scheduler,
        )

    def key(self) -> dict[str, Any]:
        """What result.json is cached under: equal keys, equal runs. `settings` holds what
        determines the history (`EvolutionSettings.determining`: the engine's settings, the
        periodic shortcut, the cross-check), so that a changed default is a new run."""
        return {**self._named(), "settings": self.settings().determining()}

    def _named(self) -> dict[str, Any]:
        """The key without `settings` (the whole key of results cached before it held them)."""
        key = {
            "experiment": self.experiment,
            "seed": self.seed,
            "engine": self.engine,
            "morphology": self.morphology,
            **self.size.as_key(),
        }
        if self.pinned:
            text = self.prepared().model_dump_json()
            key["robot_sha256"] = hashlib.sha256(text.encode()).hexdigest()
        return key

    def ran_in(self, folder: Path, key: dict[str, Any]) -> bool:
        """Whether `key`, read from `folder`'s result.json, is this cell's run. A key without
        `settings` (cached before the key held them) is this cell's when the rest is equal and
        the run.json beside it records this cell's trial settings, GA and seed (read as what
        they ran: a default that changed since, such as euler's step, makes it another run; the
        cross-check's settings are the defaults in every cell)."""
        if "settings" in key:
            return key == self.key()
        if key != self._named():
            return False
        robot = self.prepared()
        try:
            run = read_json(Path(folder) / "run.json")
            trial = TrialSettings.from_json(run["trial"])
            ran = (
                replace(trial, trial_time=trial.time_for(robot)),
                GASettings.from_json(run["ga"]),
            )
        except (UnreadableFile, SettingsError, TypeError, KeyError):
            return False
        settings = self.settings()
        wanted = replace(settings.trial, trial_time=settings.trial.time_for(robot))
        return ran == (wanted, settings.ga) and run.get("seed") == self.seed

    def describe(self) -> str:
        return f"{self.morphology} exp {self.experiment} seed {self.seed} on {self.engine}"


# Run folders: where a cell's run lives, and its cached result. (The one place of reproduce's
# folder handling: `morpho.runfolder` is to take it over.) -----------------------------------


def run_folder(out: Path, engine: str, exp: int, seed: int) -> Path:
    """The run folder of one (engine, experiment, seed) of a reproduction in `out`."""
    return Path(out) / engine / f"exp{exp}" / f"seed{seed}"


def read_result(folder: Path) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """(key, result summary) of the finished run in `folder`, read through the bounded reader;
    None where there is none (or it is not one of morpho's)."""
    try:
        saved = read_json(folder / "result.json")
        key, result = saved["key"], saved["result"]
    except (UnreadableFile, TypeError, KeyError):
        return None
    return (key, result) if isinstance(key, dict) and isinstance(result, dict) else None


def _write_result(folder: Path, key: dict[str, Any], result: dict[str, Any]) -> None:
    atomic_write(folder / "result.json", json.dumps({"key": key, "result": result}) + "\n")


def _differences(held: dict[str, Any], wanted: dict[str, Any], prefix: str = "") -> str:
    """'generations 4 (this run: 5), settings.trial.numerics.max_step 0.001 (this run:
    0.002)': where two keys differ, nested objects by their path (a key cached before it held
    the settings: 'the settings its run.json records')."""
    out = []
    for k in {**held, **wanted}:
        mine, theirs = held.get(k), wanted.get(k)
        if mine == theirs:
            continue
        if isinstance(mine, dict) and isinstance(theirs, dict):
            out.append(_differences(mine, theirs, f"{prefix}{k}."))
        elif k == "settings" and not prefix and mine is None:
            out.append("the settings its run.json records")
        else:
            out.append(f"{prefix}{k} {mine} (this run: {theirs})")
    return ", ".join(out)


def holds_a_reproduction(out: Path) -> bool:
    """A folder of morpho's reproductions (`runfolder.folder_kind`), or of the layout before
    runs were grouped by engine (OUT/expN/seedS)."""
    return folder_kind(out) == "reproduce" or any(Path(out).glob("exp*/seed*/result.json"))


def claim_folder(settings: ReproduceSettings, out: Path | None) -> Path:
    """The reproduction's folder `out` (default: runs/reproduce-DATE), made and checked before
    any run: a robot that cannot run (`check_robot`, before the folder is made), a folder
    holding something else than reproductions, or a finished run of another size in a cell's
    folder (`check_folders`: it would be replaced), is refused, one line."""
    settings.check_robot()
    out = out or default_folder("reproduce")
    prepare_out_folder(out, "reproduction", holds_a_reproduction)
    check_folders(settings.jobs(out))
    return out


def check_folders(jobs: Iterable[tuple[Cell, Path]]) -> None:
    """Refuse, before any run, a cell whose folder holds the finished run of another key
    (another size, robot or engine): it would be replaced. SettingsError, one line."""
    for cell, folder in jobs:
        held = read_result(folder)
        if held is not None and not cell.ran_in(folder, held[0]):
            raise SettingsError(
                f"{folder}: holds a finished run of other settings "
                f"({_differences(held[0], cell.key())}); it is kept: choose another --out, or "
                "move that run away"
            )


def run_cell(cell: Cell, folder: Path) -> tuple[dict[str, Any], bool]:
    """(result summary, read back) of one cell: the cached result if `folder` holds the run of
    this key, else one evolution run into `folder` with the behaviour of its final population,
    cached in result.json (written last: a folder without it is an unfinished run)."""
    folder = Path(folder)
    cached = read_result(folder)
    if cached is not None:
        if not cell.ran_in(folder, cached[0]):
            check_folders([(cell, folder)])  # raises: never replaced silently
        return cached[1], True
    robot = cell.prepared()
    trial = cell.trial()
    result = evolve(robot, cell.settings())
    folder.mkdir(parents=True, exist_ok=True)
    write_run(result, folder, {"experiment": cell.experiment, "morphology_source": cell.morphology})
    classes, descriptors = population_behaviour(robot, result.final_population, trial)
    population = {
        "fitness": result.final_fitness.tolist(),
        "classes": classes,
        "genomes": result.final_population.tolist(),
        "descriptors": descriptors,
    }
    atomic_write(folder / "population.json", json.dumps(population) + "\n")
    summary = {
        "experiment": cell.experiment,
        "seed": cell.seed,
        "engine": cell.engine,
        "mean": [r.mean for r in result.history],
        "best": [r.best for r in result.history],
        "champions": champions(result),
        "wall_time_s": result.wall_time,
        **population,
    }
    _write_result(folder, cell.key(), summary)
    return summary, False


def _run_job(cell: Cell, folder: str) -> tuple[dict[str, Any], bool]:
    return run_cell(cell, Path(folder))


#: on_done(cell, result summary, read back, runs finished, runs in all), called as each run ends.
OnRunDone = Callable[[Cell, dict[str, Any], bool, int, int], None]


def run_cells(
    jobs: Sequence[tuple[Cell, Path]], workers: int = 1, on_done: OnRunDone | None = None
) -> None:
    """Run every (cell, folder) with `run_cell`, `workers` runs in parallel (one process per
    run; 1: here, one after another), after `check_folders` refused any conflict."""
    check_folders(jobs)
    total = len(jobs)
    finished = 0

    def done(cell: Cell, outcome: tuple[dict[str, Any], bool]) -> None:
        nonlocal finished
        finished += 1
        if on_done:
            on_done(cell, outcome[0], outcome[1], finished, total)

    # Read-back cells are reported first, without a worker.
    todo = []
    for cell, folder in jobs:
        cached = read_result(folder)
        if cached is not None:
            done(cell, (cached[1], True))
        else:
            todo.append((cell, str(folder)))
    run_in_processes(_run_job, todo, workers, lambda item, outcome: done(item[0], outcome))


def run_in_processes(
    job: Callable[..., Any],
    items: Sequence[tuple[Any, ...]],
    workers: int,
    done: Callable[[tuple[Any, ...], Any], None],
) -> None:
    """`job(*item)` for every item, `workers` processes at once (one process per item; 1:
    here, one after another), `done(item, result)` as each ends. `job` must pickle (a
    module-level function). Ctrl-C, SIGTERM or a failed job abandons the ones in flight at
    once: their workers are killed, not waited for."""
    if workers > 1 and len(items) > 1:
        pool = worker_pool(min(workers, len(items)))  # its workers ignore Ctrl-C and SIGTERM
        try:
            with stop_signals_blocked():  # the workers start as the tasks are submitted
                futures = {pool.submit(job, *item): item for item in items}
            for future in as_completed(futures):
                done(futures[future], future.result())
        except BaseException:
            # (a finished run's result.json is written last, so an abandoned one leaves
            # nothing that reads as finished)
            kill_workers(pool)
            pool.shutdown(cancel_futures=True)
            raise
        pool.shutdown()
    else:
        for item in items:
            done(item, job(*item))


def population_behaviour(
    robot: Morphology, genomes: np.ndarray, trial: TrialSettings
) -> tuple[list[str], list[dict[str, Any]]]:
    """Behaviour class and descriptors of each genome, from trials recorded at 30 Hz with
    `trial`'s settings (the engine the runs evolved on)."""
    layout = GenomeLayout.of(robot)
    classes, descriptors = [], []
    for genome in genomes:
        recorded = record_trial(robot, layout.decode(genome), trial)
        d = behaviour.describe(robot, recorded)
        classes.append(behaviour.classify(d))
        descriptors.append(d.as_dict())
    return classes, descriptors


def champions(result: EvolutionResult) -> dict[str, Any]:
    """The run's chosen result and what its cross-check and chaos tests said of its
    champions (distinct genomes): checked against the reference, flagged, chaos-tested,
    chaotic; the chosen result's perturbation spread; the last generation's population
    cross-check (None where not run)."""
    genome = result.chosen_genome
    check = result.check_of(genome)
    distinct = {genome_key(r.best_genome) for r in result.history}
    records = [result.checks[k] for k in distinct if k in result.checks]
    last = result.history[-1]
    population = None
    if np.isfinite(last.gap_median):
        population = {
            "gap_median": last.gap_median,
            "gap_p90": last.gap_p90,
            "gap_over_tolerance": last.gap_over,
            "rank_correlation": last.rank_correlation,
        }
    spread = None
    if result.spread is not None:
        spread = {"base": result.spread.base, "spread": result.spread.spread}
    return {
        "result": {
            "fitness": result.chosen.fitness,
            "generation": result.chosen_generation,
            "reference_fitness": check.reference_fitness if is_crosscheck(check) else None,
            "flagged": result.is_flagged(genome),
            "chaotic": result.is_chaotic(genome),
            "class": result.behaviour_of(genome)["class"],
            "spread": spread,
        },
        "distinct": len(distinct),
        "crosschecked": sum(map(is_crosscheck, records)),
        "flagged": sum(c.flagged for c in records),
        "chaos_tested": sum(c.chaos is not None for c in records),
        "chaotic": sum(bool(c.chaotic) for c in records),
        "population_gap": population,
    }


@settings
class ReproduceSettings(Settings):
    """Which runs to make (a size of None is the paper's, Table 3)."""

    experiments: tuple[int, ...] = (1, 2, 3, 4)
    """The paper's experiments to run, by number."""
    seeds: Annotated[int, Field(ge=1, le=MAX_SEEDS)] = 5
    """Runs (seeds 0..N-1) per experiment."""
    generations: int | None = None
    """Generations of every run; None: the paper's."""
    population: int | None = None
    """Population of every run; None: the paper's."""
    trial_time: float | None = None
    """Trial time [s] of every run; None: the paper's."""
    workers: Annotated[int, Field(ge=1)] = 1
    """Runs at once, one process each (each run evaluates in its own process)."""
    morphology: str = "quadruped"
    """The robot, a bundled name or a file; runs of any robot but the bundled quadruped are
    cached under its digest too (`Cell.pinned`), so that an edited file is a new run, not a
    stale cache hit."""
    scheduler: str | None = None
    """A Dask scheduler's address to evaluate on (the runs then go one after another)."""
    engine: str = DEFAULT_ENGINE
    """The engine the runs evolve on, with its default step and, but on the reference itself,
    the default cross-check of every individual."""

    def __post_init__(self) -> None:
        bad = [e for e in self.experiments if e not in EXPERIMENTS]
        if bad or not self.experiments:
            raise SettingsError(
                f"ReproduceSettings.experiments: must be among {sorted(EXPERIMENTS)}, got "
                f"{bad or '[]'}"
            )
        if len(set(self.experiments)) < len(self.experiments):
            raise SettingsError(
                f"ReproduceSettings.experiments: an experiment is named twice, got "
                f"{list(self.experiments)}"
            )
        check_engine_name(self.engine, "engine")
        try:  # the runs' own settings, refused here rather than in the first run
            EvolutionSettings.of(
                self.experiments[0], generations=self.generations, population=self.population
            )
        except SettingsError as e:
            if "GASettings.elite" in str(e):
                raise SettingsError(
                    f"ReproduceSettings.population: must be more than the GA's "
                    f"{GASettings().elite} elites, got {self.population}"
                ) from None
            raise

    @property
    def run_size(self) -> RunSize:
        return RunSize(self.generations, self.population, self.trial_time)

    def size(self) -> dict[str, Any]:
        """What makes runs comparable in one report: the robot and the run size."""
        return {"morphology": self.morphology, **self.run_size.as_key()}

    def is_the_quadruped(self) -> bool:
        """Whether `morphology` resolves to the bundled quadruped's file, whose runs are keyed
        by its name alone (docs/reproduce's are cached so); a file of the same name in the
        working folder is not it."""
        here = bundled.resolve(self.morphology).resolve()
        return here == bundled.bundled_morphologies()["quadruped"].resolve()

    def check_robot(self) -> None:
        """Refuse, before any folder is made, a robot that does not load or cannot run one of
        the experiments, as `morpho evolve` would (one line naming the robot and the
        experiment: MorphologyError, OptionError, SettingsError)."""
        for e in self.experiments:
            robot = load_with_preset(self.morphology, e)
            run = Cell(robot, self.morphology, e, 0, self.engine, self.run_size).settings()
            check_work(robot, run, source=source_name(self.morphology, e))

    def jobs(self, out: Path) -> list[tuple[Cell, Path]]:
        """(cell, run folder) of every (experiment, seed), experiments in order."""
        robot = bundled.load(self.morphology)
        pinned = not self.is_the_quadruped()
        cells = [
            Cell(
                robot,
                self.morphology,
                e,
                seed,
                self.engine,
                self.run_size,
                None,
                self.scheduler,
                pinned,
            )
            for e in self.experiments
            for seed in range(self.seeds)
        ]
        return [(c, run_folder(out, c.engine, c.experiment, c.seed)) for c in cells]


def reproduce(settings: ReproduceSettings, out: Path, on_done: OnRunDone | None = None) -> Path:
    """Run the experiments on `settings.engine`, write their run folders, and OUT/report.md
    from every finished run of the same size in OUT (`write_report`); return the report's path.
    A folder holding a finished run of another size is refused before any run (SettingsError).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = settings.jobs(out)
    run_cells(jobs, settings.workers if settings.scheduler is None else 1, on_done)
    return write_report(settings, out)


def start_line(settings: ReproduceSettings, out: Path) -> str:
    """What a reproduction runs, how many at once, and where it writes."""
    total = len(settings.experiments) * settings.seeds
    at_once = (
        f"evaluated on {settings.scheduler}"
        if settings.scheduler
        else f"{min(settings.workers, total)} at once"
    )
    return (
        f"reproducing experiments {', '.join(map(str, settings.experiments))} × "
        f"{settings.seeds} seed(s) of {settings.morphology} on {settings.engine} "
        f"({settings.run_size.describe()}): {total} runs, {at_once}; writing {out}/"
    )


def run_line(cell: Cell, result: dict[str, Any], cached: bool, done: int, total: int) -> str:
    """One plain line per finished run: which, its final average and result, its time."""
    ch = result["champions"]["result"]
    how = "read back" if cached else f"{result['wall_time_s']:.1f} s"
    return (
        f"run {done}/{total}: {cell.describe()}: final average {result['mean'][-1]:.3f}, "
        f"result {ch['fitness']:.3f} ({ch['class']}), {how}"
    )


# Statistics: the numbers of a report, from the runs' result summaries ----------------------


def size_warning(settings: ReproduceSettings | RunSize, seeds: int | None = None) -> str | None:
    """A warning when the runs are smaller than the paper's (Table 3) or there is one seed
    (`seeds`: the fewest of any experiment; default: the ReproduceSettings' seeds), naming what
    is smaller; None at the paper's size with several seeds."""
    if isinstance(settings, ReproduceSettings):
        size, seeds = settings.run_size, settings.seeds if seeds is None else seeds
    elif seeds is None:
        raise SettingsError("size_warning: the number of seeds is needed with a RunSize")
    else:
        size = settings
    small = [
        f"{name.replace('_', ' ')} {value:g} (paper {PAPER_SIZE[name]:g})"
        for name in PAPER_SIZE
        if (value := getattr(size, name)) is not None and value < PAPER_SIZE[name]
    ]
    if seeds < 2:
        small.append("1 seed (no spread across seeds)")
    if not small:
        return None
    return (
        "**Warning: far below the paper's size** — " + ", ".join(small) + ". The fitness "
        "figures and the agreement verdicts below show that the pipeline runs; they are no "
        "evidence for or against the paper."
    )


@dataclass(frozen=True)
class Verdict:
    """One claim judged on one engine: `margin` > 0 how far inside the claim the mean is, < 0
    how far outside; `spread` the seeds' spread (sd) it is set against."""

    claim: str
    paper: str
    morpho: str
    holds: bool
    margin: float
    spread: float

    def judged(self) -> str:
        """'holds (margin +0.021, spread 0.012)'; 'within the seeds' spread' when |margin| is
        smaller than the spread."""
        tie = "; within the seeds' spread" if abs(self.margin) < self.spread else ""
        word = "holds" if self.holds else "does not"
        return f"{word} (margin {self.margin:+.3f}, seeds' sd {self.spread:.3f}{tie})"


def verdicts(final: dict[int, np.ndarray]) -> list[Verdict]:
    """The final-fitness claims that can be checked on these final means (exp -> per seed)."""
    out = []
    m = {e: float(v.mean()) for e, v in final.items()}
    sd = {e: float(v.std()) for e, v in final.items()}
    if 1 in m and 2 in m:
        gap = m[2] - m[1]
        spread = float(np.hypot(sd[1], sd[2]))
        note = " (smaller than the spread across seeds)" if abs(gap) < spread else ""
        morpho = f"{m[2]:.3f} vs {m[1]:.3f}{note}"
        out.append(Verdict("exp. 2 ends above exp. 1", "yes", morpho, gap > 0, gap, spread))
    for e, target, tolerance, claim, paper in (
        (3, 0.97, TOLERANCE_3, "exp. 3 final average", "about 0.97"),
        (4, 0.6, TOLERANCE_4, "exp. 4 final average", "near 0.6"),
    ):
        if e in m:
            margin = tolerance - abs(m[e] - target)
            out.append(Verdict(claim, paper, f"{m[e]:.3f}", margin >= 0, margin, sd[e]))
    return out


def typical(runs: list[dict]) -> tuple[str, int, int]:
    """(class, run index, individual index) of the typical individual (module docstring)."""
    pool = [
        (f, c, i, j)
        for i, r in enumerate(runs)
        for j, (f, c) in enumerate(zip(r["fitness"], r["classes"], strict=True))
    ]
    pool.sort(key=lambda p: -p[0])
    top = pool[: max(1, len(pool) // 4)]
    label = collections.Counter(p[1] for p in top).most_common(1)[0][0]
    f, c, i, j = next(p for p in pool if p[1] == label)
    return label, i, j


def _champion_row(runs: list[dict]) -> dict[str, Any]:
    """The champions of one (engine, experiment)'s runs, counted and listed."""
    ch = [r["champions"] for r in runs]
    res = [c["result"] for c in ch]
    return {
        "result_fitness": [r["fitness"] for r in res],
        "reference_fitness": [
            r["reference_fitness"] for r in res if r["reference_fitness"] is not None
        ],
        "results_flagged": sum(bool(r["flagged"]) for r in res),
        "results_chaotic": sum(bool(r["chaotic"]) for r in res),
        "result_spread": [r["spread"]["spread"] for r in res if r.get("spread")],
        "champions": sum(c["distinct"] for c in ch),
        "crosschecked": sum(c["crosschecked"] for c in ch),
        "flagged": sum(c["flagged"] for c in ch),
        "chaos_tested": sum(c["chaos_tested"] for c in ch),
        "chaotic": sum(c["chaotic"] for c in ch),
        "population_gap": [c["population_gap"] for c in ch if c["population_gap"]],
    }


@dataclass(frozen=True)
class Statistics:
    """The numbers of a report: `runs` engine -> experiment -> result summaries (by seed),
    the final means per seed, the behaviour classes, the claims judged per engine, the
    typical individual of each (engine, experiment) and the champions' rows."""

    runs: dict[str, dict[int, list[dict]]]
    engines: list[str]
    experiments: list[int]
    final: dict[str, dict[int, np.ndarray]]
    classes: dict[tuple[str, int], collections.Counter]
    claims: dict[str, dict[str, Verdict]]  # claim -> engine -> verdict
    typical: dict[tuple[str, int], tuple[str, int, int]]
    champions: dict[tuple[str, int], dict[str, Any]]

    def typical_agrees(self) -> dict[int, dict[str, bool]]:
        """experiment -> engine -> the typical behaviour is the paper's."""
        out: dict[int, dict[str, bool]] = {}
        for (engine, e), (label, _, _) in self.typical.items():
            out.setdefault(e, {})[engine] = label == PAPER[e]["behaviour"]
        return out


def statistics(runs: dict[str, dict[int, list[dict]]]) -> Statistics:
    """Statistics of the finished runs `runs` (engine -> experiment -> result summaries)."""
    engines = list(runs)
    final = {
        engine: {e: np.array([r["mean"][-1] for r in rs]) for e, rs in by_exp.items()}
        for engine, by_exp in runs.items()
    }
    claims: dict[str, dict[str, Verdict]] = {}
    for engine in engines:
        for v in verdicts(final[engine]):
            claims.setdefault(v.claim, {})[engine] = v
    cells = [(g, e) for e in sorted({e for b in runs.values() for e in b}) for g in engines]
    cells = [(g, e) for g, e in cells if e in runs[g]]
    return Statistics(
        runs=runs,
        engines=engines,
        experiments=sorted({e for by_exp in runs.values() for e in by_exp}),
        final=final,
        classes={
            (g, e): collections.Counter(c for r in runs[g][e] for c in r["classes"])
            for g, e in cells
        },
        claims=claims,
        typical={(g, e): typical(runs[g][e]) for g, e in cells},
        champions={(g, e): _champion_row(runs[g][e]) for g, e in cells},
    )


def finished_runs(
    out: Path, size: dict[str, Any] | None = None
) -> dict[str, dict[int, list[dict]]]:
    """engine -> experiment -> the finished runs (result summaries, by seed) in OUT/ENGINE/
    expN/seedS of the same size as `size` (`ReproduceSettings.size()`; None: of any size);
    the default engine first, then the others by name. Copies (seed0-backup) and strays
    are skipped."""
    found: dict[str, dict[int, list[dict]]] = {}
    for engine, e, key, result in _held_runs(out):
        if size is None or {k: key.get(k) for k in size} == size:
            found.setdefault(engine, {}).setdefault(e, []).append(result)
    return {name: found[name] for name in _engine_order(found)}


def _held_runs(out: Path) -> Iterable[tuple[str, int, dict, dict]]:
    """(engine, experiment, key, result) of every finished run in OUT/ENGINE/expN/seedS."""
    for engine_dir in sorted(p for p in Path(out).iterdir() if p.is_dir()):
        for e in EXPERIMENTS:
            seed_dirs = (engine_dir / f"exp{e}").glob("seed*")
            for seed_dir in sorted(seed_dirs, key=lambda p: p.name.zfill(12)):
                cached = read_result(seed_dir)
                if cached is None:
                    continue  # not a finished run (or not one of morpho's)
                key, result = cached
                if seed_dir.name != f"seed{key.get('seed')}":
                    continue  # a copy (seed0-backup), not the run of its folder
                if key.get("engine") != engine_dir.name or key.get("experiment") != e:
                    continue
                yield engine_dir.name, e, key, result


def other_sizes(out: Path, size: dict[str, Any]) -> dict[str, collections.Counter]:
    """The finished runs in OUT of sizes other than `size`: 'morphology M, generations ...'
    -> Counter of 'ENGINE exp. N' -> runs."""
    found: dict[str, collections.Counter] = {}
    for engine, e, key, _ in _held_runs(out):
        held = {k: key.get(k) for k in size}
        if held != size:
            name = (
                f"morphology {held['morphology']}, "
                + RunSize(held["generations"], held["population"], held["trial_time"]).describe()
            )
            found.setdefault(name, collections.Counter())[f"{engine} exp. {e}"] += 1
    return found


def _engine_order(names: Iterable[str]) -> list[str]:
    """The default engine first, then the others by name."""
    return sorted(names, key=lambda name: (name != DEFAULT_ENGINE, name))


# Summary: summary.json -----------------------------------------------------------------------


def summary(stats: Statistics, size: dict[str, Any]) -> dict[str, Any]:
    """The report's numbers as JSON-ready data (summary.json)."""
    s = stats
    champions: dict[str, dict[int, Any]] = {}
    for (g, e), row in s.champions.items():
        champions.setdefault(g, {})[e] = {k: v for k, v in row.items() if k != "population_gap"}
    return {
        "size": size,
        "experiments": s.experiments,
        "engines": s.engines,
        "seeds": {g: {e: len(rs) for e, rs in by_exp.items()} for g, by_exp in s.runs.items()},
        "final_mean": {g: {e: v.tolist() for e, v in f.items()} for g, f in s.final.items()},
        "classes": {g: {e: dict(s.classes[g, e]) for e in s.runs[g]} for g in s.engines},
        "checks": [
            {
                "claim": claim,
                "paper": next(iter(by_engine.values())).paper,
                "morpho": {g: v.morpho for g, v in by_engine.items()},
                "agrees": {g: v.holds for g, v in by_engine.items()},
                "margin": {g: v.margin for g, v in by_engine.items()},
                "spread": {g: v.spread for g, v in by_engine.items()},
            }
            for claim, by_engine in s.claims.items()
        ],
        "typical_agrees": s.typical_agrees(),
        "champions": champions,
    }


# Markdown: report.md and its figures -------------------------------------------------------

#: Colours of the engines in the figures, in report order.
_ENGINE_COLOURS = ("C0", "C1", "C2", "C4")


def fitness_figure(exp: int, by_engine: dict[str, list[dict]], title: str = "") -> Any:
    """The population's mean fitness per generation, mean over seeds with the min-max band,
    one colour per engine (`by_engine`: engine -> its runs of experiment `exp`)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=110)
    for colour, (engine, runs) in zip(_ENGINE_COLOURS, by_engine.items(), strict=False):
        mean = np.array([r["mean"] for r in runs])
        best = np.array([r["best"] for r in runs])
        g = np.arange(mean.shape[1])
        label = f"{engine}, {len(runs)} seeds"
        ax.fill_between(g, mean.min(0), mean.max(0), color=colour, alpha=0.2)
        ax.plot(g, mean.mean(0), color=colour, lw=2, label=f"{label}: average (band: min-max)")
        ax.plot(g, best.mean(0), color=colour, lw=1, ls="--", label=f"{label}: best")
    ax.set_xlabel("generation")
    ax.xaxis.get_major_locator().set_params(integer=True)  # no generation 0.5
    ax.set_ylabel(" × ".join(EXPERIMENTS[exp].fitness))
    ax.set_ylim(0, 1.02)
    ax.set_title(title or f"experiment {exp}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    return fig


def behaviour_figure(dist: dict[tuple[str, int], collections.Counter], path: Path) -> None:
    """Stacked shares of the behaviour classes per (label, experiment) of `dist`, in order."""
    plt = pyplot()
    cells = list(dist)
    fig, ax = plt.subplots(figsize=(max(5.5, 1.0 * len(cells) + 2.5), 3.4), dpi=110)
    bottom = np.zeros(len(cells))
    labels = [f"exp {e}\n{name}" for name, e in cells]
    for name in behaviour.CLASSES:
        share = np.array([dist[c][name] / max(sum(dist[c].values()), 1) for c in cells])
        ax.bar(labels, share, bottom=bottom, color=behaviour.CLASS_COLOURS[name], label=name)
        bottom += share
    ax.set_ylabel("share of final population")
    ax.tick_params(axis="x", labelsize=7)
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7, bbox_to_anchor=(1.02, 1), loc="upper left")
    fig.tight_layout()
    save_figure(fig, path)


def typical_strip(
    robot: Morphology, run: dict, j: int, trial: TrialSettings, path: Path, title: str
) -> None:
    """A film strip of individual `j` of `run`'s final population, replayed with `trial`."""
    params = GenomeLayout.of(robot).decode(np.array(run["genomes"][j]))
    recorded = record_trial(robot, params, trial)
    film_strip(robot, params, path, trial=recorded, title=title)


def _holds(verdicts: dict[str, bool], engines: list[str]) -> str:
    """Where a claim holds, of the `engines` of the report (`verdicts`: engine -> holds, for
    the engines it was judged on): 'yes'/'no' with one engine; 'on both', 'on box2d3 only',
    'on neither' ...; an engine that did not run the claim's experiments is named as such."""
    holding = [g for g in engines if verdicts.get(g)]
    failing = [g for g in engines if g in verdicts and not verdicts[g]]
    missing = [g for g in engines if g not in verdicts]
    if len(engines) == 1:
        return "yes" if holding else "**no**"
    if not missing:
        if not failing:
            return "on both" if len(engines) == 2 else "on every engine"
        if not holding:
            return "**on neither**" if len(engines) == 2 else "**on none**"
        return "on " + ", ".join(holding) + " only"
    parts = [f"on {', '.join(holding)}"] if holding else []
    parts += [f"**not on {', '.join(failing)}**"] if failing else []
    return "; ".join(parts) + f" ({', '.join(missing)}: not run)"


def _old_layout(out: Path) -> list[Path]:
    """Run folders of the first reproductions' layout (OUT/expN/seedS, before the engine level),
    which the report does not read: they ran on the Box2D mappings before issue 11's fixes."""
    return sorted(p.parent for p in out.glob("exp*/seed*/result.json"))


def _nanmean(values: list[float], fmt: str, undefined: str = "—") -> str:
    """The mean of the finite values, formatted; `undefined` if there is none."""
    v = np.asarray(values, dtype=float)
    return f"{v[np.isfinite(v)].mean():{fmt}}" if np.isfinite(v).any() else undefined


def mean_sd(values: list[float] | np.ndarray) -> str:
    """'0.512 ± 0.034' over seeds ('(one seed)' for one value)."""
    v = np.asarray(values, dtype=float)
    return f"{v.mean():.3f} ± {v.std():.3f}" if len(v) > 1 else f"{v.mean():.3f} (one seed)"


def _population_gap(gaps: list[dict]) -> str:
    """The last generation's cross-check, mean over seeds: median, p90, share over, ρ."""
    if not gaps:
        return "—"
    parts = [
        _nanmean([g[k] for g in gaps], fmt)
        for k, fmt in (("gap_median", ".4f"), ("gap_p90", ".3f"), ("gap_over_tolerance", ".0%"))
    ]
    rho = [g["rank_correlation"] for g in gaps]
    return ", ".join([*parts, _nanmean(rho, ".2f", "n/a (constant fitness)")])


def _header(settings: ReproduceSettings, stats: Statistics, out: Path) -> list[str]:
    cells = ", ".join(
        f"{engine}: " + ", ".join(f"exp. {e} × {len(rs)}" for e, rs in by_exp.items())
        for engine, by_exp in stats.runs.items()
    )
    lines = [
        "# morpho reproduction of Uehara, Yokoi & Kakazu, section 3.4",
        "",
        f"Morphology `{settings.morphology}`; {settings.run_size.describe()}. Seeds per "
        f"experiment and engine: {cells}. Each engine at its default step; on every engine but "
        "the reference itself every individual is also scored on the reference (`--crosscheck "
        "all`). Run folders: `ENGINE/expN/seedS/`.",
        "",
    ]
    for g, by_exp in stats.runs.items():
        warning = size_warning(settings, min(len(r) for r in by_exp.values()))
        if warning:
            lines += [f"{g}: {warning}" if len(stats.engines) > 1 else warning, ""]
    old = _old_layout(out)
    if old:
        lines += [
            f"Not read: {len(old)} run folder(s) of the first reproductions' layout "
            "(`expN/seedS/`), "
            "made with the Box2D mappings before issue 11's fixes.",
            "",
        ]
    return lines


def _claims_table(stats: Statistics, small: Callable[[Iterable[str]], str]) -> list[str]:
    engines = stats.engines
    head = " | ".join(engines)
    lines = [
        "## The paper's claims",
        "",
        f"| claim | paper | {head} | holds |",
        "|---|---|" + "---|" * len(engines) + "---|",
    ]
    for claim, by_engine in stats.claims.items():
        values = [
            (by_engine[g].morpho + ("" if by_engine[g].holds else " (no)"))
            if g in by_engine
            else "—"
            for g in engines
        ]
        agrees = {g: v.holds for g, v in by_engine.items()}
        paper = next(iter(by_engine.values())).paper
        ties = [
            g for g in engines if g in by_engine and abs(by_engine[g].margin) < by_engine[g].spread
        ]
        tie = f"; within the seeds' spread on {', '.join(ties)}" if ties else ""
        lines.append(
            f"| {claim} | {paper} | "
            + " | ".join(values)
            + f" | {_holds(agrees, engines)}{small(agrees)}{tie} |"
        )
    return lines


def _champions_table(stats: Statistics) -> list[str]:
    lines = [
        "## Champions: cross-check and chaos",
        "",
        "Per run, the result it holds up (the fittest champion the cross-check did not flag) "
        "and its distinct champions (one per generation's best genome): cross-checked "
        "against the reference (every engine but the reference; flagged: fitness gap above "
        "the tolerance) and chaos-tested (fitness moves by more than "
        f"{CHAOS_TOLERANCE} with the start moved by {CHAOS_SHIFT:g} m or at half the step; "
        "every engine). Population: the last generation's cross-check, median and 90th "
        "percentile |gap|, share above the tolerance, Spearman rank correlation, mean over "
        "seeds (— where not run; n/a where a population of equal fitness has no rank "
        "correlation).",
        "",
        "| exp | engine | result fitness | on the reference | results flagged / chaotic "
        "| champions flagged | champions chaotic | population gap (median, p90, > tol, ρ) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (engine, e), row in sorted(stats.champions.items(), key=lambda c: c[0][1]):
        ref = row["reference_fitness"]
        n = len(row["result_fitness"])
        flagged = f"{row['flagged']} of {row['crosschecked']}" if row["crosschecked"] else "—"
        lines.append(
            f"| {e} | {engine} | {mean_sd(row['result_fitness'])} | "
            f"{mean_sd(ref) if ref else '—'} | "
            f"{row['results_flagged']} / {row['results_chaotic']} of {n} | {flagged} | "
            f"{row['chaotic']} of {row['chaos_tested']} | "
            f"{_population_gap(row['population_gap'])} |"
        )
    return lines


def markdown(settings: ReproduceSettings, stats: Statistics, out: Path) -> str:
    """report.md's text for `stats`, writing its figures into `out`."""
    engines, exps = stats.engines, stats.experiments
    small_runs = {
        g: size_warning(settings, min(len(r) for r in by_exp.values())) is not None
        for g, by_exp in stats.runs.items()
    }

    def small(judged: Iterable[str]) -> str:
        return " (too small a run to tell)" if any(small_runs[g] for g in judged) else ""

    lines = _header(settings, stats, out)
    head = " | ".join(engines)
    lines += ["## Average fitness (Figs 5, 6, 8, 10)", ""]
    for e in exps:
        by_engine = {g: stats.runs[g][e] for g in engines if e in stats.runs[g]}
        save_figure(fitness_figure(e, by_engine), out / f"fitness_exp{e}.png")
        lines.append(f"![experiment {e}](fitness_exp{e}.png)")
    lines += [
        "",
        "Final average fitness, mean ± sd over seeds (runs not made: —):",
        "",
        f"| exp | paper | {head} |",
        "|---|---|" + "---|" * len(engines),
    ]
    for e in exps:
        values = [mean_sd(stats.final[g][e]) if e in stats.final[g] else "—" for g in engines]
        lines.append(f"| {e} | {PAPER[e]['final_mean']} | " + " | ".join(values) + " |")
    lines += ["", *_claims_table(stats, small)]

    dist = {(g, e): stats.classes[g, e] for e in exps for g in engines if (g, e) in stats.classes}
    behaviour_figure(dist, out / "behaviours.png")
    lines += [
        "",
        "## Behaviour of the final populations (Figs 4, 7, 9, 11)",
        "",
        "Classes from `morpho.behaviour.classify` (docs/behaviour.md), each population "
        "classified on the engine it evolved on; *stand* and *tumble* are morpho's additions "
        "to the paper's jump, crawl, walk and run.",
        "",
        "![behaviour classes](behaviours.png)",
        "",
        "| exp | engine | classes (share of all final individuals) | typical (top quarter) "
        "| paper's typical | agrees |",
        "|---|---|---|---|---|---|",
    ]
    robot = bundled.load(settings.morphology)
    pictures = []
    for g, e in dist:
        total = sum(dist[g, e].values())
        shares = ", ".join(f"{c} {n / total:.0%}" for c, n in dist[g, e].most_common())
        label, i, j = stats.typical[g, e]
        ok = label == PAPER[e]["behaviour"]
        run = stats.runs[g][e][i]
        name = f"typical_exp{e}_{g}.png"
        title = (
            f"experiment {e} on {g}, seed {run['seed']}: {label}, fitness {run['fitness'][j]:.3f}"
        )
        trial = TrialSettings(engine=g, trial_time=settings.trial_time)
        typical_strip(apply_experiment(robot, e), run, j, trial, out / name, title)
        pictures.append(f"![typical individual, experiment {e}, {g}]({name})")
        lines.append(
            f"| {e} | {g} | {shares} | {label} | {PAPER[e]['behaviour']} | "
            f"{'yes' if ok else '**no**'}{small([g])} |"
        )
    agrees = stats.typical_agrees()
    lines += [
        "",
        *pictures,
        "",
        "| exp | typical behaviour is the paper's |",
        "|---|---|",
        *[f"| {e} | {_holds(agrees[e], engines)}{small(agrees[e])} |" for e in exps],
        "",
        *_champions_table(stats),
        "",
        "## Where morpho disagrees with the paper",
        "",
    ]
    disagree = [
        f"- {claim}: the paper says {next(iter(v.values())).paper}, morpho gets "
        + ", ".join(f"{v[g].morpho} on {g}" for g in engines if g in v)
        + "."
        for claim, v in stats.claims.items()
        if not all(x.holds for x in v.values())
    ]
    for (g, e), (label, _, _) in stats.typical.items():
        if label != PAPER[e]["behaviour"]:
            disagree.append(
                f"- experiment {e} on {g}: the paper's typical behaviour is "
                f"{PAPER[e]['behaviour']}, morpho's is {label}."
            )
    lines += disagree or ["- nowhere, on the claims checked above."]
    return "\n".join([*lines, *_other_sizes(out, settings.size())])


def _other_sizes(out: Path, size: dict[str, Any]) -> list[str]:
    """The section listing the finished runs of other sizes held in `out` (none: nothing)."""
    others = other_sizes(out, size)
    if not others:
        return [""]
    lines = [
        "",
        "## Other finished runs in this folder",
        "",
        "Runs of other sizes are not mixed into the figures and claims above; run `morpho "
        "reproduce` with their size into this folder for their report.",
        "",
    ]
    for name, counts in others.items():
        held = ", ".join(f"{where} × {n}" for where, n in sorted(counts.items()))
        lines.append(f"- {name}: {held}")
    return [*lines, ""]


def write_report(settings: ReproduceSettings, out: Path) -> Path:
    """OUT/report.md, its figures and OUT/summary.json from every finished run of the same size
    as `settings` in OUT, engines side by side; return the report's path."""
    out = Path(out)
    runs = finished_runs(out, settings.size())
    if not runs:
        raise SettingsError(f"{out}: no finished run of this size ({settings.size()}) to report")
    stats = statistics(runs)
    atomic_write(out / "summary.json", json.dumps(summary(stats, settings.size()), indent=2) + "\n")
    atomic_write(out / "report.md", markdown(settings, stats, out))
    return out / "report.md"
