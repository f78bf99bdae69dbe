"""The cross-check record and the `morpho crosscheck` command (real engines, real files)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import morpho
from morpho.analytic import CASES
from morpho.cli import app
from morpho.crosscheck import (
    PERTURBATIONS,
    average_ranks,
    chaos_test,
    crosscheck,
    crosscheck_many,
    perturbation_spread,
    population_gaps,
    trajectory_gap,
)
from morpho.engines import Numerics
from morpho.genome import GenomeLayout
from morpho.morphology import from_data
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_batch, run_scene

#: The measurements below were made on Box2D 2.3 at 1/60 s; pin them whatever the defaults.
BOX2D_60 = {"engine": "box2d", "numerics": Numerics(dt=1 / 60)}

runner = CliRunner()


def exp3() -> morpho.Morphology:
    return morpho.apply_experiment(morpho.load("quadruped"), 3)


def artefact_genome():
    """Seed-0 random experiment-3 genome: Box2D at 1/60 s walks 1.9 m in 10 s, the reference
    0.23 m (tests/test_box2d_vs_reference.py)."""
    layout = GenomeLayout.of(exp3())
    return layout.decode(np.random.default_rng(0).uniform(layout.low, layout.high))


@pytest.fixture(scope="module")
def artefact():
    return crosscheck(
        exp3(), artefact_genome(), TrialSettings(trial_time=10.0, **BOX2D_60), tolerance=0.05
    )


def test_record_holds_both_engines(artefact):
    c = artefact
    assert (c.engine, c.reference) == ("box2d", "reference")
    assert c.fitness_gap == abs(c.reference_fitness - c.fitness)
    assert set(c.terms) == set(c.reference_terms) == {"distance", "altitude"}
    assert c.horizon == pytest.approx(10.0)
    # Measured: Box2D fitness 0.623 (distance 0.695) vs reference 0.172 (distance 0.204);
    # RMS trajectory gap 1.53 m.
    assert c.fitness > 0.5 and c.reference_fitness < 0.25
    assert c.rms_gap > 1.0
    assert "fitness_gap" in c.flags and not c.ok
    json.dumps(c.summary())


def test_same_engine_twice_has_no_gap():
    settings = TrialSettings(engine="reference", trial_time=2.0, numerics=Numerics(dt=1 / 60))
    c = crosscheck(exp3(), artefact_genome(), settings, reference_max_step=1 / 480)
    assert c.fitness_gap == 0.0 and c.rms_gap == 0.0 and c.ok


def test_batched_reference_trials_equal_single_trials():
    """Goal 0.15 m ahead and the field's left edge 5 cm behind the rear foot: of these six
    seed-5 genomes two reach the goal (0.3 s, 0.4 s) and four leave the field, so early stops
    of both kinds happen inside one batch. Records and trajectories are identical."""
    data = exp3().model_dump()
    data["environment"]["goal"]["x_min"] = 0.15
    data["environment"]["field"]["x_min"] = -0.6
    robot = from_data(data)
    layout = GenomeLayout.of(robot)
    genomes = np.random.default_rng(5).uniform(layout.low, layout.high, (6, layout.size))
    scenes = [build_scene(robot, layout.decode(g)) for g in genomes]
    settings = TrialSettings(
        engine="reference", record=True, numerics=Numerics(dt=1 / 60, reference_max_step=1 / 120)
    )
    batch = run_batch(scenes, 10.0, settings)
    assert {r.blowup for r in batch} == {None, "left_field"}
    assert sum(r.reached_goal for r in batch) == 2
    for scene, b in zip(scenes, batch, strict=True):
        a = run_scene(scene, 10.0, settings)
        assert a.summary() == b.summary()
        np.testing.assert_array_equal(a.trajectory, b.trajectory)


def test_crosscheck_many_matches_crosscheck(artefact):
    settings = TrialSettings(trial_time=10.0, **BOX2D_60)
    many = crosscheck_many(exp3(), [artefact_genome()], settings, tolerance=0.05)
    assert many[0].summary() | {"wall_time": None} == artefact.summary() | {"wall_time": None}


@pytest.mark.parametrize("seed, robust", [(3, True), (4, False)])
def test_perturbation_spread_separates_robust_from_fragile(seed, robust):
    """Random experiment-3 genomes over 10 s on Box2D. Measured spread: seed 3 0.011 (fitness
    0.329 moves by <= 0.012), seed 4 0.42 (0.263 jumps to 0.683 with k +5 %)."""
    layout = GenomeLayout.of(exp3())
    params = layout.decode(np.random.default_rng(seed).uniform(layout.low, layout.high))
    spread = perturbation_spread(exp3(), params, TrialSettings(trial_time=10.0, **BOX2D_60))
    assert set(spread.fitness) == {name for name, _, _ in PERTURBATIONS}
    assert (spread.spread < 0.03) if robust else (spread.spread > 0.3)


def test_trajectory_gap_needs_recorded_trials():
    plain = morpho.run_trial(exp3(), None, TrialSettings(trial_time=0.5))
    with pytest.raises(ValueError, match="recorded"):
        trajectory_gap(plain, plain)


def test_cli_side_by_side_and_exit_status(tmp_path):
    best = tmp_path / "best.json"
    p = artefact_genome()
    best.write_text(
        json.dumps(
            {
                "parameters": {
                    "phi": p.phase.tolist(),
                    "R": p.amplitude.tolist(),
                    "k": p.k,
                    "T": p.T,
                    "A": p.A,
                }
            }
        )
    )
    args = ["crosscheck", "quadruped", "-e", "3", "--genome", str(best), "--trial-time", "10"]
    gap = runner.invoke(app, args)
    assert gap.exit_code == 1, gap.output  # fitness gap 0.45 > default tolerance 0.1
    assert "fitness gap" in gap.stdout and "flags: fitness_gap" in gap.stdout
    loose = runner.invoke(app, [*args, "--tolerance", "0.9", "--json"])
    assert loose.exit_code == 0, loose.output
    record = json.loads(loose.stdout)
    assert record["flags"] == [] and len(record["perturbed"]) == len(PERTURBATIONS)


def test_cli_analytic_prints_every_case():
    result = runner.invoke(app, ["crosscheck", "quadruped", "--analytic"])
    assert result.exit_code == 0, result.output
    for name in CASES:
        assert name in result.stdout
    assert "FAIL" not in result.stdout


@pytest.mark.parametrize(
    "args, needle",
    [
        (["nosuch.json"], "no such file"),
        (["quadruped", "--engine", "nope"], "is not one of"),
        (["quadruped", "--genome", "missing.json"], "cannot read"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(args, needle):
    result = runner.invoke(app, ["crosscheck", *args])
    assert result.exit_code == 2
    assert needle in result.stderr and "Traceback" not in result.output


def test_average_ranks_share_ties():
    np.testing.assert_array_equal(average_ranks([0.3, 0.1, 0.3, 0.0, 0.3]), [4, 2, 4, 1, 4])


def test_population_gaps_by_hand():
    """Values exact in binary: gaps 1/8, 1/8, 1/4, 1/8; ranks (1, 2, 3.5, 3.5) and
    (1.5, 1.5, 4, 3), centred dot product 4 over sqrt(4.5 * 4.5)."""
    f, ref = [0.0, 0.25, 0.5, 0.5], [0.125, 0.125, 0.75, 0.375]
    gaps = population_gaps(np.array(f), np.array(ref), tolerance=0.125)
    assert gaps["gap_median"] == 0.125
    assert gaps["gap_p90"] == pytest.approx(0.125 + 0.7 * 0.125)  # linear interpolation
    assert gaps["gap_over"] == 0.25  # strictly above the tolerance
    assert gaps["spearman"] == pytest.approx(4 / 4.5, rel=1e-15)
    constant = population_gaps(np.zeros(4), np.array(ref), tolerance=0.125)
    assert np.isnan(constant["spearman"])


def test_spearman_agrees_with_scipy():
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(3)
    f = np.round(rng.uniform(0, 1, 50), 1)  # many ties
    ref = np.round(f + rng.normal(0, 0.2, 50), 1)
    expected = stats.spearmanr(f, ref).statistic
    assert population_gaps(f, ref, 0.1)["spearman"] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("seed, chaotic", [(24, False), (19, True)])
def test_chaos_test_names_fragile_gaits(seed, chaotic):
    """Random experiment-3 genomes over 10 s on box2d3 at 1/120 s. Measured: seed 24 moves by
    0.0044 at most (0.0 with the start shifted by 1e-6 m), seed 19 by 0.49 at half the step."""
    layout = GenomeLayout.of(exp3())
    params = layout.decode(np.random.default_rng(seed).uniform(layout.low, layout.high))
    settings = TrialSettings(engine="box2d3", trial_time=10.0, numerics=Numerics(dt=1 / 120))
    record = chaos_test(exp3(), params, settings)
    assert record["chaotic"] is chaotic
    assert (record["change"] > 0.2) if chaotic else (record["change"] < 0.02)
    assert record["change"] == max(
        abs(record["shifted_fitness"] - record["fitness"]),
        abs(record["half_step_fitness"] - record["fitness"]),
    )


def test_a_robot_standing_still_is_not_chaotic():
    record = chaos_test(exp3(), None, TrialSettings(engine="reference", trial_time=5.0))
    assert not record["chaotic"] and record["change"] < 1e-5  # measured 4.6e-7
