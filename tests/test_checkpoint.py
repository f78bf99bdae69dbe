"""The checkpoint format: a checkpoint written by morpho 0.1 still loads and resumes, and one
written before a settings field existed loads with the field's default."""

from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path

import pytest

from morpho.checkpoint import CHECKPOINT, fingerprint, from_json, read_checkpoint
from morpho.engines import Box2D3Numerics
from morpho.errors import CheckpointError

V01 = Path(__file__).parent / "data" / "checkpoint_v0.1"  # written by morpho 0.1: see its README.md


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
def test_a_v01_checkpoint_resumes_keeping_its_history(tmp_path, cli):
    """Resumed to 3 generations it keeps v0.1's two generations as stored and adds the third.
    (It used to equal an uninterrupted run of this morpho byte for byte; since the Box2D
    mappings changed (issue 11: damping compensation, motor-driven muscles) today's morpho
    scores the same genomes differently from generation 0 on, so the two runs part there: the
    comparison with an uninterrupted run of the checkpoint's own settings held until then.)"""
    resumed = tmp_path / "resumed"
    shutil.copytree(V01, resumed)
    stored = json.loads((V01 / "checkpoint.json").read_text())["history"]
    proc = cli("evolve", "--resume", resumed, "--generations", "3", "--workers", "1", "--quiet")
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader(io.StringIO((resumed / "history.csv").read_text())))
    assert [int(r["generation"]) for r in rows] == [0, 1, 2]
    for row, old in zip(rows, stored, strict=False):
        for key in ("best", "mean", "std", "median", "worst"):
            assert float(row[key]) == old[key]


def test_a_checkpoint_from_before_a_settings_field_loads_with_its_default():
    """An older morpho had no `reference_max_step`: its checkpoint lacks the field, and its
    fingerprint covers the settings without it (its engine never read it: it is dropped; the
    fields it read keep their values)."""
    data = stored()
    numerics = data["settings"]["trial"]["numerics"]
    del numerics["reference_max_step"]
    data["fingerprint"] = fingerprint(data["morphology"], data["settings"])
    _, _, settings = from_json(data)
    assert settings.trial.numerics == Box2D3Numerics(
        dt=numerics["dt"], substeps=numerics["substeps"]
    )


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
