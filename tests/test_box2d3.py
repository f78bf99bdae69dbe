"""Tests specific to the Box2D 3.1 engine (morpho.engines.box2d3): what it sets is what the engine
has, and the 3.1 behaviours morpho relies on (substeps, hertz 0, the batch API, the drag form).

The engine-neutral behaviour (standing, hanging, muscles, edge cases) is tested for every engine
in test_engine.py.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pyb2d3
import pytest

import morpho
from morpho.engines import Box2D3Numerics, get_engine
from morpho.engines.box2d3 import MOTOR_SPEED, compensable_share, soft_damping_ratio
from morpho.engines.numerics import fastest_mode
from morpho.errors import NumericalDampingWarning
from morpho.genome import Parameters
from morpho.morphology import from_data
from morpho.scene import Scene, build_scene, muscle_table

G = 9.81  # [m/s^2], the morphologies' default gravity
DT = 1.0 / 60.0
#: Box2D 3.1 computes in float32: relative rounding 6e-8, so values read back from the engine
#: match float64 inputs to this relative tolerance.
F32 = 1e-6
_FIELD = {"x_min": -1e4, "x_max": 1e4, "y_min": -1e4, "y_max": 1e4}


def _world(scene: Scene, substeps: int = 4):
    """One scene in a Box2D 3.1 world (a batch of one: positions() has shape (1, n, 2))."""
    return get_engine("box2d3").build([scene], Box2D3Numerics(dt=1 / 60, substeps=substeps))


def _hanging(k: float = 100.0, m: float = 1.0, drag: float = 0.0) -> Scene:
    """A mass m [kg] 1 m below a fixed anchor on a spring k [N/m]; gravity on, no floor."""
    return build_scene(
        from_data(
            {
                "masses": [
                    {"id": 1, "position": [0, 0], "mass": 1.0, "fixed": True},
                    {"id": 2, "position": [0, -1.0], "mass": m},
                ],
                "springs": [{"a": 1, "b": 2}],
                "spring_constant": k,
                "environment": {
                    "drag": drag,
                    "floor": {"enabled": False},
                    "field": _FIELD,
                    "fitness": ["distance"],
                },
            }
        )
    )


@pytest.fixture(scope="module")
def driven_scene(quadruped: morpho.Morphology) -> Scene:
    """The quadruped with every muscle driven (R = 0.5, phases spread over [0, 6] rad)."""
    params = dataclasses.replace(
        Parameters.of(quadruped), amplitude=np.full(8, 0.5), phase=np.linspace(0.0, 6.0, 8)
    )
    return build_scene(quadruped, params)


def test_registered() -> None:
    engine = get_engine("box2d3")
    assert engine.name == "box2d3"
    assert engine.version == "0.11.1"  # the pin in pyproject.toml


def test_bodies_and_shapes_read_back(driven_scene: Scene) -> None:
    world = _world(driven_scene)
    assert world.world.sleeping_enabled is False
    assert len(world.bodies) == driven_scene.n_masses
    for body, m, r in zip(world.bodies, driven_scene.masses, driven_scene.radii, strict=True):
        assert body.type == pyb2d3.BodyType.DYNAMIC
        assert body.mass == pytest.approx(m, rel=F32)
        assert body.fixed_rotation is True
        assert body.enabled_sleep is False
        h = DT / 4  # _world's substep
        assert body.linear_damping == pytest.approx(math.expm1(h * driven_scene.drag / m) / h)
        (shape,) = body.shapes
        assert shape.circle.radius == pytest.approx(r, rel=F32)
        assert shape.circle.center == pytest.approx((0.0, 0.0))
        assert shape.friction == pytest.approx(driven_scene.friction, rel=F32)
        assert shape.restitution == pytest.approx(driven_scene.restitution, rel=F32)
        # masses collide with the floor only, never with each other
        assert (shape.filter.category_bits, shape.filter.mask_bits) == (0x0002, 0x0001)


def test_joints_read_back(driven_scene: Scene) -> None:
    world = _world(driven_scene)
    s, k, h = driven_scene, driven_scene.stiffness, DT / 4
    assert len(world.joints) == len(s.edges)
    ids = [body.id for body in world.bodies]
    alpha = compensable_share(fastest_mode(s) * h)
    assert alpha == 1.0  # the quadruped's fastest mode is far inside the stable region
    driven = set((s.n_springs + s.active).tolist())
    assert len(driven) == 8
    shortest = s.rest_lengths.copy()
    shortest[s.n_springs :] *= 1.0 - s.muscle_R * s.A
    for e, (joint, (i, j), c, m_eff) in enumerate(
        zip(world.joints, s.edges, s.damping, s.effective_masses, strict=True)
    ):
        assert (joint.body_a.id, joint.body_b.id) == (ids[i], ids[j])
        assert tuple(joint.local_anchor_a) == (0.0, 0.0) == tuple(joint.local_anchor_b)
        # springs keep L0; a driven muscle its shortest rest length, its motor adds the rest
        assert joint.length == pytest.approx(shortest[e] if e in driven else s.rest_lengths[e])
        assert joint.spring_enabled is True
        assert joint.limit_enabled is False
        assert joint.motor_enabled is (e in driven)
        omega = math.sqrt(k / m_eff)
        assert joint.spring_hertz == pytest.approx(omega / (2 * math.pi), rel=F32)
        zeta = c / (2 * math.sqrt(k * m_eff))
        zeta_b, represented = soft_damping_ratio(zeta, omega, h, alpha)
        assert joint.spring_damping_ratio == pytest.approx(zeta_b, rel=F32)
        assert represented == pytest.approx(zeta, rel=1e-9)  # fully compensated here
        assert zeta_b < zeta  # numerical damping taken off
    assert zeta == pytest.approx(0.1)  # the quadruped file's damping ratio


@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.1, 0.3])
@pytest.mark.parametrize("x", [0.05, 0.19, 0.4])
def test_soft_damping_ratio_matches_the_exact_determinant(zeta: float, x: float) -> None:
    """The soft step's one-substep determinant (1 + s) / (1 + s + x^2)^2, s = 2 zeta_b x,
    equals the exact flow's e^(-2 zeta x) (docs/engines.md), where the bound allows it."""
    zeta_b, represented = soft_damping_ratio(zeta, x, 1.0)
    s = 2 * zeta_b * x
    assert (1 + s) / (1 + s + x * x) ** 2 == pytest.approx(math.exp(-2 * zeta * x), rel=1e-12)
    assert represented == pytest.approx(zeta, abs=1e-12)


