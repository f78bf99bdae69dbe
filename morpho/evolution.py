"""An evolution run: the GA of `ga` asking, an `Evaluator` scoring, a history recorded.

`evolve` is the library entry point behind `morpho evolve`; it writes nothing itself (see
`report` and `checkpoint`), but hands its `EvolutionState` to an `on_generation` callback after
every generation, which is what checkpoints are made of. A run resumed from a state gives
exactly the history of an uninterrupted run: the GA's random stream of generation g is
`default_rng([seed, g])` and every evaluation is a pure function of its genome.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Annotated, Any, Literal, TypeGuard, get_args

import numpy as np
from pydantic import Field

from ._settings import NUMPY, Positive, Settings, settings
from .behaviour import champion_behaviour
from .crosscheck import (
    CROSSCHECK_STEP,
    DEFAULT_TOLERANCE,
    PERTURBATIONS,
    ChampionCheck,
    ChaosTest,
    CrossCheck,
    Mapper,
    Spread,
    chaos_test,
    crosscheck_many,
    perturbation_spread,
    population_gaps,
    reference_numerics,
)
from .engines import check_engine
from .errors import SettingsError
from .evaluate import DASK_CONNECT_TIMEOUT, Evaluation, Evaluator, evaluate_genome
from .experiments import EXPERIMENTS
from .ga import GASettings, GeneticAlgorithm
from .genome import GenomeLayout, Parameters
from .morphology import Morphology
from .trial import TrialSettings

__all__ = [
    "EvolutionResult",
    "EvolutionSettings",
    "CROSSCHECK_LEVELS",
    "EvolutionState",
    "GenerationRecord",
    "evolve",
    "genome_key",
    "chosen_record",
    "is_crosscheck",
    "result_of",
]


#: `EvolutionSettings.crosscheck` levels: every individual and the champions, the champions
#: only, nothing.
CrosscheckLevel = Literal["all", "champions", "off"]
CROSSCHECK_LEVELS: tuple[str, ...] = get_args(CrosscheckLevel)
#: What a stored settings record without the cross-check fields was run with (morpho 0.1:
#: the champions only, at 1/120 s; a value of its own, whatever today's CROSSCHECK_STEP).
_LEGACY_CROSSCHECK = {"crosscheck": "champions", "crosscheck_step": 1.0 / 120.0}


@settings
class EvolutionSettings(Settings):
    """Everything that determines a run besides the morphology (defaults: Table 3).

    `workers` and `scheduler` choose where evaluations run; they do not change the result. On
    the reference engine itself there is nothing to cross-check, but the champions still get
    the chaos test on the same schedule (unless `crosscheck` is "off"): a chaotic gait is a
    property of the model, not of an engine (see `morpho.crosscheck`).
    """

    generations: Annotated[int, Field(ge=1), NUMPY] = 100
    """Generations of the run."""
    ga: GASettings = field(default_factory=GASettings)
    """The GA's settings (Table 3)."""
    trial: TrialSettings = field(default_factory=TrialSettings)
    """How each individual's trial is simulated."""
    seed: Annotated[int, Field(ge=0), NUMPY] = 0
    """The seed of every random stream of the run."""
    workers: Annotated[int, Field(ge=1), NUMPY] = 1
    """Worker processes evaluating (the result does not depend on it)."""
    scheduler: str | None = None
    """A Dask scheduler's address to evaluate on instead of local processes, e.g.
    tcp://HOST:8786 (needs morpho[dask]; the result does not depend on it)."""
    crosscheck_every: Annotated[int, Field(ge=0), NUMPY] = 10
    """Re-run the champions not yet checked on the reference engine every this many
    generations and at the end, with the chaos test, one task each on the workers (0: never)."""
    gap_tolerance: Annotated[float, Field(ge=0), NUMPY] = DEFAULT_TOLERANCE
    """The largest fitness gap to the reference engine accepted; a larger one flags the
    champion."""
    scheduler_timeout: Annotated[float, Field(ge=0), NUMPY] = DASK_CONNECT_TIMEOUT
    """Seconds to wait for the Dask scheduler before giving up."""
    crosscheck: CrosscheckLevel = "all"
    """What is also scored on the reference engine: "all" every individual of every
    generation, in its batch (the history gains the population's gaps), and the champions;
    "champions" only those; "off" nothing."""
    crosscheck_step: Positive = CROSSCHECK_STEP
    """The reference's largest internal RK4 step [s] in the cross-check."""

    @classmethod
    def of(
        cls,
        experiment: int | None = None,
        *,
        generations: int | None = None,
        population: int | None = None,
        elite: int | None = None,
        trial: TrialSettings | None = None,
        **given: Any,
    ) -> EvolutionSettings:
        """Settings from what was given; None (or absent) means the experiment's preset (Table 3)
        when `experiment` is given, else the default. `given`: the other fields."""
        preset = EXPERIMENTS[experiment] if experiment is not None else None
        if preset is not None:
            generations = generations or preset.generations
            population = population or preset.population
        ga = {"population": population, "elite": elite}
        out = {"generations": generations, "trial": trial, **given}
        return cls(
            ga=GASettings(**{k: v for k, v in ga.items() if v is not None}),
            **{k: v for k, v in out.items() if v is not None},
        )

    @property
    def crosschecking(self) -> bool:
        """Champions are cross-checked (the run's engine is not the reference itself)."""
        return (
            self.crosscheck != "off"
            and self.crosscheck_every > 0
            and self.trial.engine != check_engine()
        )

    @property
    def chaos_testing(self) -> bool:
        """Champions get the chaos test, on every engine (with the cross-check where there is
        one)."""
        return self.crosscheck != "off" and self.crosscheck_every > 0

    @property
    def population_checked(self) -> bool:
        """Every individual is also scored on the reference."""
        return self.crosscheck == "all" and self.trial.engine != check_engine()

    def reference_trial(self) -> TrialSettings:
        """The cross-check's trial settings: the run's, on the reference at `crosscheck_step`,
        every trial simulated to its end (the yardstick takes no periodic shortcut)."""
        numerics = reference_numerics(self.trial.numerics, self.crosscheck_step)
        return replace(self.trial, engine=check_engine(), numerics=numerics, periodic=False)

    def determining(self) -> dict[str, Any]:
        """The settings that determine the history (not generations, workers or scheduler), as
        a JSON object (what a checkpoint stores)."""
        return {
            "seed": self.seed,
            "ga": self.ga.to_json(),
            "trial": self.trial.to_json(),
            "crosscheck_every": self.crosscheck_every,
            "gap_tolerance": self.gap_tolerance,
            "crosscheck": self.crosscheck,
            "crosscheck_step": self.crosscheck_step,
        }

    @classmethod
    def from_determining(cls, data: Any, **kw: Any) -> EvolutionSettings:
        """Inverse of `determining` (`kw`: the other fields); a field missing from `data` (a
        record written before it existed) takes its default, but for the cross-check's level
        and step, which take what such a run did (champions only, at 1/120 s).
        SettingsError if malformed."""
        if not isinstance(data, dict):
            raise SettingsError("settings: expected an object")
        determining = {"seed", "ga", "trial", "crosscheck_every", "gap_tolerance"}
        determining |= set(_LEGACY_CROSSCHECK)
        if set(data) - determining:
            raise SettingsError(f"settings: unknown field {sorted(set(data) - determining)}")
        return cls.from_json({**_LEGACY_CROSSCHECK, **data, **kw})


