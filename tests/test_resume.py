"""Checkpoints: resume gives the uninterrupted history byte for byte; signals stop cleanly."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest

#: Real runs, in process and interrupted by real signals in real processes.
pytestmark = pytest.mark.slow

#: Small runs (6 individuals, 3-s trials): a resume gives the uninterrupted history at any
#: size. Twelve generations, so that a run signalled after its second is still going.
ARGS = [
    "quadruped",
    "--experiment",
    "3",
    "--population",
    "6",
    "--trial-time",
    "3",
    "--seed",
    "5",
    "--quiet",
]
#: In process the trials run here (where they run does not change the history: the signalled
#: run has two workers, and its resume equals the uninterrupted run of one).
HERE = ["--workers", "1"]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, cli) -> Path:
    out = tmp_path_factory.mktemp("whole")
    proc = cli("evolve", *ARGS, *HERE, "--generations", "12", "--out", out)
    assert proc.returncode == 0, proc.stderr
    return out


def generations_done(out: Path) -> int:
    try:
        return len(json.loads((out / "checkpoint.json").read_text())["history"])
    except (FileNotFoundError, json.JSONDecodeError):
        return 0


def test_stop_after_k_then_resume_equals_uninterrupted(uninterrupted, tmp_path, cli):
    assert cli("evolve", *ARGS, *HERE, "--generations", "5", "--out", tmp_path).returncode == 0
    proc = cli("evolve", "--resume", tmp_path, *HERE, "--generations", "12", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "history.csv").read_bytes() == (uninterrupted / "history.csv").read_bytes()
    a, b = (json.loads((d / "checkpoint.json").read_text()) for d in (tmp_path, uninterrupted))
    for key in ("population", "evaluated", "fitness", "best_genome", "fingerprint"):
        assert a[key] == b[key], key  # the next generation too, so that a resume can extend
    best = json.loads((tmp_path / "best.json").read_text())
    assert best == json.loads((uninterrupted / "best.json").read_text())


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_leaves_a_checkpoint_that_resumes_identically(
    uninterrupted, tmp_path, sig, code, cli
):
    proc = cli.start("evolve", *ARGS, "--workers", "2", "--generations", "12", "--out", tmp_path)
    deadline = time.monotonic() + 120
    while generations_done(tmp_path) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == code, stderr
    assert f"Resume with: morpho evolve --resume {tmp_path}" in stderr
    assert "Traceback" not in stderr
    done = generations_done(tmp_path)
    assert 2 <= done < 12
    assert len((tmp_path / "history.csv").read_text().splitlines()) == done + 1
    assert json.loads((tmp_path / "run.json").read_text())["complete"] is False
    resumed = cli("evolve", "--resume", tmp_path, *HERE, "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert (tmp_path / "history.csv").read_bytes() == (uninterrupted / "history.csv").read_bytes()


def test_mismatched_or_corrupt_checkpoint_is_refused(uninterrupted, tmp_path, cli):
    mismatched = [("--seed", "6"), ("--population", "12"), ("--engine", "reference")]
    for option, value in [*mismatched, ("--crosscheck", "off")]:
        proc = cli("evolve", "--resume", uninterrupted, option, value)
        assert proc.returncode == 2 and "the run was made with" in proc.stderr, proc.stderr
    proc = cli("evolve", "caterpillar", "--resume", uninterrupted)
    assert proc.returncode == 2 and "another morphology" in proc.stderr
    # Tampered content: the digest over the whole checkpoint no longer matches.
    data = json.loads((uninterrupted / "checkpoint.json").read_text())
    data["settings"]["seed"] = 99
    (tmp_path / "checkpoint.json").write_text(json.dumps(data))
    proc = cli("evolve", "--resume", tmp_path)
    assert proc.returncode == 2 and "$.digest" in proc.stderr, proc.stderr
    (tmp_path / "checkpoint.json").write_text(json.dumps(data)[:500])
    proc = cli("evolve", "--resume", tmp_path)
    assert proc.returncode == 2 and "checkpoint.json: " in proc.stderr, proc.stderr
    assert len(proc.stderr.splitlines()) == 1 and "Traceback" not in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_run_on_the_reference_resumes_with_its_chaos_tested_champions(tmp_path, cli):
    """A run on the reference engine stores chaos-only champion records (no cross-check):
    its checkpoint reads back, and the resumed run's history equals the uninterrupted one's."""
    tiny = ["quadruped", "--engine", "reference", "--population", "4", "--trial-time", "2"]
    tiny += ["--crosscheck-every", "1", "--workers", "1", "--quiet"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert cli("evolve", *tiny, "--generations", "3", "--out", whole).returncode == 0
    assert cli("evolve", *tiny, "--generations", "2", "--out", part).returncode == 0
    checks = json.loads((part / "checkpoint.json").read_text())["checks"]
    assert checks and all("chaos" in c and "reference_fitness" not in c for c in checks.values())
    proc = cli("evolve", "--resume", part, "--generations", "3", "--workers", "1", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert (part / "history.csv").read_text() == (whole / "history.csv").read_text()