@pytest.mark.parametrize("zeta", [0.0, 0.1])
@pytest.mark.parametrize("substeps", [1, 2, 4])
def test_a_damped_spring_decays_at_its_damping_ratio(zeta: float, substeps: int) -> None:
    """A mass on a spring to a fixed anchor, no gravity, released stretched: the amplitude of
    its peaks decays as e^(-zeta w t) at the file's damping ratio. Uncompensated, 3.1 decayed at
    zeta + w h_sub (measured 0.35, 0.18, 0.093 for zeta = 0 at w h_sub = 0.375, 0.19, 0.094).
    Tolerance: 0.01, measured 0.0002-0.004 (the fit over float32 peaks)."""
    k, m = 45.0**2 * 0.1, 0.1  # w = 45 rad/s, a quadruped foot
    data = {
        "masses": [
            {"id": 1, "position": [0, 0], "mass": 1.0, "fixed": True},
            {"id": 2, "position": [1.1, 0], "mass": m},
        ],
        "springs": [{"a": 1, "b": 2}],
        "spring_constant": k,
        "damping_ratio": zeta,
        "environment": {
            "gravity": [0, 0],
            "floor": {"enabled": False},
            "field": _FIELD,
            "fitness": ["distance"],
        },
    }
    scene = dataclasses.replace(build_scene(from_data(data)), rest_lengths=np.array([1.0]))
    world = get_engine("box2d3").build([scene], Box2D3Numerics(dt=1 / 120, substeps=substeps))
    x = []
    for _ in range(240):
        world.advance(1)
        x.append(world.positions()[0, 1, 0] - 1.0)
    x = np.array(x)
    peaks = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:])) + 1
    peaks = peaks[x[peaks] > 1e-3]
    rate = -np.polyfit(peaks / 120, np.log(x[peaks]), 1)[0]
    assert rate / 45.0 == pytest.approx(zeta, abs=0.01)