@dataclass(frozen=True)
class GenerationRecord:
    """Statistics of one evaluated generation. `elapsed` is wall time since the run began [s].
    The `gap_*` fields and `rank_correlation` are the population's cross-check
    (`crosscheck.population_gaps`; NaN when the individuals were not cross-checked)."""

    generation: int
    best: float
    mean: float
    std: float
    median: float
    worst: float
    blowups: int
    reached_goal: int
    aliased: int
    best_terms: dict[str, float]
    best_genome: np.ndarray
    elapsed: float
    best_class: str = ""  # behaviour class of the champion (morpho.behaviour.classify)
    gap_median: float = math.nan
    gap_p90: float = math.nan
    gap_over: float = math.nan
    rank_correlation: float = math.nan

    def row(self, check: ChampionCheck | None = None) -> dict[str, float | int | str]:
        """The history.csv row (everything but the wall time, so that reruns compare equal),
        with the champion's cross-check `check` (a `champion_check` record) if there is one."""
        nan = math.nan
        out: dict[str, float | int | str] = {
            "generation": self.generation,
            "best": self.best,
            "mean": self.mean,
            "std": self.std,
            "median": self.median,
            "worst": self.worst,
            "blowups": self.blowups,
            "reached_goal": self.reached_goal,
            "aliased": self.aliased,
        }
        out.update({f"best_{k}": v for k, v in self.best_terms.items()})
        out.update(
            best_class=self.best_class,
            reference_fitness=_or_nan(check.reference_fitness) if check else nan,
            fitness_gap=_or_nan(check.fitness_gap) if check else nan,
            rms_gap=_or_nan(check.rms_gap) if check else nan,
            gap_flagged=int(check.flagged) if check else 0,
            chaotic=int(bool(check.chaotic)) if check else 0,
            gap_median=self.gap_median,
            gap_p90=self.gap_p90,
            gap_over_tolerance=self.gap_over,
            rank_correlation=self.rank_correlation,
        )
        return out


