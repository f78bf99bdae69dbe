"""Smoke tests of `morpho bench` (each command with --quick into a temporary folder: CSV
columns and PNGs, no timing assertions) and the skipping that the speed benchmark measures;
`morpho bench experiment`'s are tests/test_bench_experiment.py's."""

from __future__ import annotations

import csv
import gzip
import math

import pytest
from typer.testing import CliRunner

from morpho.bench import speed
from morpho.cli import app
from morpho.engines import Numerics, available, get_engine
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_scene

runner = CliRunner()

EXPECTED = {
    "accuracy": {
        "accuracy.csv": {
            "scene",
            "config",
            "engine",
            "dt",
            "cost_ms_per_s",
            "cost_min",
            "cost_max",
            "rms_position_error",
            "final_com_error",
            "fitness_rel_error",
            "reference_self_error",
            "pareto",
        },
        "accuracy_default.csv": {"rule", "config"},
    },
    "speed": {
        "speed_steps.csv": {"config", "bare_step_us", "advance_us", "trial_us", "overhead_ratio"},
        "speed_parallel.csv": {"workers", "trials_per_s", "parallel_efficiency"},
        "speed_generation.csv": {"what", "population", "seconds"},
        "speed_ablation.csv": {"skip", "skipped_s", "not_skipped_s", "same_fitness"},
        "speed_experiment_savings.csv": {"skip", "share_of_trials_saved_percent"},
        "speed_trial_loop.csv": {"engine", "batch", "part", "cpu_s_median", "times_bare_steps"},
    },
    "stability": {
        "stability.csv": {"sweep", "config", "k", "dt", "omega_h", "trial_blowup", "class"},
        "stability_summary.csv": {"config", "sweep", "stable", "flagged", "blown_up"},
    },
}
PNGS = {
    "accuracy": ["accuracy.png", "accuracy_fitness.png"],
    "speed": ["speed_steps.png"],
    "stability": ["stability_maps.png", "stability_sweeps.png"],
}


@pytest.mark.slow
@pytest.mark.parametrize("command", ["accuracy", "speed", "stability"])
def test_bench_quick_writes_csv_and_png(command, tmp_path, monkeypatch) -> None:
    if command == "stability":  # without --out: a new runs/bench-... folder, never the committed
        monkeypatch.chdir(tmp_path)
        result = runner.invoke(app, ["bench", command, "--quick", "-q"])
        assert result.exit_code == 0, result.output
        (tmp_path,) = (tmp_path / "runs").glob("bench-stability-*")
    else:
        result = runner.invoke(app, ["bench", command, "--quick", "-q", "-o", str(tmp_path)])
    assert result.exit_code == 0, result.output
    for name, columns in EXPECTED[command].items():
        with (tmp_path / name).open() as f:
            rows = list(csv.DictReader(f))
        assert rows, name
        assert columns <= set(rows[0]), (name, columns - set(rows[0]))
    for name in PNGS[command]:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_refuses_a_file_as_out(tmp_path) -> None:
    target = tmp_path / "file"
    target.write_text("x")
    result = runner.invoke(app, ["bench", "stability", "--quick", "--out", str(target)])
    assert result.exit_code == 2 and "not a folder" in result.output


def test_skipping_gives_the_same_fitness(engine) -> None:
    """Every skip expected to be exact (no floor, no gravity, no recording) gives bit-identical
    fitness to the same scene without it. Still muscles (R*A = 0) skip their per-step update:
    exact on box2d, where re-setting a joint's length to its value changes nothing; box2d3's
    setter zeroes the joint's warm-start impulse, so there it is only measured. A float64
    engine (euler) feels the 1e-12 m/s^2 gravity of "no gravity"'s comparison: only measured."""
    rows = speed.ablation(engine, trial_time=2.0, repeats=1)
    exact = [r for r in rows if r["same_expected"]]
    assert len(exact) >= 2
    for row in exact:
        assert row["same_fitness"], row
    still = next(r for r in rows if r["skip"].startswith("R*A = 0"))
    assert still["same_fitness"] or engine == "box2d3", still