def test_an_unrepresentable_damping_warns(monkeypatch) -> None:
    """A stiff spring at a coarse step: the fastest mode bounds the compensation, the damping
    ratio cannot be represented, and the engine says so (NumericalDampingWarning)."""
    # The warning is given once per engine and step in a process: a fresh record of what was
    # warned, so that the test does not depend on what ran before it in this process.
    from morpho.engines import numerics

    monkeypatch.setattr(numerics, "_warned", set())
    with pytest.warns(NumericalDampingWarning, match="box2d3: at a .*substep"):
        get_engine("box2d3").build([_hanging(k=1e6, m=1.0)], Box2D3Numerics(dt=1 / 37, substeps=1))


def test_fixed_mass_is_static_and_m_eff_is_the_moving_mass() -> None:
    world = _world(_hanging(k=100.0, m=2.0))
    assert world.bodies[0].type == pyb2d3.BodyType.STATIC
    assert world.joints[0].spring_hertz == pytest.approx(math.sqrt(100.0 / 2.0) / (2 * math.pi))


def test_muscles_are_driven_through_the_motor(driven_scene: Scene) -> None:
    """Each step a driven muscle's motor force limit is k (L(t) - L_min), its length stays
    L_min and its motor pushes at the limit; the springs keep L0."""
    world = _world(driven_scene)
    s = driven_scene
    rows = muscle_table([s], DT, 7)
    muscles = [world.joints[s.n_springs + i] for i in s.active]
    shortest = s.rest_lengths[s.n_springs + s.active] * (1.0 - s.muscle_R[s.active] * s.A)
    for row in rows:
        world.advance(1, row[None])
        forces = [joint.max_motor_force for joint in muscles]
        assert forces == pytest.approx(s.stiffness * (row - shortest), rel=1e-5, abs=1e-6)
        assert [joint.length for joint in muscles] == pytest.approx(shortest, rel=F32)
        assert all(joint.motor_speed == MOTOR_SPEED for joint in muscles)
    springs = world.joints[: s.n_springs]
    assert [joint.length for joint in springs] == pytest.approx(s.rest_lengths[: s.n_springs])


def test_a_motor_driven_muscle_moves_as_its_rest_length_says() -> None:
    """A single driven muscle (mass on a fixed anchor) moves the same whether its rest length
    is set (the joint's length) or its motor adds k (L - L_min): for one joint the two give the
    same soft step but for when the new motor force acts within the step's first substep
    (docs/engines.md). Measured: apart by at most 1.6e-4 m over 2 s of a 0.3 m stroke."""
    data = {
        "masses": [
            {"id": 1, "position": [0, 0], "mass": 1.0, "fixed": True},
            {"id": 2, "position": [1.0, 0], "mass": 0.1},
        ],
        "muscles": [{"a": 1, "b": 2, "amplitude": 1.0}],
        "spring_constant": 125.0,
        "oscillator": {"amplitude": 0.3, "period": 1.0},
        "environment": {
            "gravity": [0, 0],
            "floor": {"enabled": False},
            "field": _FIELD,
            "fitness": ["distance"],
        },
    }
    scene = build_scene(from_data(data))
    rows = muscle_table([scene], DT, 120)
    by_motor, by_length = _world(scene), _world(scene)
    (joint,) = by_length.joints
    joint.motor_enabled = False
    path = []
    for row in rows:
        by_motor.advance(1, row[None])
        joint.length = float(row[0])
        by_length.step()
        path.append((by_motor.positions()[0, 1], by_length.positions()[0, 1]))
    motor, length = np.array(path).transpose(1, 0, 2)
    assert np.ptp(length[:, 0]) > 0.1  # the muscle moved the mass
    assert np.abs(motor - length).max() < 3e-4


