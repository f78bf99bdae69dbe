"""Box2D 2.3 against the float64 reference engine, with tolerances measured on this machine.

Every tolerance is the measured value with a margin of about 1.5x, so a change of the Box2D
mapping (morpho/engines/box2d.py `soft_joint`, `CONTACT_SKIN`) or of the reference shows up
here. How the figures were measured is in docs/reference.md and docs/engines.md.
"""

from __future__ import annotations

import numpy as np
import pytest

import morpho
from morpho.analytic import cases, run_case
from morpho.engines import Numerics
from morpho.genome import GenomeLayout, Parameters
from morpho.morphology import from_data
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_scene

BY_NAME = {c.name: c for c in cases()}


def quadruped(kind: str) -> morpho.Morphology:
    """Experiment-3 quadruped without floor: in zero gravity, or hanging from mass 5 (fixed)."""
    data = morpho.apply_experiment(morpho.load("quadruped"), 3).model_dump()
    data["environment"]["floor"]["enabled"] = False
    if kind == "zero_g":
        data["environment"]["gravity"] = [0.0, 0.0]
    else:
        data["masses"][4]["fixed"] = True
    return from_data(data)


#: Muscles driven in a travelling wave: R = 0.3, phases 0, pi/4, ..., 7 pi/4 (A 0.3, T 6 s).
WAVE = Parameters(np.linspace(0, 2 * np.pi, 8, endpoint=False), np.full(8, 0.3), 125.0, 6.0, 0.3)


def trajectory(scene, engine: str, dt: float = 1 / 60, time: float = 10.0) -> np.ndarray:
    settings = TrialSettings(engine=engine, numerics=Numerics(dt=dt), record=True)
    result = run_scene(scene, time, settings)
    assert result.blowup is None
    return result.trajectory


def rms(a: np.ndarray, b: np.ndarray) -> float:
    """RMS over samples and masses of the position difference [m]."""
    return float(np.sqrt(((a - b) ** 2).sum(-1).mean()))


@pytest.fixture(scope="module")
def contact_free():
    out = {}
    for kind in ("zero_g", "hanging"):
        scene = build_scene(quadruped(kind), WAVE)
        out[kind] = scene, trajectory(scene, "reference")
    return out


# Measured RMS gap [m] over 10 s at dt = 1/60, 1/240, 1/960 s (reference at 1/480 s internal
# step, itself converged to 3e-8 m), with the compensation allowed below c' = 0:
#   zero_g:  0.0012, 0.00028, 0.000070   (0.0085 at 1/60 s clipped at c' >= 0; 0.0095, 0.0050,
#                                         0.0018 uncompensated)
#   hanging: 0.0099, 0.0023,  0.00056    (0.0211 clipped; 0.0258, 0.0104, 0.0033 uncompensated)
MEASURED = {"zero_g": (0.0012, 0.00028, 0.000070), "hanging": (0.0099, 0.0023, 0.00056)}


@pytest.mark.parametrize("kind", ["zero_g", "hanging"])
def test_contact_free_quadruped_converges_to_the_reference(contact_free, kind):
    scene, ref = contact_free[kind]
    gaps = [rms(trajectory(scene, "box2d", dt), ref) for dt in (1 / 60, 1 / 240, 1 / 960)]
    for gap, measured in zip(gaps, MEASURED[kind], strict=True):
        assert gap < 1.5 * measured, gaps
    # First order (the compensation is complete from 1/60 s on): 4x smaller step, measured
    # 4.0x (zero_g) and 4.1x (hanging) smaller gap; require at least 3x.
    assert gaps[2] < gaps[1] / 3, gaps


def test_box2d_is_first_order_on_the_driven_muscle():
    """Closed-form driven muscle: Box2D's error halves with the step (measured slope 0.996
    over 1/60 .. 1/480 s; error 1.35e-2 of the 0.34 m motion at 1/60 s)."""
    steps = [1 / 60, 1 / 120, 1 / 240, 1 / 480]
    errors = [run_case(BY_NAME["muscle"], "box2d", Numerics(dt=h)).error for h in steps]
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 0.9 < slope < 1.1, errors
    assert errors[0] < 0.02