def _or_nan(value: float | None) -> float:
    return math.nan if value is None else value


def champion_check(c: CrossCheck, chaos: ChaosTest | None = None) -> ChampionCheck:
    """The deterministic part of a cross-check (no wall times), as stored in history, with the
    champion's `crosscheck.chaos_test` (records of morpho 0.1 have none). A run on the
    reference engine stores `chaos_check` records instead (see `is_crosscheck`)."""
    return ChampionCheck(
        fitness=c.fitness,
        reference_fitness=c.reference_fitness,
        terms=dict(c.terms),
        reference_terms=dict(c.reference_terms),
        fitness_gap=c.fitness_gap,
        rms_gap=c.rms_gap,
        horizon=c.horizon,
        tolerance=c.tolerance,
        flags=tuple(c.flags),
        chaos=chaos,
    )


def chaos_check(evaluation: Evaluation, chaos: ChaosTest) -> ChampionCheck:
    """A champion's record on the reference engine: its fitness and the chaos test, no
    cross-check (no reference fields, never flagged)."""
    return ChampionCheck(fitness=evaluation.fitness, terms=dict(evaluation.terms), chaos=chaos)


def is_crosscheck(check: ChampionCheck | None) -> TypeGuard[ChampionCheck]:
    """The champion record holds a cross-check against the reference (not only a chaos test)."""
    return check is not None and check.is_crosscheck


def genome_key(genome: np.ndarray) -> str:
    """A genome's exact identity (hex of its float64 bytes)."""
    return np.asarray(genome, dtype=float).tobytes().hex()


@dataclass(frozen=True)
class EvolutionState:
    """Where a run stands after evaluating generation `history[-1].generation`.

    `population` is the next generation to evaluate (number `len(history)`), already bred;
    `evaluated` and `fitness` are the last evaluated generation and its fitness; `checks` maps
    `genome_key(champion)` to its `champion_check` record (champions not yet checked are absent).
    """

    history: tuple[GenerationRecord, ...]
    population: np.ndarray
    evaluated: np.ndarray
    fitness: np.ndarray
    best_genome: np.ndarray
    best: Evaluation
    best_generation: int
    checks: dict[str, ChampionCheck] = field(default_factory=dict)
    behaviours: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def generations_done(self) -> int:
        return len(self.history)

    def check_of(self, record: GenerationRecord) -> ChampionCheck | None:
        return self.checks.get(genome_key(record.best_genome))

    def evaluation_of(self, record: GenerationRecord) -> Evaluation:
        """The evaluation of `record`'s champion: the best's when it is the best so far, else
        its fitness and terms as recorded (without the trial summary, which is not kept)."""
        if np.array_equal(record.best_genome, self.best_genome):
            return self.best
        return Evaluation(record.best, dict(record.best_terms), None)

    def unchecked(self) -> list[GenerationRecord]:
        """The generation records of the distinct champions without a check, each at its first
        appearance, in order."""
        out: dict[str, GenerationRecord] = {}
        for r in self.history:
            key = genome_key(r.best_genome)
            if key not in self.checks:
                out.setdefault(key, r)
        return list(out.values())