@pytest.mark.skipif(not available("pymunk"), reason="pymunk (the bench extra) not installed")
def test_pymunk_hanging_spring_settles_at_m_g_over_k() -> None:
    """A 0.1 kg mass on a k = 125 N/m spring, zeta 1 (overdamped): after 3 s it hangs m g / k
    = 7.85 mm below its rest length; Chipmunk is float64, so to 1e-6 m."""
    from morpho.bench.scenes import hanging_morphology

    scene = build_scene(hanging_morphology(125.0, 0.1, 1.0))
    world = get_engine("pymunk").build([scene], Numerics(dt=1 / 240))
    assert [s.stiffness for s in world.joints] == [125.0]
    assert world.joints[0].damping == pytest.approx(float(scene.damping[0]))
    world.advance(720)
    assert world.positions()[0, 1, 1] == pytest.approx(1.5 - 0.1 * 9.81 / 125.0, abs=1e-6)
    assert world.positions()[0, 0].tolist() == [0.0, 2.0]  # the anchor


@pytest.mark.skipif(not available("pymunk"), reason="pymunk (the bench extra) not installed")
def test_pymunk_trial_is_finite_and_deterministic() -> None:
    from morpho.bench.scenes import walking_scene

    settings = TrialSettings(engine="pymunk", numerics=Numerics(dt=1 / 120), record=True)
    a, b = (run_scene(walking_scene(), 3.0, settings) for _ in range(2))
    assert a.blowup is None and math.isfinite(a.final_com[0])
    assert (a.trajectory == b.trajectory).all()


def test_fitness_truth_needs_the_finest_pair_to_agree() -> None:
    from morpho.bench.fitness import AGREE, TRUTH_STEPS, classify, coarse_only

    assert classify([0.5, 0.6, 0.6 + AGREE / 2]) == (0.6 + AGREE / 2, TRUTH_STEPS[2])
    for values in ([0.5, 0.5 + AGREE / 2, 0.7], [0.5, 0.6, 0.7]):
        value, step = classify(values)
        assert math.isnan(value) and math.isnan(step)  # chaotic
    assert coarse_only([0.5, 0.5 + AGREE / 2, 0.7])
    assert not coarse_only([0.5, 0.6, 0.7]) and not coarse_only([0.5, 0.6, 0.6])


