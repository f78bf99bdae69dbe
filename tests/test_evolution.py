"""Evolution runs: reproducibility across worker counts, improvement, trial-level robustness."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

import morpho
from morpho.crosscheck import crosscheck
from morpho.evaluate import Evaluator, evaluate_batch, evaluate_genome
from morpho.scene import build_scene
from morpho.trial import run_scene

SHORT = morpho.TrialSettings(trial_time=20.0)


def rows(result):
    return [
        {k: v for k, v in dataclasses.asdict(r).items() if k != "elapsed"} for r in result.history
    ]


@pytest.fixture(scope="module")
def exp3(quadruped):
    return morpho.apply_experiment(quadruped, 3)


def settings(workers, seed=1, generations=4, population=16):
    return morpho.EvolutionSettings(
        generations=generations,
        ga=morpho.GASettings(population=population),
        trial=SHORT,
        seed=seed,
        workers=workers,
    )


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["box2d3", "reference"])
def test_same_seed_same_history_with_one_and_two_workers(exp3, engine):
    trial = dataclasses.replace(SHORT, engine=engine)
    # seed 4: three or four distinct champions in four generations, on either engine
    serial = morpho.evolve(exp3, dataclasses.replace(settings(workers=1, seed=4), trial=trial))
    parallel = morpho.evolve(exp3, dataclasses.replace(settings(workers=2, seed=4), trial=trial))
    a, b = rows(serial), rows(parallel)
    for ra, rb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ra.pop("best_genome"), rb.pop("best_genome"))
        assert ra == rb
    np.testing.assert_array_equal(serial.final_population, parallel.final_population)
    # the champions' checks (all due at the end: two or more go to the workers as tasks) and
    # the result's spread ran on the workers
    assert len(serial.checks) >= 2 and parallel.checks == serial.checks
    assert parallel.spread == serial.spread


#: The improvement tests evolve in this process: where the trials run does not change the
#: history (test_same_seed_same_history_with_one_and_two_workers), and a pool of two would only
#: add two interpreters' start-up (2.5 CPU-s each measured) on cores the suite already fills.
@pytest.mark.slow
def test_short_evolution_raises_mean_fitness(exp3):
    result = morpho.evolve(exp3, settings(workers=1, seed=1, generations=5, population=20))
    means = [r.mean for r in result.history]
    assert means[-1] > means[0] + 0.05, means
    bests = [r.best for r in result.history]
    assert all(b2 >= b1 for b1, b2 in zip(bests, bests[1:], strict=False))  # elitism
    assert result.best.fitness == max(bests)


@pytest.mark.slow
def test_the_caterpillar_evolves_a_gait():
    robot = morpho.load("caterpillar")
    result = morpho.evolve(robot, settings(workers=1, seed=2, generations=5, population=20))
    means = [r.mean for r in result.history]
    assert means[-1] > means[0]
    best = result.best.trial
    assert best.final_com[0] - best.start_com[0] > 0.3  # it really crawled towards the goal


def test_evaluation_never_raises_and_scores_failures_zero(exp3):
    """A genome outside every range (k < 0 clipped to 0; T huge) and an engine error both score."""
    layout = morpho.GenomeLayout.of(exp3)
    genomes = np.vstack([layout.low, layout.high, np.full(layout.size, 1e6)])
    with Evaluator(exp3, SHORT, ("distance", "altitude")) as evaluate:
        out = evaluate(genomes)
    assert all(np.isfinite(e.fitness) and 0.0 <= e.fitness <= 1.0 for e in out)


def test_engine_error_is_a_flagged_blowup():
    """Box2D 2.3 cannot take gravity beyond float32: the build fails, the trial reports it."""
    robot = morpho.morphology.from_data(
        {
            "masses": [{"id": 1, "position": [0, 1], "mass": 1.0}],
            "environment": {"gravity": [0, -1e39], "fitness": ["distance"]},
        }
    )
    result = morpho.run_trial(robot, None, morpho.TrialSettings(engine="box2d", trial_time=1.0))
    assert result.blowup == "engine_error"
    assert morpho.fitness.terms(result, ["distance"]) == {"distance": 0.0}


@pytest.fixture(scope="module")
def two_generations(exp3):
    """Seed 4, two generations of 8, the defaults' cross-check (all) on one worker: the run
    that the cross-check and chaos-test checks below read."""
    base = settings(workers=1, seed=4, generations=2, population=8)
    return base, morpho.evolve(exp3, base)


def test_every_champion_is_crosschecked_against_the_reference(exp3):
    from morpho.report import history_csv

    result = morpho.evolve(exp3, settings(workers=1, seed=4, generations=3, population=8))
    champions = {r.best_genome.tobytes() for r in result.history}
    assert len(result.checks) == len(champions)  # each distinct champion once, none missing
    record = result.history[-1]
    check = result.check_of(record.best_genome)
    assert check["fitness"] == record.best  # the engine side re-ran the same trial
    # The batch gives the same record as a single cross-check of that champion.
    step = result.settings.crosscheck_step
    single = crosscheck(exp3, result.layout.decode(record.best_genome), SHORT, crosscheck_step=step)
    assert check["reference_fitness"] == single.reference_fitness
    assert check["fitness_gap"] == pytest.approx(abs(single.reference_fitness - record.best))
    header = history_csv(result).splitlines()[0].split(",")
    assert {"reference_fitness", "fitness_gap", "rms_gap", "gap_flagged"} <= set(header)


def test_crosscheck_can_be_switched_off(exp3):
    s = dataclasses.replace(settings(workers=1, generations=2, population=6), crosscheck_every=0)
    result = morpho.evolve(exp3, s)
    assert result.checks == {}
    assert np.isnan(result.history[0].row()["reference_fitness"])


def test_a_batch_evaluates_each_genome_as_it_would_alone(any_engine, exp3):
    """The evaluator hands each worker a batch built into one world (issue 12): every genome
    scores exactly what it scores alone, bit for bit, on every engine, including genomes at the
    corners of the gene box and far outside it (clipped)."""
    layout = morpho.GenomeLayout.of(exp3)
    rng = np.random.default_rng(7)
    genomes = np.vstack(
        [rng.uniform(layout.low, layout.high, (4, layout.size)), layout.low, layout.high]
        + [np.full(layout.size, 1e6)]
    )
    settings = morpho.TrialSettings(engine=any_engine, trial_time=5.0)
    terms = tuple(exp3.environment.fitness)
    batch = evaluate_batch(exp3, layout, genomes, settings, terms)
    for genome, together in zip(genomes, batch, strict=True):
        alone = evaluate_genome(exp3, layout, genome, settings, terms)
        assert (together.fitness, together.terms, together.error) == (
            alone.fitness,
            alone.terms,
            alone.error,
        )
        assert together.trial.summary() == alone.trial.summary()
    assert len({e.trial.final_com for e in batch}) >= 6  # the genomes really differ


@pytest.mark.parametrize("field, factor", [("stiffness", 1e39), ("damping", 1e39)])
def test_a_robot_that_breaks_its_world_does_not_score_the_others(any_engine, field, factor):
    """Beyond float32, Box2D 2.3 raises on a damping of 1e39 (every trial of the world ends
    with engine_error) and goes non-finite on k = 1e39 taking the other robot of its world
    with it (measured). Such a batch is re-run one robot per world: each gets its result
    alone."""
    from morpho.evaluate import _run

    good = build_scene(morpho.apply_experiment(morpho.load("quadruped"), 3))
    bad = dataclasses.replace(good, **{field: getattr(good, field) * factor})
    settings = morpho.TrialSettings(engine=any_engine)
    together = _run([good, bad], 2.0, settings)
    for scene, result in zip([good, bad], together, strict=True):
        assert result.summary() == run_scene(scene, 2.0, settings).summary()


def test_the_reference_fitness_of_a_batch_is_the_crosschecks(exp3):
    """With a reference, each evaluation carries the fitness `crosscheck` finds on the reference
    at the same step, and the engine's own fitness is unchanged by it."""
    layout = morpho.GenomeLayout.of(exp3)
    genomes = np.random.default_rng(8).uniform(layout.low, layout.high, (3, layout.size))
    terms = tuple(exp3.environment.fitness)
    step = 1 / 240
    reference = morpho.EvolutionSettings(trial=SHORT, crosscheck_step=step).reference_trial()
    checked = evaluate_batch(exp3, layout, genomes, SHORT, terms, reference)
    plain = evaluate_batch(exp3, layout, genomes, SHORT, terms)
    for genome, c, p in zip(genomes, checked, plain, strict=True):
        assert c.fitness == p.fitness and np.isnan(p.reference_fitness)
        single = crosscheck(exp3, layout.decode(genome), SHORT, crosscheck_step=step)
        assert c.reference_fitness == single.reference_fitness


