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
from morpho.engines import Box2D3Numerics, Numerics, ReferenceNumerics
from morpho.genome import GenomeLayout
from morpho.morphology import from_data
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_batch, run_scene

#: The measurements below were made on Box2D 2.3 at 1/60 s; pin them whatever the defaults.
BOX2D_60 = {"engine": "box2d", "numerics": Numerics(dt=1 / 60)}
#: The artefact below was measured on Box2D 3.1 at 1/120 s with 2 substeps (the default when it
#: was measured); pinned whatever the defaults.
BOX2D3_120 = {"engine": "box2d3", "numerics": Box2D3Numerics(dt=1 / 120, substeps=2)}

runner = CliRunner()


def exp3() -> morpho.Morphology:
    return morpho.apply_experiment(morpho.load("quadruped"), 3)


def artefact_genome():
    """Seed-19 random experiment-3 genome, 10 s: Box2D 3.1 at 1/120 s with 2 substeps scores
    0.671, the reference 0.019 at its 1/120 s cross-check step (0.065 at 1/1920 s), and Box2D
    3.1 itself 0.063 at 1/240 s or with 4 substeps: a gait of the step. (The seed-0 genome this
    test used to take, 1.9 m on version 0.1's Box2D 2.3 at 1/60 s, no longer walks off since
    the damping compensation goes below 0: tests/test_box2d_vs_reference.py; of seeds 0-39 only
    seed 19 has a gap above 0.2 at the default or on Box2D 2.3 at 1/60 s.)"""
    layout = GenomeLayout.of(exp3())
    return layout.decode(np.random.default_rng(19).uniform(layout.low, layout.high))


@pytest.fixture(scope="module")
def artefact():
    return crosscheck(
        exp3(), artefact_genome(), TrialSettings(trial_time=10.0, **BOX2D3_120), tolerance=0.05
    )


def test_record_holds_both_engines(artefact):
    c = artefact
    assert (c.engine, c.reference) == ("box2d3", "reference")
    assert c.fitness_gap == abs(c.reference_fitness - c.fitness)
    assert set(c.terms) == set(c.reference_terms) == {"distance", "altitude"}
    assert c.horizon == pytest.approx(10.0)
    # Measured: Box2D 3.1 fitness 0.671 vs reference 0.019; RMS trajectory gap 1.28 m.
    assert c.fitness > 0.5 and c.reference_fitness < 0.25
    assert c.rms_gap > 1.0
    assert "fitness_gap" in c.flags and not c.ok
    json.dumps(c.summary())


def test_same_engine_twice_has_no_gap():
    settings = TrialSettings(engine="reference", trial_time=2.0, numerics=Numerics(dt=1 / 60))
    c = crosscheck(exp3(), artefact_genome(), settings, crosscheck_step=1 / 480)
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
        engine="reference", record=True, numerics=ReferenceNumerics(dt=1 / 60, max_step=1 / 120)
    )
    batch = run_batch(scenes, 10.0, settings)
    assert {r.blowup for r in batch} == {None, "left_field"}
    assert sum(r.reached_goal for r in batch) == 2
    for scene, b in zip(scenes, batch, strict=True):
        a = run_scene(scene, 10.0, settings)
        assert a.summary() == b.summary()
        np.testing.assert_array_equal(a.trajectory, b.trajectory)


def test_crosscheck_many_matches_crosscheck(artefact):
    settings = TrialSettings(trial_time=10.0, **BOX2D3_120)
    many = crosscheck_many(exp3(), [artefact_genome()], settings, tolerance=0.05)
    assert many[0].summary() | {"wall_time": None} == artefact.summary() | {"wall_time": None}


@pytest.mark.parametrize("seed, robust", [(3, True), (4, False)])
def test_perturbation_spread_separates_robust_from_fragile(seed, robust):
    """Random experiment-3 genomes over 10 s on Box2D 2.3 at 1/60 s. Measured spread: seed 3
    0.027 (fitness 0.30-0.33 under every perturbation), seed 4 0.31 (0.254 with k -5 %, 0.712
    with k +5 %). (Version 0.1's mapping: 0.011 and 0.42; the thresholds sit between the two
    with a margin of about 2 on each side.)"""
    layout = GenomeLayout.of(exp3())
    params = layout.decode(np.random.default_rng(seed).uniform(layout.low, layout.high))
    spread = perturbation_spread(exp3(), params, TrialSettings(trial_time=10.0, **BOX2D_60))
    assert set(spread.fitness) == {name for name, _, _ in PERTURBATIONS}
    assert (spread.spread < 0.06) if robust else (spread.spread > 0.15)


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
    # At 1/60 s with the default substeps (4) the seed-19 artefact is there too (measured 0.686
    # vs the reference's 0.019); at the default 1/120 s it is not (0.063).
    args = ["crosscheck", "quadruped", "-e", "3", "--genome", str(best), "--trial-time", "10"]
    args += ["--dt", str(1 / 60)]
    gap = runner.invoke(app, args)
    assert gap.exit_code == 1, gap.output  # fitness gap 0.67 > default tolerance 0.1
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
        (["quadruped", "--genome", "missing.json"], "missing.json: no such file"),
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


@pytest.mark.parametrize("seed, chaotic", [(1, False), (28, True)])
def test_chaos_test_names_fragile_gaits(seed, chaotic):
    """Random experiment-3 genomes over 100 s on box2d3 at 1/120 s, 4 substeps. Measured: seed 1
    moves by 0.0000 (shifted and at half the step), seed 28 by 0.23 with the start positions
    shifted by 1e-6 m and 0.28 at half the step."""
    layout = GenomeLayout.of(exp3())
    params = layout.decode(np.random.default_rng(seed).uniform(layout.low, layout.high))
    settings = TrialSettings(engine="box2d3", numerics=Box2D3Numerics(dt=1 / 120, substeps=4))
    record = chaos_test(exp3(), params, settings)
    assert record["chaotic"] is chaotic
    assert (record["change"] > 0.15) if chaotic else (record["change"] < 0.02)
    assert record["change"] == max(
        abs(record["shifted_fitness"] - record["fitness"]),
        abs(record["half_step_fitness"] - record["fitness"]),
    )


def test_a_robot_standing_still_is_not_chaotic():
    record = chaos_test(exp3(), None, TrialSettings(engine="reference", trial_time=5.0))
    assert not record["chaotic"] and record["change"] < 1e-5  # measured 4.6e-7
