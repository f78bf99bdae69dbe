"""The pieces of `morpho.apps.explore` alone, without pyribs and without a run: the tables of a
hand-made state, and its checkpoint written, read and refused when edited."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from morpho import load
from morpho.apps.explore.checkpoint import from_json, read_checkpoint, to_json, write_checkpoint
from morpho.apps.explore.settings import ExploreSettings
from morpho.apps.explore.state import ExploreResult, ExploreState, IterationRecord
from morpho.apps.explore.tables import archive_rows, write_tables
from morpho.errors import CheckpointError
from morpho.evolution import genome_key
from morpho.genome import GenomeLayout
from morpho.trial import TrialSettings

SETTINGS = ExploreSettings(iterations=2, batch=2, cells=4, trial=TrialSettings(trial_time=5.0))


def hand_made() -> tuple[ExploreResult, ExploreState]:
    robot = load("quadruped")
    layout = GenomeLayout.of(robot)
    solutions = np.array([[0.25] * layout.size, [0.75] * layout.size])
    info = {
        genome_key(s): {
            "terms": {"distance": f, "altitude": 1.0},
            "class": "crawl",
            "descriptors": {},
        }
        for s, f in zip(solutions, (0.2, 0.4), strict=True)
    }
    record = IterationRecord(
        iteration=0, evaluations=4, elites=2, coverage=2 / 16, qd_score=0.6, best=0.4, mean=0.3,
        new=2, improved=0, blowups=1, elapsed=0.5,
    )  # fmt: skip
    state = ExploreState(
        history=(record,),
        index=np.array([1, 9]),
        solutions=solutions,
        fitness=np.array([0.2, 0.4]),
        measures=np.array([[0.3, 0.1], [0.6, 1.2]]),
        info=info,
    )
    result = ExploreResult(robot, layout, SETTINGS, state, 0.5, False)
    return result, state


def test_the_tables_of_a_state(tmp_path):
    result, _ = hand_made()
    rows = archive_rows(result)
    assert [(r["cell_0"], r["cell_1"]) for r in rows] == [(0, 1), (2, 1)]
    assert [r["fitness"] for r in rows] == [0.2, 0.4]
    assert math.isnan(rows[0]["reference_fitness"]) and rows[0]["gap_flagged"] == 0
    write_tables(result, tmp_path)
    with (tmp_path / "progress.csv").open() as f:
        progress = list(csv.DictReader(f))
    assert progress[0]["qd_score"] == "0.6" and "elapsed" not in progress[0]
    assert len(list(csv.DictReader((tmp_path / "archive.csv").open()))) == 2


def test_a_checkpoint_of_a_state_round_trips_and_refuses_an_edit(tmp_path):
    result, state = hand_made()
    write_checkpoint(tmp_path, state, result.morphology, SETTINGS)
    back, robot, settings = read_checkpoint(tmp_path)
    assert settings == SETTINGS and robot == result.morphology
    assert back.history == state.history and np.array_equal(back.solutions, state.solutions)
    data = to_json(state, result.morphology, SETTINGS)
    data["state"]["fitness"][0] = 0.3
    with pytest.raises(CheckpointError, match=r"\$\.digest"):
        from_json(json.loads(json.dumps(data)), "checkpoint.json")