def test_every_individual_is_crosschecked_in_its_batch(exp3, two_generations):
    """At --crosscheck all (the default) each generation's gap statistics are those of its
    individuals re-run one by one on the reference; the GA's own columns are the same at every
    level, and "off" checks nothing."""
    from morpho.crosscheck import crosscheck_many, population_gaps

    base, full = two_generations
    assert base.crosscheck == "all"
    last = full.history[-1]
    params = [full.layout.decode(g) for g in full.final_population]
    checks = crosscheck_many(exp3, params, SHORT, crosscheck_step=base.crosscheck_step)
    expected = population_gaps(
        np.array([c.fitness for c in checks]),
        np.array([c.reference_fitness for c in checks]),
        base.gap_tolerance,
    )
    assert expected["gap_median"] == last.gap_median and expected["gap_p90"] == last.gap_p90
    assert (expected["gap_over"], expected["spearman"]) == (last.gap_over, last.rank_correlation)
    champions = morpho.evolve(exp3, dataclasses.replace(base, crosscheck="champions"))
    off = morpho.evolve(exp3, dataclasses.replace(base, crosscheck="off"))
    engine_columns = ("best", "mean", "std", "median", "worst", "blowups", "best_class")
    for a, b, c in zip(full.history, champions.history, off.history, strict=True):
        assert [getattr(a, k) for k in engine_columns] == [getattr(b, k) for k in engine_columns]
        assert [getattr(a, k) for k in engine_columns] == [getattr(c, k) for k in engine_columns]
        assert np.isnan(b.gap_median) and np.isnan(c.rank_correlation)
    assert champions.checks == full.checks and off.checks == {}


