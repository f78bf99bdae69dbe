"""The real-coded genetic algorithm of section 3.3 (Uehara, Yokoi & Kakazu).

- BLX-alpha crossover (Eshelman & Schaffer 1993; Herrera, Lozano & Verdegay 1998): each child
  gene is drawn uniformly from [lo - alpha d, hi + alpha d], lo/hi the parents' genes, d = hi - lo,
  then clipped to the gene's range.
- Binary tournament: two distinct individuals are drawn; the fitter wins with probability
  `p_win` (0.75 in the paper), the other otherwise.
- Elitism: the `elite` fittest individuals are copied unchanged into the next generation.
- With probability `crossover_rate` a selected pair is crossed into two children; otherwise the
  pair is copied.

Every operator is a pure function of its inputs and an explicit `numpy.random.Generator`. The GA
never calls the simulator (ask/tell): `GeneticAlgorithm.tell` takes the fitness of the
population `ask` returned. The random stream of generation g is `default_rng([seed, g])`, so the
whole state is (generation, population) and a run is reproducible bit for bit.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from ._settings import NUMPY, Fraction, Settings, settings
from .errors import SettingsError

__all__ = [
    "GASettings",
    "GeneticAlgorithm",
    "blx_alpha",
    "generation_rng",
    "initial_population",
    "next_generation",
    "tournament",
]


#: Largest population accepted (about a gigabyte of evaluation records; the CLI also checks
#: the machine's memory).
MAX_POPULATION = 1_000_000


@settings
class GASettings(Settings):
    """Table 3: population size, crossover rate, tournament win probability, BLX alpha, elites."""

    population: Annotated[int, Field(ge=2, le=MAX_POPULATION), NUMPY] = 100
    """Population size: individuals per generation."""
    crossover_rate: Fraction = 0.5
    """Probability that a pair of parents is crossed (BLX-alpha), else copied."""
    p_win: Fraction = 0.75
    """Probability that the fitter of a tournament pair is selected."""
    alpha: Annotated[float, Field(ge=0), NUMPY] = 0.5
    """BLX-alpha's extension of the parents' interval, per gene."""
    elite: Annotated[int, Field(ge=0), NUMPY] = 2
    """The best individuals copied unchanged into the next generation (fewer than population)."""

    json_name = "ga"

    def __post_init__(self) -> None:
        if not self.elite < self.population:
            raise SettingsError(f"GASettings.elite: must be in [0, population), got {self.elite}")


def generation_rng(seed: int, generation: int) -> np.random.Generator:
    """The random stream that creates generation `generation` of the run with `seed`."""
    return np.random.default_rng([seed, generation])


def initial_population(
    rng: np.random.Generator, low: np.ndarray, high: np.ndarray, size: int
) -> np.ndarray:
    """`size` genomes drawn uniformly in [low, high], shape (size, n_genes)."""
    return rng.uniform(low, high, size=(size, len(low)))


def _rankable(fitness: np.ndarray) -> np.ndarray:
    """Fitness with NaN mapped to -inf, so that a NaN always loses."""
    f = np.asarray(fitness, dtype=float)
    return np.where(np.isnan(f), -np.inf, f)


def tournament(rng: np.random.Generator, fitness: np.ndarray, p_win: float) -> int:
    """Index of the winner of one binary tournament (ties are broken by the draw order)."""
    i, j = rng.choice(len(fitness), size=2, replace=False)
    better, worse = (i, j) if fitness[i] >= fitness[j] else (j, i)
    return int(better if rng.random() < p_win else worse)


def blx_alpha(
    rng: np.random.Generator,
    a: np.ndarray,
    b: np.ndarray,
    alpha: float,
    low: np.ndarray,
    high: np.ndarray,
) -> np.ndarray:
    """One BLX-alpha child of parents `a` and `b`, clipped into [low, high]."""
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    d = hi - lo
    child = rng.uniform(lo - alpha * d, hi + alpha * d)
    return np.clip(child, low, high)


def next_generation(
    rng: np.random.Generator,
    population: np.ndarray,
    fitness: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    settings: GASettings,
) -> np.ndarray:
    """The next population: elites first (fittest first), then tournament-selected offspring."""
    f = _rankable(fitness)
    n = len(population)
    order = np.argsort(-f, kind="stable")
    children = [population[i].copy() for i in order[: settings.elite]]
    while len(children) < n:
        a = population[tournament(rng, f, settings.p_win)]
        b = population[tournament(rng, f, settings.p_win)]
        if rng.random() < settings.crossover_rate:
            pair = [blx_alpha(rng, a, b, settings.alpha, low, high) for _ in range(2)]
        else:
            pair = [a.copy(), b.copy()]
        children.extend(pair[: n - len(children)])
    return np.array(children)


class GeneticAlgorithm:
    """Ask/tell driver. `ask()` gives the population to evaluate; `tell(fitness)` breeds the next.

    State: `generation` (0-based, the generation `ask` returns) and `population`.
    """

    def __init__(self, low: np.ndarray, high: np.ndarray, settings: GASettings, seed: int):
        self.low = np.asarray(low, dtype=float)
        self.high = np.asarray(high, dtype=float)
        self.settings = settings
        self.seed = seed
        self.generation = 0
        self.population = initial_population(
            generation_rng(seed, 0), self.low, self.high, settings.population
        )

    def ask(self) -> np.ndarray:
        return self.population

    def tell(self, fitness: np.ndarray) -> None:
        if len(fitness) != len(self.population):
            raise SettingsError(
                f"got {len(fitness)} fitness values for {len(self.population)} genomes"
            )
        self.generation += 1
        self.population = next_generation(
            generation_rng(self.seed, self.generation),
            self.population,
            fitness,
            self.low,
            self.high,
            self.settings,
        )
