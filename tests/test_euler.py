"""The compiled kernels' own parts: the trial monitor inside the kernel (`run_watched`), the
muscles' sine recurrence, the euler engine against the RK4 reference, and the first-use
compile line."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import morpho
from morpho.engines import EulerNumerics, ReferenceNumerics, get_engine
from morpho.engines import _reference_kernel as kernel
from morpho.genome import GenomeLayout
from morpho.scene import build_scene
from morpho.trial import TrialMonitor, TrialSettings, _BatchSampler, run_batch, sampled_steps


def walkers(n: int, seed: int = 7) -> list:
    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    layout = GenomeLayout.of(robot)
    genomes = np.random.default_rng(seed).uniform(layout.low, layout.high, (n, layout.size))
    return [build_scene(robot, layout.decode(g)) for g in genomes]


def python_loop(scenes, trial_time, settings, velocities):
    """The trial as the Python loop runs it (`sampled_steps` + the per-sample monitors)."""
    dt = settings.numerics.dt
    n_steps, every = round(trial_time / dt), round(settings.sample_interval / dt)
    world = get_engine(settings.engine).build(scenes, settings.numerics, velocities)
    monitors = [TrialMonitor(s, trial_time, settings) for s in scenes]
    sampler = _BatchSampler(monitors)
    for step in sampled_steps(world, scenes, dt, n_steps, every):
        if not sampler(step, world.positions()):
            break
    return [m.result() for m in monitors]


@pytest.mark.parametrize("engine", ["euler", "reference"])
def test_the_monitor_inside_the_kernel_gives_the_python_monitors_trial(engine):
    """Robot 0 starts inside the goal, robot 1 is thrown up and leaves the field, robot 2 (made
    soft) has a mass flung sideways and over-stretches its edges, the others walk:
    goal time, blow-up reason and time, steps, recordings are the Python monitor's exactly,
    the centres of mass to 1e-12 m (a sum in another order: measured equal or 1 ulp)."""
    scenes = walkers(5)
    goal = scenes[0].goal
    x, _ = scenes[0].weights @ scenes[0].positions
    scenes[0] = replace(
        scenes[0], positions=scenes[0].positions + [(goal.x_min + goal.x_max) / 2 - x, 0.0]
    )
    velocities = np.zeros((5, scenes[0].n_masses, 2))
    velocities[1, :, 1] = 15.0
    scenes[2] = replace(scenes[2], stiffness=1e-3)  # soft: a flung mass stretches its edges
    velocities[2, 0, 0] = 20.0
    numerics = (EulerNumerics if engine == "euler" else ReferenceNumerics)(max_step=1 / 240)
    settings = TrialSettings(engine=engine, numerics=numerics, record=True, stretch_limit=1.5)
    inside = run_batch(scenes, 3.0, settings, velocities)
    python = python_loop(scenes, 3.0, settings, velocities)
    assert inside[0].goal_time is not None
    assert inside[1].blowup == "left_field"
    assert inside[2].blowup == "stretch"
    assert inside[3].blowup is None and inside[3].duration == 3.0
    for a, b in zip(inside, python, strict=True):
        sa, sb = a.summary(), b.summary()
        for key in ("start_com", "final_com", "max_com_height", "min_goal_distance"):
            np.testing.assert_allclose(sa.pop(key), sb.pop(key), rtol=0, atol=1e-12)
        assert sa == sb
        np.testing.assert_array_equal(a.times, b.times)
        np.testing.assert_array_equal(a.trajectory, b.trajectory)


def test_the_sine_recurrence_stays_on_the_sine():
    """ANCHOR - 1 rotations of (sin, cos) by 2 pi h / T agree with sin and cos evaluated at
    the end to 1e-13 (measured 1.3e-14 at h = 1/480 s, T = 0.37 and 1.9 s, over 1023
    steps)."""
    T = np.array([0.37, 1.9])
    phi = np.array([[0.3, 2.0], [5.9, 1.0]])  # (n_muscles, B)
    h = 1 / 480
    wave = np.zeros((2, 2, 2))
    kernel.anchor(phi, T, 0.0, 0, 2, wave)
    turn = kernel.turn(T, h)
    for _ in range(kernel.ANCHOR - 1):
        kernel.rotate(turn, 0, 2, wave)
    exact = np.zeros_like(wave)
    kernel.anchor(phi, T, (kernel.ANCHOR - 1) * h, 0, 2, exact)
    assert np.abs(wave - exact).max() < 1e-13


def test_euler_converges_to_the_reference_on_walking_trials():
    """Five random walkers, 5 s on the floor: euler's centre of mass approaches the RK4
    reference's (h = 1/1920 s) as its step shrinks: measured median error 1.46 / 1.06 / 0.47 mm
    at h = 1/480 / 1/960 / 1/1920 s. Accept below 5 mm at 1/480 s and a smaller error at
    1/1920 s."""
    scenes = walkers(5, seed=11)
    truth = run_batch(
        scenes,
        5.0,
        TrialSettings(engine="reference", numerics=ReferenceNumerics(max_step=1 / 1920)),
    )

    def error(n: int) -> float:
        numerics = EulerNumerics(max_step=1 / 120 / n)
        got = run_batch(scenes, 5.0, TrialSettings(engine="euler", numerics=numerics))
        return float(
            np.median(
                [
                    np.hypot(*np.subtract(a.final_com, b.final_com))
                    for a, b in zip(got, truth, strict=True)
                ]
            )
        )

    coarse, fine = error(4), error(16)  # h = dt / n: 1/480 and 1/1920 s
    assert coarse < 0.005, coarse
    assert fine < coarse, (coarse, fine)
