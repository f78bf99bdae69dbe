"""An evolution run: the GA of `ga` asking, an `Evaluator` scoring, a history recorded.

`evolve` is the library entry point behind `morpho evolve`; it writes nothing itself (see
`report`), but hands its `EvolutionState` to an `on_generation` callback after every generation,
which is what checkpoints are made of. A run resumed from a state gives exactly the history of an
uninterrupted run: the GA's random stream of generation g is `default_rng([seed, g])` and every
evaluation is a pure function of its genome.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

from .behaviour import classify, describe
from .crosscheck import DEFAULT_TOLERANCE, CrossCheck, Spread, crosscheck_many, perturbation_spread
from .engines import Numerics
from .evaluate import Evaluation, Evaluator
from .ga import GASettings, GeneticAlgorithm
from .genome import GenomeLayout, Parameters
from .morphology import Morphology
from .trial import TrialResult, TrialSettings, run_trial

__all__ = [
    "CheckpointError",
    "EvolutionResult",
    "EvolutionSettings",
    "EvolutionState",
    "GenerationRecord",
    "evolve",
]


@dataclass(frozen=True)
class EvolutionSettings:
    """Everything that determines a run besides the morphology (defaults: Table 3).

    `workers` and `scheduler` (a Dask scheduler address) choose where evaluations run; they do
    not change the result. Every `crosscheck_every` generations (and at the end) the champions
    not yet checked are re-run on the reference engine as one batch (0 = never); a fitness gap
    above `gap_tolerance` flags the champion (see `morpho.crosscheck`).
    """

    generations: int = 100
    ga: GASettings = field(default_factory=GASettings)
    trial: TrialSettings = field(default_factory=TrialSettings)
    seed: int = 0
    workers: int = 1
    scheduler: str | None = None
    crosscheck_every: int = 10
    gap_tolerance: float = DEFAULT_TOLERANCE

    def __post_init__(self) -> None:
        if self.generations < 1:
            raise ValueError(f"generations must be >= 1, got {self.generations}")
        if self.crosscheck_every < 0:
            raise ValueError(f"crosscheck_every must be >= 0, got {self.crosscheck_every}")
        if not self.gap_tolerance >= 0:
            raise ValueError(f"gap tolerance must be >= 0, got {self.gap_tolerance}")

    @property
    def crosschecking(self) -> bool:
        return self.crosscheck_every > 0 and self.trial.engine != "reference"

    def determining(self) -> dict[str, Any]:
        """The settings that determine the history (not generations, workers or scheduler)."""
        trial = asdict(self.trial)
        trial.pop("record")
        return {
            "seed": self.seed,
            "ga": asdict(self.ga),
            "trial": trial,
            "crosscheck_every": self.crosscheck_every,
            "gap_tolerance": self.gap_tolerance,
        }

    @classmethod
    def from_determining(cls, data: dict[str, Any], **kw) -> EvolutionSettings:
        trial = dict(data["trial"])
        trial["numerics"] = Numerics(**trial["numerics"])
        return cls(
            seed=data["seed"],
            ga=GASettings(**data["ga"]),
            trial=TrialSettings(**trial),
            crosscheck_every=data["crosscheck_every"],
            gap_tolerance=data["gap_tolerance"],
            **kw,
        )


@dataclass(frozen=True)
class GenerationRecord:
    """Statistics of one evaluated generation. `elapsed` is wall time since the run began [s]."""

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

    def row(self, check: dict[str, Any] | None = None) -> dict[str, float | int]:
        """The history.csv row (everything but the wall time, so that reruns compare equal),
        with the champion's cross-check `check` (a `champion_check` record) if there is one."""
        nan = math.nan
        out: dict[str, float | int] = {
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
            reference_fitness=check["reference_fitness"] if check else nan,
            fitness_gap=check["fitness_gap"] if check else nan,
            rms_gap=check["rms_gap"] if check else nan,
            gap_flagged=int("fitness_gap" in check["flags"]) if check else 0,
        )
        return out

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "best_genome": self.best_genome.tolist()}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> GenerationRecord:
        return cls(**{**data, "best_genome": np.array(data["best_genome"], dtype=float)})


def _evaluation_to_json(e: Evaluation) -> dict[str, Any]:
    return {
        "fitness": e.fitness,
        "terms": e.terms,
        "trial": e.trial.summary() if e.trial else None,
        "error": e.error,
    }


