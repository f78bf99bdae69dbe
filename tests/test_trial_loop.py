"""The trial loop (`morpho.trial.run_batch`): a batch sampled at once gives each robot exactly
the trial it has alone, also when some trials end before the others."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import morpho
from morpho.engines import Numerics, ReferenceNumerics
from morpho.genome import GenomeLayout
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_batch


def walkers(n: int) -> list:
    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    layout = GenomeLayout.of(robot)
    genomes = np.random.default_rng(7).uniform(layout.low, layout.high, (n, layout.size))
    return [build_scene(robot, layout.decode(g)) for g in genomes]


@pytest.mark.parametrize("engine", ["box2d3", "reference"])
def test_a_batch_whose_trials_end_at_different_times_equals_each_trial_alone(engine):
    """Robot 0 starts inside the goal (its trial ends at the first sample), robot 1 is thrown
    up at 15 m/s and leaves the field after about a second (a blow-up), the others run to the
    end: every summary and recording is the one the robot gets alone (bit for bit)."""
    scenes = walkers(5)
    goal = scenes[0].goal
    x, _ = scenes[0].weights @ scenes[0].positions
    shift = np.array([(goal.x_min + goal.x_max) / 2 - x, 0.0])
    scenes[0] = replace(scenes[0], positions=scenes[0].positions + shift)
    velocities = np.zeros((5, scenes[0].n_masses, 2))
    velocities[1, :, 1] = 15.0
    numerics = ReferenceNumerics(max_step=1 / 120) if engine == "reference" else Numerics()
    settings = TrialSettings(engine=engine, numerics=numerics, record=True)
    batch = run_batch(scenes, 3.0, settings, velocities)
    assert batch[0].goal_time is not None and batch[0].duration < 0.5
    assert batch[1].blowup == "left_field" and 0.5 < batch[1].duration < 2.0
    assert batch[2].duration == pytest.approx(3.0)
    for b, (scene, together) in enumerate(zip(scenes, batch, strict=True)):
        alone = run_batch([scene], 3.0, settings, velocities[b : b + 1])[0]
        assert together.summary() == alone.summary()
        np.testing.assert_array_equal(together.trajectory, alone.trajectory)
