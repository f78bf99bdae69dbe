"""Engine-level physics on every engine to evolve with (the `engine` fixture: registry role
"evolve"); the contract every engine follows is tests/test_contract.py."""

from __future__ import annotations

import numpy as np
import pytest

import morpho
from morpho.engines import ENGINES
from morpho.genome import Parameters
from morpho.morphology import from_data
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_trial

G = 9.81


def anchored(
    link: str = "springs",
    k: float = 125.0,
    zeta: float = 0.5,
    m: float = 0.1,
    gravity: float = G,
    **extra,
) -> morpho.Morphology:
    """A mass hanging 0.5 m below a fixed anchor at (0, 2) m, floor off."""
    data = {
        "masses": [
            {"id": 1, "position": [0, 2.0], "mass": 1.0, "fixed": True},
            {"id": 2, "position": [0, 1.5], "mass": m},
        ],
        link: [{"a": 1, "b": 2, **extra.pop("link_extra", {})}],
        "spring_constant": k,
        "damping_ratio": zeta,
        "environment": {
            "gravity": [0, -gravity],
            "floor": {"enabled": False},
            "field": {"x_min": -5, "x_max": 5, "y_min": -50, "y_max": 10},
            "fitness": ["distance"],
        },
        **extra,
    }
    return from_data(data)


def settings(engine, trial_time, dt=1 / 60, **kw) -> TrialSettings:
    return TrialSettings(
        engine=engine, numerics=morpho.Numerics(dt=dt), trial_time=trial_time, record=True, **kw
    )


def test_quadruped_stands_on_its_four_feet(engine, quadruped):
    """k = 125, T = 6, A = 0.3 (Table 4) and the muscles still (R = 0): it stays up."""
    robot = morpho.apply_experiment(quadruped, 3)
    result = run_trial(robot, None, settings(engine, 20.0))
    assert result.blowup is None and not result.reached_goal
    final = result.trajectory[-1]
    radii = np.array([m.radius for m in robot.masses])
    feet, body = final[:4], final[4:]
    # Feet rest on the floor: Box2D lets a circle sink at most 0.01 m into the edge's skin.
    assert np.all(np.abs(feet[:, 1] - radii[:4]) < 0.01)
    # The body stays up: designed sag under 1.3 kg is ~6 mm (k = 125 N/m); allow 3 cm.
    start = np.array([m.position for m in robot.masses])
    assert np.all(np.abs(body[:, 1] - start[4:, 1]) < 0.03)
    # ... and it does not creep (stood still for 20 s): COM moved < 1 mm.
    assert abs(result.final_com[0] - result.start_com[0]) < 1e-3
    # At rest at the end: positions over the last second vary by < 0.1 mm.
    assert np.ptp(result.trajectory[-10:, :, 1], axis=0).max() < 1e-4


@pytest.mark.parametrize("k", [10.0, 125.0])
def test_hanging_mass_settles_at_hookean_extension(engine, k):
    """Static equilibrium of eq. 1 under gravity: extension m g / k."""
    result = run_trial(anchored(k=k), None, settings(engine, 20.0))
    extension = (2.0 - result.trajectory[-1, 1, 1]) - 0.5
    # Measured: |rel. error| <= 1.2e-5 (Box2D 2.3): float32 positions near y = 2 m resolve
    # 2.4e-7 m, i.e. 3e-5 of the 7.8 mm extension at k = 125. Tolerance 1e-4.
    assert extension == pytest.approx(0.1 * G / k, rel=1e-4)


def test_muscle_length_follows_eq_3(engine):
    """A stiff muscle (omega = 35 rad/s) driven slowly (T = 6 s) tracks L(t) quasi-statically."""
    robot = anchored(
        "muscles",
        k=125.0,
        zeta=0.1,
        gravity=0.0,
        link_extra={"phase": 0.0, "amplitude": 1.0},
        oscillator={"amplitude": 0.3, "period": 6.0},
    )
    result = run_trial(robot, None, settings(engine, 12.0, sample_interval=1 / 60))
    length = 2.0 - result.trajectory[:, 1, 1]
    L = 0.5 * (1 + 0.3 * np.sin(2 * np.pi * result.times / 6.0))
    settled = result.times > 2.0
    # The continuous model lags by 2 zeta Omega/omega = 0.6 % of the amplitude; Box2D's
    # numerical damping adds to it. Measured max error 1.5 % of the 0.15 m amplitude at 1/60 s.
    assert np.max(np.abs(length - L)[settled]) < 0.03 * 0.15


def test_k_zero_means_no_spring_force(engine):
    """k = 0: the mass falls freely instead of hanging from a rigid rod."""
    result = run_trial(anchored(k=0.0), None, settings(engine, 0.5))
    drop = 1.5 - result.trajectory[-1, 1, 1]
    # Free fall over 0.5 s: g t^2 / 2 = 1.226 m; symplectic Euler adds g h t / 2 = 0.04 m.
    assert drop == pytest.approx(0.5 * G * 0.25, rel=0.05)


