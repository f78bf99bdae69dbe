"""Smoke tests of `morpho bench experiment` (real `morpho evolve` runs in fresh processes,
timed from outside: the rows and their columns, no timing assertions), apart from the other
benchmarks' (tests/test_bench.py) so that the two long runs start early on a worker of their
own (`--dist loadfile`)."""

from __future__ import annotations

import csv
import os
import subprocess

import pytest
from typer.testing import CliRunner

from morpho.cli import app

runner = CliRunner()


@pytest.mark.slow
def test_bench_experiment_times_engines_side_by_side_on_one_and_all_workers(tmp_path) -> None:
    """Real `morpho evolve` runs measured from outside, --engine twice: one row per engine and
    worker count (1 and all cores) in one run, each with its compile seconds apart (measured
    in an untimed warm-up; 0 when numba's cache held the kernels), the SIMD level, and the
    accuracy of its default setting from a --fitness table."""
    table = tmp_path / "fitness.csv"
    rows = [
        {
            "set": "all",
            "setting": "euler h=dt/4 @ 1/120",
            "p90_abs_gap": 0.01,
            "share_gt_0.1": 0.02,
        },
        {"set": "all", "setting": "box2d3 4 sub @ 1/120", "p90_abs_gap": 0.1, "share_gt_0.1": 0.1},
    ]
    with table.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    args = ["bench", "experiment", "--quick", "--no-previous", "--quiet"]
    args += ["--engine", "euler", "--engine", "box2d3", "--fitness", str(table)]
    result = runner.invoke(app, [*args, "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    with (tmp_path / "out" / "experiment.csv").open() as f:
        got = list(csv.DictReader(f))
    cores = sorted({1, os.cpu_count() or 1})
    assert sorted((r["code"], r["engine"], int(r["workers"])) for r in got) == sorted(
        (f"this code, {engine}", engine, w) for engine in ("euler", "box2d3") for w in cores
    )
    for r in got:
        assert float(r["wall_s"]) > 0 and float(r["cpu_s"]) > 0
        assert float(r["peak_rss_per_worker_MiB"]) > 10  # a Python process with numpy
        assert 0 < float(r["last_best_fitness"]) <= 1
        assert r["package"].endswith("__init__.py")  # the morpho that ran is named
        assert float(r["compile_s"]) >= 0 and r["simd"]
    accuracy = {r["engine"]: float(r["fitness_p90_abs_gap"]) for r in got}
    assert accuracy == {"euler": 0.01, "box2d3": 0.1}
    with (tmp_path / "out" / "experiment_summary.csv").open() as f:
        summary = list(csv.DictReader(f))
    assert {"wall_s_median", "parallel_efficiency", "rss_growth_per_worker_MiB_max"} <= set(
        summary[0]
    )


@pytest.mark.slow
def test_bench_experiment_times_a_commit_beside_this_code(tmp_path) -> None:
    """--also COMMIT runs that commit's package with the same options; --workers 1 alone
    gives no efficiency (nothing to compare with); an unknown commit is one line, exit 2."""
    if subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True).returncode != 0:
        pytest.skip("not a git checkout")
    args = ["bench", "experiment", "--quick", "--no-previous", "--quiet", "--workers", "1"]
    args += ["--engine", "reference", "--reference-step", str(1 / 240)]
    result = runner.invoke(app, [*args, "--also", "HEAD", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    with (tmp_path / "experiment.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["code"], r["workers"]) for r in rows] == [("this code", "1"), ("commit HEAD", "1")]
    assert "morpho-bench-experiment-" in rows[1]["package"]  # the extracted tree ran
    assert {r["engine"] for r in rows} == {"reference"}
    assert {float(r["reference_step"]) for r in rows} == {1 / 240}
    # The commit's tree is fresh, so its untimed warm-up is the kernels' first use there: it
    # compiles them, saying so in a line per kernel with its seconds (parsed into compile_s),
    # and the timed run after it, another process, loads them from numba's cache, silently.
    assert float(rows[1]["compile_s"]) > 0
    assert float(rows[1]["compile_s_in_timed_run"]) == 0
    with (tmp_path / "experiment_summary.csv").open() as f:
        assert {r["parallel_efficiency"] for r in csv.DictReader(f)} == {""}
    result = runner.invoke(app, [*args, "--also", "nosuchcommit", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "--also nosuchcommit" in result.output
    result = runner.invoke(app, [*args[:-4], "--workers", "0,x", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "--workers '0,x'" in result.output


def test_bench_experiment_refuses_a_commit_without_the_options(tmp_path) -> None:
    """A commit whose evolve has no --reference-step is refused before anything runs or any
    folder is made (f3bcde4: the last commit before the option)."""
    git = ["git", "rev-parse", "--verify", "f3bcde4^{commit}"]
    known = subprocess.run(git, capture_output=True)
    if known.returncode != 0:
        pytest.skip("not a git checkout with that commit")
    out = tmp_path / "out"
    args = ["bench", "experiment", "--quick", "--no-previous", "--engine", "reference"]
    args += ["--reference-step", "0.004"]
    result = runner.invoke(app, [*args, "--also", "f3bcde4", "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert "--also f3bcde4: its morpho evolve has no --reference-step" in result.output
    assert not out.exists()


def test_bench_experiment_extracts_the_previous_release(tmp_path) -> None:
    """v0.1's package comes out of git whole (it is what the benchmark runs beside this code)."""
    from morpho.bench import experiment

    tree, why = experiment._previous_release(experiment.PREVIOUS_RELEASE, tmp_path / "v01")
    if tree is None:
        pytest.skip(why)  # not a git checkout with that commit
    assert (tree / "morpho" / "cli.py").is_file()  # v0.1 had one CLI module
    assert not (tree / "morpho" / "engines" / "_reference_kernel.py").exists()
