"""The periodic shortcut (`TrialSettings.periodic`, docs/physics.md "The periodic shortcut"):
a repeating gait shortened scores as the full trial, a trial that does not repeat is not
shortened and is bit-identical to the shortcut off, the record says so, and a robot's result
does not depend on its batch."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from morpho.bench import fitness as F
from morpho.errors import SettingsError
from morpho.fitness import score
from morpho.genome import GenomeLayout
from morpho.scene import build_scene
from morpho.trial import TrialResult, TrialSettings, run_batch

SETS = Path(__file__).parents[1] / "benchmarks/data/fitness/sets"
ENGINES = ("euler", "reference", "box2d3", "box2d")
#: Largest |shortcut - full| fitness error of the shortened genomes below on every engine: the
#: rule's 0.001 (measured: 3.0e-4 on box2d, at most 7e-5 on the others, genome 1;
#: benchmarks/results/periodic.csv has the error distribution over every set).
FITNESS_TOLERANCE = 1e-3


def _scenes(name: str, genomes: list[int]):
    gset = F.load_set(SETS / f"{name}.json")
    robot = gset.robot()
    layout = GenomeLayout.of(robot)
    return robot, [build_scene(robot, layout.decode(gset.genomes[i])) for i in genomes]


def _fitness(robot, results: list[TrialResult]) -> np.ndarray:
    terms = tuple(robot.environment.fitness)
    return np.array([score(r, terms)[0] for r in results])


@pytest.mark.parametrize("engine", ENGINES)
def test_a_repeating_gait_is_shortened_and_scores_as_the_full_trial(engine):
    # caterpillar-random genomes 0 (reaches the goal at 68 s, extrapolated from 16 s) and 1
    robot, scenes = _scenes("caterpillar-random", [0, 1])
    off = run_batch(scenes, 100.0, TrialSettings(engine=engine, periodic=False))
    on = run_batch(scenes, 100.0, TrialSettings(engine=engine, periodic=True))
    assert all(r.periodic_from is not None for r in on)
    assert np.abs(_fitness(robot, on) - _fitness(robot, off)).max() <= FITNESS_TOLERANCE
    first = on[0]
    assert first.reached_goal and off[0].reached_goal
    assert first.goal_time == pytest.approx(off[0].goal_time, abs=0.2)  # two samples
    # the record: when, the period and how many periods were extrapolated
    assert first.periodic_from is not None and first.goal_time is not None
    assert first.periodic_period is not None
    assert 0 < first.periodic_from < first.goal_time
    assert first.periodic_period == pytest.approx(scenes[0].T, abs=1e-12)
    expected = (first.duration - first.periodic_from) / first.periodic_period
    assert first.periodic_periods == pytest.approx(expected, abs=1.0)
    summary = first.summary()
    assert summary["periodic_from"] == first.periodic_from
    assert any(flag.startswith("periodic:") for flag in first.flags)
    assert off[0].periodic_from is None and off[0].summary()["periodic_from"] is None


@pytest.mark.parametrize("engine", ("euler", "box2d3"))
def test_a_trial_that_does_not_repeat_is_not_shortened_and_is_bit_identical(engine):
    robot, scenes = _scenes("quadruped-exp1-random", [0])
    off = run_batch(scenes, 100.0, TrialSettings(engine=engine, periodic=False))[0]
    on = run_batch(scenes, 100.0, TrialSettings(engine=engine, periodic=True))[0]
    assert on.periodic_from is None
    assert on.summary() == off.summary()


@pytest.mark.parametrize("engine", ("euler", "box2d3"))
def test_results_do_not_depend_on_the_batch(engine):
    robot, scenes = _scenes("caterpillar-random", [0, 1, 5, 2])
    settings = TrialSettings(engine=engine, periodic=True)
    batch = run_batch(scenes, 100.0, settings)
    alone = [run_batch([s], 100.0, settings)[0] for s in scenes]
    assert [r.summary() for r in batch] == [r.summary() for r in alone]
    assert sum(r.periodic_from is not None for r in batch) == 3  # genome 5 reaches the goal


def test_recorded_trials_are_never_shortened():
    robot, scenes = _scenes("caterpillar-random", [0])
    settings = TrialSettings(engine="euler", periodic=True, record=True)
    result = run_batch(scenes, 100.0, settings)[0]
    assert result.periodic_from is None and result.times is not None


def test_the_setting_is_recorded_and_validated():
    on = TrialSettings(engine="euler", periodic=True)
    assert on.to_json()["periodic"] is True
    assert TrialSettings.from_json(on.to_json()) == on
    # None is the engine's default, written resolved
    default = TrialSettings(engine="box2d3")
    assert default.to_json()["periodic"] is default.periodic_on
    # a record from before the shortcut ran its trials in full
    old = replace(on).to_json()
    del old["periodic"]
    assert TrialSettings.from_json(old).periodic is False
    with pytest.raises(SettingsError, match="TrialSettings.periodic"):
        TrialSettings(periodic="yes")  # type: ignore[arg-type]
