"""The real-coded GA operators: BLX-alpha, tournament, elitism, range keeping, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from morpho import ga


def test_blx_alpha_children_lie_in_the_extended_interval():
    rng = np.random.default_rng(0)
    a, b = np.array([0.2, 5.0, -1.0]), np.array([0.6, 5.0, 1.0])
    low, high = np.full(3, -100.0), np.full(3, 100.0)
    children = np.array([ga.blx_alpha(rng, a, b, 0.5, low, high) for _ in range(20000)])
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    d = hi - lo
    assert np.all(children >= lo - 0.5 * d) and np.all(children <= hi + 0.5 * d)
    # ...and fill it: uniform on [lo - d/2, hi + d/2], so the extremes are reached.
    assert np.allclose(children.min(axis=0), lo - 0.5 * d, atol=0.01)
    assert np.allclose(children.max(axis=0), hi + 0.5 * d, atol=0.01)
    assert np.all(children[:, 1] == 5.0)  # equal parents -> the child equals them


def test_children_are_kept_inside_gene_ranges():
    rng = np.random.default_rng(1)
    a, b = np.array([0.0, 1.0]), np.array([1.0, 1.0])
    low, high = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    children = np.array([ga.blx_alpha(rng, a, b, 0.5, low, high) for _ in range(5000)])
    assert children.min() >= 0.0 and children.max() <= 1.0


def test_tournament_win_rate_is_p_win():
    rng = np.random.default_rng(2)
    fitness = np.array([0.1, 0.9])
    n = 20000
    wins = sum(ga.tournament(rng, fitness, 0.75) == 1 for _ in range(n))
    # Binomial(n, 0.75): standard deviation sqrt(n p (1-p)) / n = 0.0031; 5 sigma bound.
    assert abs(wins / n - 0.75) < 5 * np.sqrt(0.75 * 0.25 / n)


def test_nan_fitness_always_loses():
    rng = np.random.default_rng(3)
    f = ga._rankable(np.array([np.nan, 0.0]))
    wins = sum(ga.tournament(rng, f, 1.0) == 1 for _ in range(200))
    assert wins == 200


def test_elitism_keeps_the_best_unchanged():
    rng = np.random.default_rng(4)
    low, high = np.zeros(5), np.ones(5)
    pop = ga.initial_population(rng, low, high, 30)
    fitness = rng.random(30)
    settings = ga.GASettings(population=30, elite=3)
    nxt = ga.next_generation(rng, pop, fitness, low, high, settings)
    best = np.argsort(-fitness)[:3]
    np.testing.assert_array_equal(nxt[:3], pop[best])
    assert nxt.shape == pop.shape


def test_the_same_seed_gives_the_same_run():
    def run(seed):
        algo = ga.GeneticAlgorithm(np.zeros(4), np.ones(4), ga.GASettings(population=10), seed)
        for _ in range(5):
            algo.tell(-np.abs(algo.ask() - 0.3).sum(axis=1))
        return algo.ask()

    np.testing.assert_array_equal(run(7), run(7))
    assert not np.array_equal(run(7), run(8))


def test_ga_optimises_a_simple_function():
    algo = ga.GeneticAlgorithm(np.zeros(3), np.ones(3), ga.GASettings(population=40), 0)
    first = None
    for _ in range(30):
        f = -((algo.ask() - 0.3) ** 2).sum(axis=1)
        first = f.mean() if first is None else first
        algo.tell(f)
    final = -((algo.ask() - 0.3) ** 2).sum(axis=1)
    assert final.max() > -1e-3 and final.mean() > first


def test_settings_are_checked():
    with pytest.raises(ValueError, match="population"):
        ga.GASettings(population=1)
    with pytest.raises(ValueError, match="elite"):
        ga.GASettings(population=10, elite=10)
    with pytest.raises(ValueError, match="p_win"):
        ga.GASettings(p_win=1.5)