def _evaluation_from_json(data: dict[str, Any]) -> Evaluation:
    trial = None
    if data["trial"] is not None:
        names = {f.name for f in fields(TrialResult)} - {"times", "trajectory"}
        values = {k: v for k, v in data["trial"].items() if k in names}
        values["start_com"] = tuple(values["start_com"])
        values["final_com"] = tuple(values["final_com"])
        trial = TrialResult(**values)
    return Evaluation(data["fitness"], data["terms"], trial, data["error"])


def champion_check(c: CrossCheck) -> dict[str, Any]:
    """The deterministic part of a cross-check (no wall times), as stored in history."""
    return {
        "fitness": c.fitness,
        "reference_fitness": c.reference_fitness,
        "terms": dict(c.terms),
        "reference_terms": dict(c.reference_terms),
        "fitness_gap": c.fitness_gap,
        "rms_gap": c.rms_gap,
        "horizon": c.horizon,
        "tolerance": c.tolerance,
        "flags": list(c.flags),
    }


def genome_key(genome: np.ndarray) -> str:
    """A genome's exact identity (hex of its float64 bytes)."""
    return np.asarray(genome, dtype=float).tobytes().hex()


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: corrupt, or from another morphology or settings."""


def fingerprint(morphology: Morphology, settings: EvolutionSettings) -> str:
    """SHA-256 of the morphology and the history-determining settings."""
    blob = json.dumps(
        {"morphology": morphology.model_dump(mode="json"), "settings": settings.determining()},
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()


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
    checks: dict[str, dict[str, Any]] = field(default_factory=dict)
    behaviours: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def generations_done(self) -> int:
        return len(self.history)

    def check_of(self, record: GenerationRecord) -> dict[str, Any] | None:
        return self.checks.get(genome_key(record.best_genome))

    def unchecked(self) -> list[np.ndarray]:
        """Distinct champion genomes without a cross-check, in order of first appearance."""
        out: dict[str, np.ndarray] = {}
        for r in self.history:
            key = genome_key(r.best_genome)
            if key not in self.checks:
                out.setdefault(key, r.best_genome)
        return list(out.values())

    def to_json(self, morphology: Morphology, settings: EvolutionSettings) -> dict[str, Any]:
        return {
            "format": "morpho-checkpoint-1",
            "fingerprint": fingerprint(morphology, settings),
            "morphology": morphology.model_dump(mode="json"),
            "settings": settings.determining(),
            "generations": settings.generations,
            "history": [r.to_json() for r in self.history],
            "population": self.population.tolist(),
            "evaluated": self.evaluated.tolist(),
            "fitness": self.fitness.tolist(),
            "best_genome": self.best_genome.tolist(),
            "best": _evaluation_to_json(self.best),
            "best_generation": self.best_generation,
            "checks": self.checks,
            "behaviours": self.behaviours,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> tuple[EvolutionState, Morphology, dict[str, Any]]:
        """The state, its morphology and its determining settings; `CheckpointError` if the data
        is not a consistent checkpoint."""
        try:
            if data.get("format") != "morpho-checkpoint-1":
                raise CheckpointError("not a morpho checkpoint")
            morphology = Morphology.model_validate(data["morphology"])
            settings = EvolutionSettings.from_determining(data["settings"])
            if fingerprint(morphology, settings) != data["fingerprint"]:
                raise CheckpointError("its content does not match its fingerprint")
            state = cls(
                history=tuple(GenerationRecord.from_json(r) for r in data["history"]),
                population=np.array(data["population"], dtype=float),
                evaluated=np.array(data["evaluated"], dtype=float),
                fitness=np.array(data["fitness"], dtype=float),
                best_genome=np.array(data["best_genome"], dtype=float),
                best=_evaluation_from_json(data["best"]),
                best_generation=int(data["best_generation"]),
                checks=dict(data["checks"]),
                behaviours=dict(data["behaviours"]),
            )
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"corrupt checkpoint ({type(e).__name__}: {e})") from None
        layout = GenomeLayout.of(morphology)
        shape = (settings.ga.population, layout.size)
        if state.population.shape != shape or state.evaluated.shape != shape or not state.history:
            raise CheckpointError("corrupt checkpoint (population shape or history)")
        return state, morphology, data["settings"]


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
    checks: dict[str, dict[str, Any]]
    behaviours: dict[str, dict[str, Any]]  # genome_key -> {"class", "descriptors"}
    spread: Spread | None  # the champion re-scored with dt, k and friction nudged

    @property
    def best_parameters(self) -> Parameters:
        return self.layout.decode(self.best_genome)

    def check_of(self, genome: np.ndarray) -> dict[str, Any] | None:
        """The cross-check of a champion genome, if it was checked."""
        return self.checks.get(genome_key(genome))

    def behaviour_of(self, genome: np.ndarray) -> dict[str, Any]:
        """Behaviour class and descriptors of a champion genome."""
        return self.behaviours[genome_key(genome)]

    def flagged(self) -> list[GenerationRecord]:
        """Generations whose champion's fitness gap exceeded the tolerance."""
        return [
            r
            for r in self.history
            if "fitness_gap" in (self.check_of(r.best_genome) or {"flags": ()})["flags"]
        ]