@dataclass(frozen=True)
class EvolutionResult:
    morphology: Morphology
    layout: GenomeLayout
    settings: EvolutionSettings
    history: list[GenerationRecord]
    best_genome: np.ndarray
    best: Evaluation
    best_generation: int
    final_population: np.ndarray
    final_fitness: np.ndarray
    wall_time: float
    complete: bool  # False when stopped early (interrupt); resume to finish
    checks: dict[str, ChampionCheck]
    behaviours: dict[str, dict[str, Any]]  # genome_key -> {"class", "descriptors"}
    spread: Spread | None  # the chosen champion re-scored with dt, k and friction nudged
    # The run's chosen result (`chosen_record`): the fittest champion the cross-check did not
    # flag (best.json's "choice" says why it was chosen).
    chosen_genome: np.ndarray
    chosen: Evaluation
    chosen_generation: int

    @property
    def best_parameters(self) -> Parameters:
        return self.layout.decode(self.best_genome)

    @property
    def chosen_parameters(self) -> Parameters:
        return self.layout.decode(self.chosen_genome)

    def is_flagged(self, genome: np.ndarray) -> bool:
        """The champion's cross-check flagged its fitness gap."""
        return _is_flagged(self.checks, genome)

    def is_chaotic(self, genome: np.ndarray) -> bool | None:
        """The champion's chaos test found it chaotic (None: not tested)."""
        check = self.check_of(genome)
        return None if check is None else check.chaotic

    def chaotic(self) -> list[GenerationRecord]:
        """Generations whose champion the chaos test found chaotic."""
        return [r for r in self.history if self.is_chaotic(r.best_genome)]

    def check_of(self, genome: np.ndarray) -> ChampionCheck | None:
        """The cross-check of a champion genome, if it was checked."""
        return self.checks.get(genome_key(genome))

    def behaviour_of(self, genome: np.ndarray) -> dict[str, Any]:
        """Behaviour class and descriptors of a champion genome."""
        return self.behaviours[genome_key(genome)]

    def flagged(self) -> list[GenerationRecord]:
        """Generations whose champion's fitness gap exceeded the tolerance."""
        return [r for r in self.history if self.is_flagged(r.best_genome)]


def _is_flagged(checks: dict[str, ChampionCheck], genome: np.ndarray) -> bool:
    check = checks.get(genome_key(genome))
    return check is not None and check.flagged


def chosen_record(
    history: tuple[GenerationRecord, ...] | list[GenerationRecord],
    checks: dict[str, ChampionCheck],
) -> GenerationRecord:
    """The generation whose champion is the run's chosen result: the fittest champion whose
    cross-check did not flag it (an unchecked one counts as not flagged; the first of equals),
    or the fittest of all when every champion was flagged."""
    unflagged = [r for r in history if not _is_flagged(checks, r.best_genome)]
    return max(unflagged or history, key=lambda r: r.best)


def _record(
    g: int,
    evaluations: list[Evaluation],
    pop: np.ndarray,
    elapsed: float,
    tolerance: float | None,
):
    f = np.array([e.fitness for e in evaluations])
    i = int(np.argmax(f))
    nan = math.nan
    gaps = {"gap_median": nan, "gap_p90": nan, "gap_over": nan, "spearman": nan}
    if tolerance is not None:  # every individual was cross-checked
        ref = np.array([e.reference_fitness for e in evaluations])
        gaps = population_gaps(f, ref, tolerance)
    return GenerationRecord(
        generation=g,
        best=float(f[i]),
        mean=float(f.mean()),
        std=float(f.std()),
        median=float(np.median(f)),
        worst=float(f.min()),
        blowups=sum(1 for e in evaluations if e.error or (e.trial and e.trial.blowup)),
        reached_goal=sum(1 for e in evaluations if e.trial and e.trial.reached_goal),
        aliased=sum(1 for e in evaluations if e.trial and e.trial.aliased),
        best_terms=dict(evaluations[i].terms),
        best_genome=pop[i].copy(),
        elapsed=elapsed,
        gap_median=gaps["gap_median"],
        gap_p90=gaps["gap_p90"],
        gap_over=gaps["gap_over"],
        rank_correlation=gaps["spearman"],
    ), i


