"""The checkpoint format: a checkpoint written by morpho 0.1 still loads and resumes, and one
written before a settings field existed loads with the field's default."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from morpho.checkpoint import CHECKPOINT, fingerprint, from_json, read_checkpoint
from morpho.engines import Numerics
from morpho.errors import CheckpointError
from morpho.evolution import evolve
from morpho.report import history_csv

V01 = Path(__file__).parent / "data" / "checkpoint_v0.1"  # written by morpho 0.1: see its README.md


def cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "morpho", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )


def stored() -> dict:
    return json.loads((V01 / CHECKPOINT).read_text())


def test_a_v01_checkpoint_loads():
    state, robot, settings = read_checkpoint(V01)
    assert state.generations_done == 2 and robot.name == "quadruped"
    assert (settings.seed, settings.ga.population, settings.trial.trial_time) == (3, 6, 5.0)
    assert settings.trial.engine == "box2d3" and settings.crosscheck_every == 1
    assert len(state.checks) >= 1  # the champions' cross-checks came along
    # Made before the cross-check of every individual: it resumes as it was run.
    assert (settings.crosscheck, settings.crosscheck_step) == ("champions", 1 / 120)


@pytest.mark.slow
def test_a_v01_checkpoint_resumes_to_the_uninterrupted_history(tmp_path):
    """Resumed to 3 generations it gives the history of an uninterrupted run of this morpho
    with the same settings (but for rounding)."""
    resumed = tmp_path / "resumed"
    shutil.copytree(V01, resumed)
    proc = cli("evolve", "--resume", resumed, "--generations", "3", "--workers", "1", "--quiet")
    assert proc.returncode == 0, proc.stderr
    # The uninterrupted run with the checkpoint's own settings (v0.1 checked the champions only,
    # at 1/120 s: options this morpho's CLI no longer defaults to).
    _, robot, settings = read_checkpoint(V01)
    whole = evolve(robot, dataclasses.replace(settings, generations=3, workers=1))
    ours = list(csv.DictReader(io.StringIO((resumed / "history.csv").read_text())))
    theirs = list(csv.DictReader(io.StringIO(history_csv(whole))))
    assert len(ours) == len(theirs) == 3 and ours[0].keys() == theirs[0].keys()
    # The rows of generations 0 and 1 are v0.1's. Its champions' cross-checks were computed by
    # v0.1's numpy reference, whose BLAS product sums a mass's edge forces in another order than
    # today's compiled kernel (measured: 1e-16 in rms_gap), and today's box2d3 trials differ from
    # v0.1's by a few ulp in some fitness values (generation 0's mean and median by 1e-17; so on
    # main at 3bfd799 too): numbers agree to rounding, everything else byte for byte.
    for a, b in zip(ours, theirs, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            try:
                x, y = float(a[k]), float(b[k])
            except ValueError:
                assert a[k] == b[k], k
            else:
                assert x == pytest.approx(y, rel=1e-12, abs=1e-15, nan_ok=True), k


def test_a_checkpoint_from_before_a_settings_field_loads_with_its_default():
    """An older morpho had no `reference_max_step`: its checkpoint lacks the field, and its
    fingerprint covers the settings without it."""
    data = stored()
    del data["settings"]["trial"]["numerics"]["reference_max_step"]
    data["fingerprint"] = fingerprint(data["morphology"], data["settings"])
    _, _, settings = from_json(data)
    assert settings.trial.numerics.reference_max_step == Numerics().reference_max_step


def test_a_field_this_morpho_does_not_know_is_refused():
    data = stored()
    data["settings"]["trial"]["numerics"]["warp_factor"] = 9
    data["fingerprint"] = fingerprint(data["morphology"], data["settings"])
    with pytest.raises(CheckpointError, match="warp_factor"):
        from_json(data)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d["settings"].update(seed=4), "fingerprint"),
        (lambda d: d["morphology"].update(damping_ratio=0.2), "fingerprint"),
        (lambda d: d.update(format="morpho-checkpoint-0"), "not a morpho checkpoint"),
        (lambda d: d.pop("population"), r"\$.population: Field required"),
    ],
)
def test_tampered_or_corrupt_checkpoints_are_refused(change, message):
    data = stored()
    change(data)
    with pytest.raises(CheckpointError, match=message):
        from_json(data)


def test_the_fingerprint_is_of_the_stored_objects():
    data = stored()
    assert fingerprint(data["morphology"], data["settings"]) == data["fingerprint"]
    assert Path(V01 / CHECKPOINT).stat().st_size > 0