def test_standing_quadruped_sits_at_its_radius():
    """Still muscles, 10 s: the reference's feet rest exactly at y = r and the body sags by
    k-statics. Box2D 2.3's circles are made smaller by CONTACT_SKIN (the edge's 0.01 m skin
    less the 0.005 m linear slop it lets a circle sink), so its feet rest at y = r too
    (measured 7e-10 m above; 5.000 mm above with circles of radius r, version 0.1) and the
    body's mean height agrees (measured to < 1e-5 m)."""
    scene = build_scene(morpho.apply_experiment(morpho.load("quadruped"), 3))
    ref, box = trajectory(scene, "reference")[-1], trajectory(scene, "box2d")[-1]
    np.testing.assert_array_equal(ref[:4, 1], scene.radii[:4])
    np.testing.assert_allclose(box[:4, 1] - ref[:4, 1], 0.0, atol=2e-5)
    assert box[4:, 1].mean() - ref[4:, 1].mean() == pytest.approx(0.0, abs=5e-5)


def test_sliding_block_stops_short_in_box2d():
    """Exact stopping distance 0.4077 m (mu 0.5, 2 m/s); the reference is exact to rounding.
    Box2D stops short, at first order: measured 16.5 mm at 1/60 s, 8.3 at 1/120, 4.2 at 1/240,
    2.1 at 1/480 s. Tolerance: 25 mm at 1/60 s."""
    case = BY_NAME["sliding_block"]
    assert run_case(case, "reference").error < 1e-12
    box = run_case(case, "box2d")
    shortfall = case.exact(box.times[-1:])[0, 0, 0] - box.positions[-1, 0, 0]
    assert 0 < shortfall < 0.025


def _gait(seed: int) -> Parameters:
    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    layout = GenomeLayout.of(robot)
    return robot, layout.decode(np.random.default_rng(seed).uniform(layout.low, layout.high))


def com_dx(traj: np.ndarray, weights: np.ndarray) -> float:
    """Centre-of-mass displacement along x [m] over a trajectory (weights: `Scene.weights`)."""
    return float((weights @ traj[-1])[0] - (weights @ traj[0])[0])


def test_gait_displacement_agrees_for_a_robust_gait():
    """Random experiment-3 genome (seed 1): centre-of-mass displacement over 10 s, reference
    0.4908 m; Box2D 0.4885 (1/60 s), 0.5032 (1/120), 0.5045 (1/240), 0.4914 (1/480). Tolerance
    0.03 m (measured worst 0.014 m)."""
    robot, params = _gait(1)
    scene = build_scene(robot, params)
    ref = com_dx(trajectory(scene, "reference"), scene.weights)
    box = com_dx(trajectory(scene, "box2d"), scene.weights)
    assert ref == pytest.approx(0.4908, abs=0.005)
    assert abs(box - ref) < 0.03


def test_the_seed0_step_artefact_is_gone():
    """Random experiment-3 genome (seed 0), reference 0.231 m in 10 s. With version 0.1's
    mapping (damping compensation clipped at c' >= 0, circles of radius r) Box2D walked 1.93 m
    at 1/60 s and 1.91 m at 1/120 s (0.165 m from 1/240 s on): the over-damped feet made a gait
    of the step size. With the compensation allowed below 0 it walks 0.204 m at 1/60 s, 0.204
    at 1/120, 0.201 at 1/240 (measured; the same ablated to c' >= 0: 2.08, 1.90, 0.201).
    Tolerance 0.05 m (measured 0.027 m)."""
    robot, params = _gait(0)
    scene = build_scene(robot, params)
    ref = com_dx(trajectory(scene, "reference"), scene.weights)
    assert ref == pytest.approx(0.231, abs=0.01)
    for dt in (1 / 60, 1 / 120):
        assert abs(com_dx(trajectory(scene, "box2d", dt), scene.weights) - ref) < 0.05