def evolve(
    morphology: Morphology,
    settings: EvolutionSettings | None = None,
    on_generation: Callable[[GenerationRecord, EvolutionState], None] | None = None,
    resume: EvolutionState | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_stage: Callable[[str], None] | None = None,
) -> EvolutionResult:
    """Evolve the behaviour parameters of `morphology` (its genes, fitness and trial time).

    on_generation(record, state): called after each generation (progress, checkpoints).
    resume: continue from a state (see `checkpoint.read_checkpoint`).
    should_stop(): polled after each generation; True ends the run early (`complete=False`).
    on_stage(text): called with one line before each long step that is not a generation's
    evaluation (the champions' cross-checks and chaos tests, the result's perturbations).
    """
    stage = on_stage or (lambda text: None)
    settings = settings or EvolutionSettings()
    layout = GenomeLayout.of(morphology)
    if layout.size == 0:
        raise SettingsError("genes: the morphology's genes section leaves nothing to evolve")
    terms = tuple(morphology.environment.fitness)
    ga = GeneticAlgorithm(layout.low, layout.high, settings.ga, settings.seed)
    state = resume
    offset = 0.0
    if state is not None:
        ga.generation, ga.population = state.generations_done, state.population.copy()
        offset = state.history[-1].elapsed
    t0 = time.perf_counter()
    cache: dict[bytes, Evaluation] = {}
    with Evaluator(
        morphology,
        settings.trial,
        terms,
        settings.workers,
        settings.scheduler,
        settings.scheduler_timeout,
        reference=settings.reference_trial() if settings.population_checked else None,
    ) as evaluator:
        while ga.generation < settings.generations:
            if state is not None and should_stop is not None and should_stop():
                break
            g, pop = ga.generation, ga.ask()
            # Elites and copied parents reappear unchanged, and copies can repeat within a
            # generation; evaluation is deterministic, so each distinct genome is simulated once
            # and the previous generation's results are reused.
            keys = [row.tobytes() for row in pop]
            first = {k: i for i, k in reversed(list(enumerate(keys)))}  # first index of each
            todo = sorted(i for k, i in first.items() if k not in cache)
            fresh = dict(zip((keys[i] for i in todo), evaluator(pop[todo]), strict=True))
            cache = {k: cache[k] if k in cache else fresh[k] for k in keys}
            evaluations = [cache[k] for k in keys]
            fit = np.array([e.fitness for e in evaluations])
            tolerance = settings.gap_tolerance if settings.population_checked else None
            elapsed = offset + time.perf_counter() - t0
            record, i = _record(g, evaluations, pop, elapsed, tolerance)
            behaviours = state.behaviours if state else {}
            key = genome_key(record.best_genome)
            if key not in behaviours:
                params = layout.decode(record.best_genome)
                behaviours = {
                    **behaviours,
                    key: champion_behaviour(morphology, params, settings.trial),
                }
            record = replace(record, best_class=behaviours[key]["class"])
            history = (*(state.history if state else ()), record)
            if state is None or record.best > state.best.fitness:
                best = (pop[i].copy(), evaluations[i], g)
            else:
                best = (state.best_genome, state.best, state.best_generation)
            ga.tell(fit)  # breed the next generation even after the last: a resume may extend
            checks = state.checks if state else {}
            state = EvolutionState(history, ga.population, pop, fit, *best, checks, behaviours)
            last = ga.generation >= settings.generations
            due = last or ga.generation % max(settings.crosscheck_every, 1) == 0
            if settings.chaos_testing and (due or (should_stop is not None and should_stop())):
                unchecked = len(state.unchecked())
                if unchecked:
                    stage(f"generation {g}: {_checks_text(settings, unchecked)}")
                state = _crosscheck_champions(morphology, layout, settings, state, evaluator.map)
            if on_generation:
                on_generation(record, state)
        assert state is not None, "a fresh run evaluates at least one generation"
        chosen = chosen_record(state.history, state.checks)
        chosen_evaluation = state.evaluation_of(chosen)
        if chosen_evaluation.trial is None:  # the same trial the GA ran for it (deterministic)
            chosen_evaluation = evaluate_genome(
                morphology, layout, chosen.best_genome, settings.trial, terms
            )
        stage(
            f"result (generation {chosen.generation}'s champion): {len(PERTURBATIONS) + 1} "
            "trials with the time step, k and floor friction nudged"
        )
        spread = perturbation_spread(
            morphology, layout.decode(chosen.best_genome), settings.trial, evaluator.map
        )
    return result_of(
        morphology, settings, state, offset + time.perf_counter() - t0, spread, chosen_evaluation
    )