def _record(g: int, evaluations: list[Evaluation], pop: np.ndarray, elapsed: float):
    f = np.array([e.fitness for e in evaluations])
    i = int(np.argmax(f))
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
    ), i


def evolve(
    morphology: Morphology,
    settings: EvolutionSettings | None = None,
    on_generation: Callable[[GenerationRecord, EvolutionState], None] | None = None,
    resume: EvolutionState | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> EvolutionResult:
    """Evolve the behaviour parameters of `morphology` (its genes, fitness and trial time).

    on_generation(record, state): called after each generation (progress, checkpoints).
    resume: continue from a state (see `EvolutionState.from_json`).
    should_stop(): polled after each generation; True ends the run early (`complete=False`).
    """
    settings = settings or EvolutionSettings()
    layout = GenomeLayout.of(morphology)
    if layout.size == 0:
        raise ValueError("the morphology's genes section leaves nothing to evolve")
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
        morphology, settings.trial, terms, settings.workers, settings.scheduler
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
            record, i = _record(g, evaluations, pop, offset + time.perf_counter() - t0)
            behaviours = state.behaviours if state else {}
            key = genome_key(record.best_genome)
            if key not in behaviours:
                params = layout.decode(record.best_genome)
                behaviours = {**behaviours, key: describe_champion(morphology, params, settings)}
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
            if settings.crosschecking and (due or (should_stop is not None and should_stop())):
                state = _crosscheck_champions(morphology, layout, settings, state)
            if on_generation:
                on_generation(record, state)
    spread = perturbation_spread(morphology, layout.decode(state.best_genome), settings.trial)
    return EvolutionResult(
        morphology=morphology,
        layout=layout,
        settings=settings,
        history=list(state.history),
        best_genome=state.best_genome,
        best=state.best,
        best_generation=state.best_generation,
        final_population=state.evaluated,
        final_fitness=state.fitness,
        wall_time=offset + time.perf_counter() - t0,
        complete=len(state.history) >= settings.generations,
        checks=state.checks,
        behaviours=state.behaviours,
        spread=spread,
    )


def describe_champion(
    morphology: Morphology, params: Parameters, settings: EvolutionSettings
) -> dict[str, Any]:
    """Behaviour class and descriptors of one champion, from a trial recorded at 30 Hz."""
    trial = run_trial(
        morphology, params, replace(settings.trial, record=True, sample_interval=1.0 / 30.0)
    )
    try:
        d = describe(morphology, trial)
    except ValueError:  # fewer than two finite samples: the champion blew up at once
        return {"class": "blowup", "descriptors": {}}
    return {"class": classify(d), "descriptors": d.as_dict()}


def _crosscheck_champions(
    morphology: Morphology, layout: GenomeLayout, settings: EvolutionSettings, state: EvolutionState
) -> EvolutionState:
    """Cross-check every champion of `state` not yet checked, as one reference batch."""
    genomes = state.unchecked()
    if not genomes:
        return state
    checks = crosscheck_many(
        morphology,
        [layout.decode(g) for g in genomes],
        replace(settings.trial, record=True),
        tolerance=settings.gap_tolerance,
    )
    new = {genome_key(g): champion_check(c) for g, c in zip(genomes, checks, strict=True)}
    return replace(state, checks={**state.checks, **new})
