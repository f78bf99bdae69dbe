"""The command line, run as a real process on real files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import morpho

REPO = Path(__file__).resolve().parents[1]


def morpho_cli(*args, cwd=None, check=False) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, "-m", "morpho", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def assert_clean_error(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout
    for needle in needles:
        assert needle in proc.stderr, proc.stderr


EVOLVE = [
    "--experiment",
    "3",
    "--generations",
    "3",
    "--population",
    "10",
    "--trial-time",
    "15",
    "--seed",
    "1",
    "--workers",
    "2",
    "--quiet",
]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    # From an unrelated folder, by bundled name: "must work exactly as typed, from any folder".
    morpho_cli("evolve", "quadruped.json", *EVOLVE, "--out", out, cwd=out.parent, check=True)
    return out


def test_evolve_writes_the_four_files(run_dir):
    for name in ("history.csv", "best.json", "fitness.png", "run.json"):
        assert (run_dir / name).stat().st_size > 0, name
    lines = (run_dir / "history.csv").read_text().splitlines()
    assert lines[0].startswith("generation,best,mean,std")
    assert len(lines) == 4
    best = json.loads((run_dir / "best.json").read_text())
    assert set(best["terms"]) == {"distance", "altitude"}
    # Both engines' terms of the champion, and its fitness under dt, k, friction nudges.
    assert set(best["crosscheck"]["reference_terms"]) == {"distance", "altitude"}
    assert best["crosscheck"]["fitness"] == best["fitness"]
    assert len(best["perturbation"]["fitness"]) == 6
    assert len(best["genome"]) == 16
    morpho.morphology.from_data(best["morphology"])  # the applied morphology is a valid file
    info = json.loads((run_dir / "run.json").read_text())
    assert info["seed"] == 1 and info["versions"]["Box2D"] and info["wall_time_s"] > 0
    assert (run_dir / "fitness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_same_command_gives_identical_history(run_dir, tmp_path):
    morpho_cli(
        "evolve", REPO / "morphologies" / "quadruped.json", *EVOLVE, "--out", tmp_path, check=True
    )
    assert (tmp_path / "history.csv").read_bytes() == (run_dir / "history.csv").read_bytes()


def test_simulate_replays_the_best_genome(run_dir):
    proc = morpho_cli(
        "simulate",
        "quadruped",
        "--experiment",
        "3",
        "--trial-time",
        "15",
        "--genome",
        run_dir / "best.json",
        "--json",
        check=True,
    )
    replay = json.loads(proc.stdout)
    best = json.loads((run_dir / "best.json").read_text())
    assert replay["fitness"] == pytest.approx(best["fitness"], abs=0)
    assert replay["terms"] == best["terms"]


def test_validate_reports_every_problem_with_its_path(tmp_path):
    data = json.loads(morpho.bundled.resolve("quadruped").read_text())
    data["springs"][0]["b"] = 99
    data["muscles"][0]["amplitude"] = 3
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    proc = morpho_cli("validate", bad)
    assert_clean_error(
        proc, f"{bad}: $.springs[0].b: no mass with id 99", f"{bad}: $.muscles[0].amplitude"
    )
    assert morpho_cli("validate", "morphologies/quadruped.json", cwd=REPO).returncode == 0


@pytest.mark.parametrize(
    "content, needle",
    [(b"{not json", "invalid JSON"), (b"\xff\xfe", "not UTF-8"), (b"", "invalid JSON")],
)
def test_unreadable_input_gets_one_line(tmp_path, content, needle):
    f = tmp_path / "x.json"
    f.write_bytes(content)
    for command in ("validate", "simulate", "evolve"):
        proc = morpho_cli(command, f)
        assert_clean_error(proc, needle)
        assert len(proc.stderr.strip().splitlines()) == 1


def test_missing_file_and_directory(tmp_path):
    assert_clean_error(morpho_cli("evolve", tmp_path / "nope.json"), "no such file")
    assert_clean_error(morpho_cli("simulate", tmp_path), "is a directory")


def test_unwritable_out_is_refused_before_any_work(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = morpho_cli("evolve", "quadruped", *EVOLVE, "--out", blocker / "sub")
    assert_clean_error(proc, "--out")
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "thesis.tex").write_text("precious")
    proc = morpho_cli("evolve", "quadruped", *EVOLVE, "--out", stranger)
    assert_clean_error(proc, "not empty")
    assert sorted(os.listdir(stranger)) == ["thesis.tex"]


def test_bad_genome_file(tmp_path):
    g = tmp_path / "g.json"
    g.write_text('{"parameters": {"phi": [1]}}')
    assert_clean_error(
        morpho_cli("simulate", "quadruped", "--genome", g), "g.json: $.parameters.R: Field required"
    )


def test_bad_engine_name():
    assert_clean_error(morpho_cli("simulate", "quadruped", "--engine", "bullet"), "unknown engine")


@pytest.mark.slow
def test_schema_list_help():
    schema = json.loads(morpho_cli("schema", check=True).stdout)
    assert schema["title"] == "morpho morphology"
    listing = morpho_cli("list", check=True).stdout
    assert "quadruped" in listing and "caterpillar" in listing
    for command in ("evolve", "simulate", "validate", "schema", "list"):
        out = morpho_cli(command, "--help", check=True).stdout
        assert "Example:" in out, command