def _checks_text(settings: EvolutionSettings, champions: int) -> str:
    """'cross-checking 3 new champions on the reference (with the chaos test)'."""
    what = "cross-checking" if settings.crosschecking else "chaos-testing"
    where = " on the reference (with the chaos test)" if settings.crosschecking else ""
    return f"{what} {champions} new champion{'s' if champions != 1 else ''}{where}"


def result_of(
    morphology: Morphology,
    settings: EvolutionSettings,
    state: EvolutionState,
    wall_time: float,
    spread: Spread | None = None,
    chosen: Evaluation | None = None,
) -> EvolutionResult:
    """The result a run's `state` stands for after `wall_time` [s]: complete when every
    generation of `settings` was evaluated; its chosen champion (`chosen_record`) with its
    evaluation `chosen` (default: what the state keeps of it) and perturbation `spread` (None
    while running)."""
    held = chosen_record(state.history, state.checks)
    return EvolutionResult(
        morphology=morphology,
        layout=GenomeLayout.of(morphology),
        settings=settings,
        history=list(state.history),
        best_genome=state.best_genome,
        best=state.best,
        best_generation=state.best_generation,
        final_population=state.evaluated,
        final_fitness=state.fitness,
        wall_time=wall_time,
        complete=len(state.history) >= settings.generations,
        checks=state.checks,
        behaviours=state.behaviours,
        spread=spread,
        chosen_genome=held.best_genome,
        chosen=chosen if chosen is not None else state.evaluation_of(held),
        chosen_generation=held.generation,
    )


def _crosscheck_champions(
    morphology: Morphology,
    layout: GenomeLayout,
    settings: EvolutionSettings,
    state: EvolutionState,
    mapper: Mapper,
) -> EvolutionState:
    """Cross-check every champion of `state` not yet checked and run the chaos test on each (on
    the reference engine: only the chaos test), one independent task of `mapper` per champion."""
    records = state.unchecked()
    if not records:
        return state
    params = [layout.decode(r.best_genome) for r in records]
    if settings.crosschecking:
        task = functools.partial(_check_champion, morphology, settings)
        checks = mapper(task, params)
    else:  # the run's engine is the reference
        task = functools.partial(_chaos_champion, morphology, settings.trial)
        checks = mapper(task, list(zip(params, map(state.evaluation_of, records), strict=True)))
    new = {genome_key(r.best_genome): c for r, c in zip(records, checks, strict=True)}
    return replace(state, checks={**state.checks, **new})


def _check_champion(
    morphology: Morphology, settings: EvolutionSettings, params: Parameters
) -> ChampionCheck:
    """The `champion_check` record of one champion: its cross-check and chaos test."""
    (check,) = crosscheck_many(
        morphology,
        [params],
        replace(settings.trial, record=True),
        crosscheck_step=settings.crosscheck_step,
        tolerance=settings.gap_tolerance,
    )
    return champion_check(check, chaos_test(morphology, params, settings.trial, check.fitness))


def _chaos_champion(
    morphology: Morphology, trial: TrialSettings, champion: tuple[Parameters, Evaluation]
) -> ChampionCheck:
    """The `chaos_check` record of one champion of a run on the reference engine."""
    params, evaluation = champion
    return chaos_check(evaluation, chaos_test(morphology, params, trial, evaluation.fitness))