def test_each_champion_check_carries_its_chaos_test(two_generations):
    _, result = two_generations
    for check in result.checks.values():
        chaos = check["chaos"]
        assert set(chaos) == {
            "fitness",
            "shifted_fitness",
            "half_step_fitness",
            "change",
            "chaotic",
        }
        assert chaos["fitness"] == check["fitness"]
    row = result.history[-1].row(result.check_of(result.history[-1].best_genome))
    assert row["chaotic"] == int(result.is_chaotic(result.history[-1].best_genome))


def record(generation: int, best: float, gene: float):
    return morpho.evolution.GenerationRecord(
        generation, best, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, {}, np.array([gene]), 0.0
    )


def test_a_flagged_champion_is_never_chosen():
    from morpho.crosscheck import ChampionCheck
    from morpho.evolution import chosen_record, genome_key

    def check(flags):
        gaps = dict(fitness_gap=0.2 if flags else 0.0, rms_gap=0.0, horizon=1.0, tolerance=0.1)
        return ChampionCheck(
            fitness=0.5, reference_fitness=0.5, terms={}, reference_terms={}, flags=flags, **gaps
        )

    history = [record(0, 0.3, 1.0), record(1, 0.5, 2.0), record(2, 0.9, 3.0), record(3, 0.9, 4.0)]
    flags = {1.0: (), 2.0: (), 3.0: ("fitness_gap",), 4.0: ("fitness_gap",)}
    checks = {genome_key(np.array([g])): check(f) for g, f in flags.items()}
    assert chosen_record(history, checks).generation == 1  # the fittest unflagged
    assert chosen_record(history, {}).generation == 2  # unchecked: the fittest, the first of equals
    all_flagged = {k: check(("fitness_gap",)) for k in checks}
    assert chosen_record(history, all_flagged).generation == 2  # nothing confirmed: the fittest


def test_an_unknown_crosscheck_level_is_one_line_and_exit_2(tmp_path):
    from typer.testing import CliRunner

    from morpho.cli import app

    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["evolve", "quadruped", "--crosscheck", "some", "--out", out])
    assert result.exit_code == 2 and "--crosscheck: must be one of all" in result.stderr
    assert "Traceback" not in result.output and not out.exists()
    with pytest.raises(morpho.SettingsError, match="crosscheck"):
        morpho.EvolutionSettings(crosscheck="most")


def _task(x):
    return x * x, os.getpid()


def test_evaluator_map_runs_tasks_on_the_workers_in_order(exp3):
    with Evaluator(exp3, SHORT, ("distance",), workers=2) as evaluator:
        out = evaluator.map(_task, range(6))
        (one,) = evaluator.map(_task, [7])
    assert [x for x, _ in out] == [i * i for i in range(6)]
    assert os.getpid() not in {pid for _, pid in out}  # on the pool's workers
    assert one == (49, os.getpid())  # one task runs here
