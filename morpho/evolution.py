"""An evolution run: the GA of `ga` asking, the `Evaluator` scoring, a history recorded.

`evolve` is the library entry point behind `morpho evolve`; it writes nothing (see `report`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .evaluate import Evaluation, Evaluator
from .ga import GASettings, GeneticAlgorithm
from .genome import GenomeLayout, Parameters
from .morphology import Morphology
from .trial import TrialSettings

__all__ = ["EvolutionResult", "EvolutionSettings", "GenerationRecord", "evolve"]


@dataclass(frozen=True)
class EvolutionSettings:
    """Everything that determines a run besides the morphology (defaults: Table 3)."""

    generations: int = 100
    ga: GASettings = field(default_factory=GASettings)
    trial: TrialSettings = field(default_factory=TrialSettings)
    seed: int = 0
    workers: int = 1

    def __post_init__(self) -> None:
        if self.generations < 1:
            raise ValueError(f"generations must be >= 1, got {self.generations}")


@dataclass(frozen=True)
class GenerationRecord:
    """Statistics of one evaluated generation."""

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
    elapsed: float  # wall time since the run started [s]

    def row(self) -> dict[str, float | int]:
        """The history.csv row."""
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
        return out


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

    @property
    def best_parameters(self) -> Parameters:
        return self.layout.decode(self.best_genome)


def _record(g: int, evaluations: list[Evaluation], pop: np.ndarray, t0: float) -> GenerationRecord:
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
        elapsed=time.perf_counter() - t0,
    )


def evolve(
    morphology: Morphology,
    settings: EvolutionSettings | None = None,
    on_generation: Callable[[GenerationRecord], None] | None = None,
) -> EvolutionResult:
    """Evolve the behaviour parameters of `morphology` (its genes, fitness and trial time).

    `on_generation` is called after each generation is evaluated (for progress display).
    """
    settings = settings or EvolutionSettings()
    layout = GenomeLayout.of(morphology)
    if layout.size == 0:
        raise ValueError("the morphology's genes section leaves nothing to evolve")
    terms = tuple(morphology.environment.fitness)
    ga = GeneticAlgorithm(layout.low, layout.high, settings.ga, settings.seed)
    history: list[GenerationRecord] = []
    best: tuple[float, int, np.ndarray, Evaluation] | None = None
    t0 = time.perf_counter()
    cache: dict[bytes, Evaluation] = {}
    with Evaluator(morphology, settings.trial, terms, settings.workers) as evaluator:
        for g in range(settings.generations):
            pop = ga.ask()
            # Elites and copied parents reappear unchanged; evaluation is deterministic, so the
            # previous generation's results are reused rather than re-simulated.
            keys = [row.tobytes() for row in pop]
            todo = [i for i, k in enumerate(keys) if k not in cache]
            fresh = evaluator(pop[todo]) if todo else []
            new_cache = dict(zip((keys[i] for i in todo), fresh, strict=True))
            evaluations = [new_cache.get(k) or cache[k] for k in keys]
            cache = {**{k: cache[k] for k in keys if k in cache}, **new_cache}
            record = _record(g, evaluations, pop, t0)
            history.append(record)
            if best is None or record.best > best[0]:
                i = int(np.argmax([e.fitness for e in evaluations]))
                best = (record.best, g, pop[i].copy(), evaluations[i])
            if on_generation:
                on_generation(record)
            fit = np.array([e.fitness for e in evaluations])
            if g + 1 < settings.generations:
                ga.tell(fit)
    return EvolutionResult(
        morphology=morphology,
        layout=layout,
        settings=settings,
        history=history,
        best_genome=best[2],
        best=best[3],
        best_generation=best[1],
        final_population=pop,
        final_fitness=fit,
        wall_time=time.perf_counter() - t0,
    )