@pytest.mark.slow
def test_bench_fitness_quick_measures_gaps_against_the_truth(tmp_path) -> None:
    """The quick run (4 genomes each of the exp-3 and caterpillar random sets, 10 s trials):
    the reference at the truth step is the truth, chaotic genomes are counted and left out of
    the statistics, and a finer Box2D 3.1 step shrinks the median gap (measured: 0.0073 at
    1/60 s, 0.0031 at 1/240 s)."""
    args = ["--quick", "--quiet", "--out", str(tmp_path), "--cache", str(tmp_path / "cache")]
    result = runner.invoke(app, ["bench", "fitness", *args])
    assert result.exit_code == 0, result.output
    with (tmp_path / "fitness.csv").open() as f:
        table = {(r["set"], r["setting"]): r for r in csv.DictReader(f)}
    with gzip.open(tmp_path / "fitness_genomes.csv.gz", "rt") as f:
        genomes = list(csv.DictReader(f))
    assert (tmp_path / "fitness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with (tmp_path / "fitness_default.csv").open() as f:
        choice = {r["set"]: r for r in csv.DictReader(f)}
    assert set(choice) == {"all"} and choice["all"]["rule"]
    finest = [g for g in genomes if g["setting"] == "reference h=1/7680"]
    converged = [g for g in finest if g["chaotic"] == "False"]
    assert converged and all(float(g["gap"]) == 0.0 for g in converged)
    chaotic = {(g["set"], g["index"]) for g in finest if g["chaotic"] == "True"}
    for name in ("quadruped-exp3-random", "caterpillar-random", "all"):
        row = table[(name, "box2d3 2 sub @ 1/120")]
        mine = {k for k in chaotic if name in ("all", k[0])}
        assert int(row["n_chaotic"]) == len(mine)
        assert int(row["n_scored"]) + int(row["n_chaotic"]) == int(row["n_genomes"])
    assert len(chaotic) >= 1  # measured: one of the 8 genomes
    assert table[("all", "box2d3 4 sub @ 1/120")]["is_default"] == "True"  # 2 sub before issue 11
    coarse = float(table[("all", "box2d3 2 sub @ 1/60")]["median_abs_gap"])
    fine = float(table[("all", "box2d3 2 sub @ 1/240")]["median_abs_gap"])
    assert fine < coarse


def test_bench_fitness_bad_set_is_one_line(tmp_path) -> None:
    sets = tmp_path / "data" / "sets"
    sets.mkdir(parents=True)
    (sets / "bad.json").write_text(
        '{"name": "bad", "morphology": "quadruped", "experiment": 3, "kind": "random",'
        ' "gene_names": ["phi1"], "genomes": [[0.0]]}'
    )
    args = ["bench", "fitness", "--quiet", "--data", str(tmp_path / "data")]
    result = runner.invoke(app, [*args, "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "bad.json: $.gene_names" in result.output
    result = runner.invoke(app, [*args, "--set", "nosuch", "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "nosuch" in result.output


def test_fitness_truth_cache_is_extended_never_shrunk(tmp_path) -> None:
    """The committed truth of the caterpillar's random set, cut to 2 rows: asking for 3 genomes
    computes only the third (the first two stay the committed bits), which reproduces the
    committed row to 1e-12 (it was computed by the RK4 kernel before issue 21's sine
    recurrence: measured 4.4e-16 apart); asking for 1 then reads the cache and leaves its 3
    rows."""
    from morpho.bench import fitness as F

    data = tmp_path / "data"
    (data / "sets").mkdir(parents=True)
    (data / "truth").mkdir()
    name = "caterpillar-random"
    (data / "sets" / f"{name}.json").write_bytes((F.DATA / "sets" / f"{name}.json").read_bytes())
    committed = (F.DATA / "truth" / f"{name}.csv").read_text().splitlines()
    (data / "truth" / f"{name}.csv").write_text("\n".join(committed[:3]) + "\n")
    gset = F.load_set(data / "sets" / f"{name}.json")
    rows = F.truth([gset.head(3)], data, workers=1)[name]
    with (data / "truth" / f"{name}.csv").open() as f:
        cached = list(csv.DictReader(f))
    with (F.DATA / "truth" / f"{name}.csv").open() as f:
        expected = list(csv.DictReader(f))[:3]
    strip = ("cpu_s_h480", "cpu_s_h1920", "cpu_s_h7680")
    values = ("fitness_h480", "fitness_h1920", "fitness_h7680", "truth")
    assert [{k: v for k, v in r.items() if k not in strip + values} for r in cached] == [
        {k: v for k, v in r.items() if k not in strip + values} for r in expected
    ]
    assert cached[:2] == expected[:2]  # read from the cache, not recomputed
    for key in values:
        assert float(cached[2][key]) == pytest.approx(float(expected[2][key]), rel=0, abs=1e-12)
    assert [r["index"] for r in rows] == [0, 1, 2]
    assert len(F.truth([gset.head(1)], data, workers=1)[name]) == 1
    assert (data / "truth" / f"{name}.csv").read_text().count("\n") == 4


def test_bench_fitness_sweeps_an_engine_over_its_own_knobs() -> None:
    """An engine outside the measured grid (euler) is swept over its `knobs(1/120)`, and its
    default row is the knob equal to `Numerics()`; `only` keeps the settings by label prefix."""
    from morpho.bench import fitness
    from morpho.engines import get_engine

    labels = [c.label for c in fitness.settings(only=["euler"])]
    assert labels == [f"euler {k} @ 1/120" for k in get_engine("euler").knobs(1 / 120)]
    assert fitness.default_label("euler") == "euler h=dt/4 @ 1/120"
    assert fitness.default_label() == "box2d3 4 sub @ 1/120"
    assert [c.label for c in fitness.settings(only=["box2d3 4 sub @ 1/120"])] == [
        "box2d3 4 sub @ 1/120"
    ]