@pytest.mark.parametrize("k", [1e-300, 1e-40])
def test_vanishing_k_means_no_force_not_a_rod(engine, k):
    """A k too small for float32 must not turn into Box2D's rigid rod (found by hypothesis)."""
    result = run_trial(anchored(k=k), None, settings(engine, 0.5))
    assert 1.5 - result.trajectory[-1, 1, 1] == pytest.approx(0.5 * G * 0.25, rel=0.05)


def test_tiny_period_is_aliased_and_finite(engine, quadruped):
    robot = morpho.apply_experiment(quadruped, 3)
    base = Parameters.of(robot)
    p = Parameters(base.phase, np.full(8, 0.5), 125.0, 1e-300, 0.3)
    with np.errstate(all="raise"):  # no overflow in eq. 3 either
        result = run_trial(robot, p, settings(engine, 1.0))
    assert result.aliased and result.blowup is None


def test_T_zero_and_zero_amplitude_are_plain_springs(engine, quadruped):
    robot = morpho.apply_experiment(quadruped, 3)
    base = Parameters.of(robot)
    moving = Parameters(base.phase + 1.0, np.full(8, 0.7), 125.0, 6.0, 0.3)
    off = Parameters(moving.phase, moving.amplitude, 125.0, 0.0, 0.3)
    still = Parameters(moving.phase, np.zeros(8), 125.0, 6.0, 0.3)
    assert len(build_scene(robot, off).active) == 0
    assert len(build_scene(robot, still).active) == 0
    a, b, c = (run_trial(robot, p, settings(engine, 5.0)) for p in (off, still, moving))
    np.testing.assert_array_equal(a.trajectory, b.trajectory)  # both: no per-step update at all
    assert np.abs(c.trajectory - a.trajectory).max() > 0.01  # and the driven one does move


def test_aliasing_is_flagged(engine, quadruped):
    robot = morpho.apply_experiment(quadruped, 3)
    base = Parameters.of(robot)
    dt = 1 / 60
    for T, aliased in [(1.9 * dt, True), (2.0 * dt, False), (6.0, False)]:
        p = Parameters(base.phase, np.full(8, 0.5), 125.0, T, 0.3)
        result = run_trial(robot, p, settings(engine, 1.0))
        assert result.aliased is aliased, T
        assert ("aliased" in result.flags) is aliased


@pytest.mark.parametrize(
    "case, reason",
    [
        ("fall_out", "left_field"),
        ("overstretch", "stretch"),
        ("overflow", "non_finite"),
    ],
)
def test_blowups_end_the_trial_with_a_flag(engine, case, reason):
    if case == "fall_out":  # nothing holds it (k = 0) and the field ends at y = -50 m
        robot = anchored(k=0.0)
        trial_time = 10.0
    elif case == "overstretch":  # 1 kg on k = 0.1 N/m: equilibrium 98 m below, > 10 x 0.5 m
        robot = anchored(k=0.1, m=1.0, zeta=0.0)
        trial_time = 10.0
    else:  # a spring 1e21 m long: its squared length overflows float32 -> NaN state (1e161 m
        # for a float64 engine, the compiled ones)
        half = 5e160 if ENGINES[engine].compiled else 5e20
        robot = from_data(
            {
                "masses": [
                    {"id": 1, "position": [-half, 0], "mass": 1.0},
                    {"id": 2, "position": [half, 0], "mass": 1.0},
                ],
                "springs": [{"a": 1, "b": 2}],
                "environment": {
                    "gravity": [0, 0],
                    "floor": {"enabled": False},
                    "field": {
                        "x_min": -2 * half,
                        "x_max": 2 * half,
                        "y_min": -2 * half,
                        "y_max": 2 * half,
                    },
                    "goal": {"x_min": 1.8 * half, "x_max": 2 * half, "y_min": -1, "y_max": 1},
                    "fitness": ["distance"],
                },
            }
        )
        trial_time = 1.0
    result = run_trial(robot, None, settings(engine, trial_time))
    assert result.blowup == reason
    assert result.blowup_time is not None and result.duration < trial_time
    assert f"blowup:{reason}" in result.flags
    terms = morpho.fitness.terms(result, ["distance", "altitude"])
    assert terms == {"distance": 0.0, "altitude": 0.0}


def test_same_input_same_trajectory(engine, quadruped):
    robot = morpho.apply_experiment(quadruped, 3)
    layout = morpho.GenomeLayout.of(robot)
    genome = np.random.default_rng(3).uniform(layout.low, layout.high)
    a = run_trial(robot, layout.decode(genome), settings(engine, 10.0))
    b = run_trial(robot, layout.decode(genome), settings(engine, 10.0))
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