@pytest.mark.parametrize("k", [0.0, 1e-300])
def test_k0_exerts_no_force(k: float) -> None:
    """k = 0 makes no joint at all; a k whose hertz rounds to 0 in float32 makes a joint with
    the spring enabled at hertz 0, which 3.1 reads as no force (a disabled spring would be a
    rigid rod and hold the mass). Either way the mass falls freely: with n substeps of
    h = dt/n, semi-implicit Euler gives y_N = y_0 - g h^2 N (N + 1) / 2 after N substeps."""
    world = _world(_hanging(k=k), substeps=4)
    if k == 0:
        assert world.joints == []
    else:
        assert world.joints[0].spring_enabled is True
        assert world.joints[0].spring_hertz == 0.0
    world.advance(60)
    n, h = 240, DT / 4
    assert world.positions()[0, 1, 1] == pytest.approx(-1.0 - G * h * h * n * (n + 1) / 2, rel=F32)


def test_batch_positions_equal_per_body_positions(driven_scene: Scene) -> None:
    world = _world(driven_scene)
    s = driven_scene
    rows = muscle_table([s], DT, 120)
    world.advance(120, rows)
    pos, vel = world.positions()[0], world.velocities()[0]
    assert pos.dtype == vel.dtype == np.float64
    assert pos.shape == vel.shape == (s.n_masses, 2)
    assert np.array_equal(pos, [tuple(body.position) for body in world.bodies])
    assert np.array_equal(vel, [tuple(body.linear_velocity) for body in world.bodies])
    assert np.abs(vel).max() > 0.01  # the muscles moved the body: the comparison is not trivial


@pytest.mark.parametrize("substeps", [1, 4])
def test_drag_decays_exactly_per_substep(substeps: int) -> None:
    """linear_damping = (e^(h c/m) - 1)/h makes 3.1's per-substep factor 1/(1 + h c/m) the
    exact e^(-h c/m): a falling mass with drag c then reaches v* = g h / (1 - e^(-h c/m))
    (from v <- v e^(-h c/m) + h g per substep h), g m / c + g h / 2 to second order."""
    m, c = 0.5, 2.0
    world = _world(_hanging(k=0.0, m=m, drag=c), substeps)
    world.advance(600)  # 10 s = 40 time constants m / c
    h = DT / substeps
    assert -world.velocities()[0, 1, 1] == pytest.approx(G * h / -math.expm1(-h * c / m), rel=1e-5)


def test_hanging_spring_converges_with_substeps() -> None:
    """Released at its rest length, an undamped hanging spring oscillates as
    y(t) = -1 - s (1 - cos w t), s = m g / k. With the soft step's numerical damping
    compensated the error over 2 s, relative to s, was measured 0.39, 0.11, 0.037, 0.014,
    0.0062 at 1, 2, 4, 8, 16 substeps (uncompensated: 0.56, 0.40, 0.25, 0.14 from 1 to 8): the
    ratio per doubling rises towards 1/2 (first order in h_sub; measured 0.28, 0.34, 0.39,
    0.43)."""
    k, m = 100.0, 1.0
    w0, s = math.sqrt(k / m), m * G / k
    t = np.arange(1, 121) * DT
    exact = -1.0 - s * (1.0 - np.cos(w0 * t))
    errors = []
    for substeps in (1, 2, 4, 8, 16):
        world = _world(_hanging(k=k, m=m), substeps)
        y = []
        for _ in t:
            world.advance(1)
            y.append(world.positions()[0, 1, 1])
        errors.append(np.abs(np.array(y) - exact).max())
    ratios = np.array(errors[1:]) / np.array(errors[:-1])
    assert (ratios < 0.5).all(), ratios
    assert ratios[-1] > 0.38  # towards 1/2, first order: not a higher-order scheme
    assert errors[2] < 0.05 * s  # 4 substeps: uncompensated 0.25
