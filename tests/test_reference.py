"""The reference engine on its own: conservation laws, contact rules, batching, the protocol."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import morpho
from morpho.engines import Numerics, ReferenceNumerics, get_engine
from morpho.engines.reference import RESTITUTION_THRESHOLD, ReferenceBatch
from morpho.genome import GenomeLayout
from morpho.morphology import from_data
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_trial

G = 9.81

#: The step these tests were measured at (the engines' default was 1/60 s then).
N60 = Numerics(dt=1 / 60)


def one_mass(y: float, gravity=(0.0, -G), mu: float = 0.5, e: float = 0.0) -> morpho.Morphology:
    return from_data(
        {
            "masses": [{"id": 1, "position": [0.0, y], "mass": 1.0, "radius": 0.05}],
            "environment": {
                "gravity": list(gravity),
                "floor": {"enabled": True, "friction": mu, "restitution": e},
                "goal": {"x_min": 4, "x_max": 5, "y_min": -1, "y_max": 10},
                "fitness": ["distance"],
            },
        }
    )


class One:
    """One scene on the reference engine (a batch of one), read back as (n_masses, 2)."""

    def __init__(self, scene, numerics=N60, velocities=None):
        v = None if velocities is None else np.asarray(velocities, dtype=float)[None]
        self.batch = get_engine("reference").build([scene], numerics, v)

    def advance(self, n_steps, rest_lengths=None):
        self.batch.advance(n_steps, rest_lengths)

    def positions(self):
        return self.batch.positions()[0]

    def velocities(self):
        return self.batch.velocities()[0]


def exp3() -> morpho.Morphology:
    return morpho.apply_experiment(morpho.load("quadruped"), 3)


def random_scenes(n: int, seed: int = 0):
    robot = exp3()
    layout = GenomeLayout.of(robot)
    genomes = np.random.default_rng(seed).uniform(layout.low, layout.high, (n, layout.size))
    return [build_scene(robot, layout.decode(g)) for g in genomes]


def test_is_registered_and_runs_a_trial():
    assert get_engine("reference").name == "reference"
    result = run_trial(
        exp3(),
        None,
        TrialSettings(engine="reference", trial_time=1.0, numerics=N60),
    )
    assert result.blowup is None and result.steps == 60


def test_batch_equals_single_runs():
    """The batch path and one-scene worlds compute the same thing (to float64 rounding:
    batched matrix products may sum in another order; measured max difference 0)."""
    scenes = random_scenes(3)
    batch = ReferenceBatch(scenes, N60)
    batch.advance(60)
    for b, scene in enumerate(scenes):
        single = One(scene, N60)
        single.advance(60)
        np.testing.assert_allclose(batch.positions()[b], single.positions(), rtol=0, atol=1e-12)


def test_zero_order_hold_rows_are_ignored():
    """eq. 3 is evaluated at the stage times; the rows a stepping engine needs change nothing."""
    scene = random_scenes(1, seed=2)[0]
    a, b = One(scene, N60), One(scene, N60)
    a.advance(30)
    b.advance(30, np.full((30, len(scene.active)), 9.0))
    np.testing.assert_array_equal(a.positions(), b.positions())


def test_undamped_free_quadruped_conserves_momentum_and_energy():
    """Zero gravity, no floor, zeta 0, muscles still, started deformed and moving: momentum is
    conserved to rounding; energy loses O(h^5) over the 10 s (RK4's amplitude error
    (omega h)^6 / 144 per step; highest mode omega = 72.7 rad/s). Measured relative energy
    change -3.97e-4 at h = 1/480 s, -1.24e-5 at 1/960 s (32x smaller); tolerance 6e-4, and
    require at least 25x."""
    data = exp3().model_dump()
    data["environment"]["floor"]["enabled"] = False
    data["environment"]["gravity"] = [0.0, 0.0]
    data["damping_ratio"] = 0.0
    scene = build_scene(from_data(data))
    pos = scene.positions.copy()
    pos[0] += (0.03, 0.02)
    pos[6] += (-0.02, 0.01)
    scene = dataclasses.replace(scene, positions=pos)
    m = scene.masses

    def energy(world: One) -> float:
        x, v = world.positions(), world.velocities()
        lengths = np.linalg.norm(x[scene.edges[:, 1]] - x[scene.edges[:, 0]], axis=1)
        spring = 0.5 * scene.stiffness * ((lengths - scene.rest_lengths) ** 2).sum()
        return float(0.5 * (m * (v**2).sum(1)).sum() + spring)

    drifts = []
    for h in (1 / 480, 1 / 960):
        world = One(scene, ReferenceNumerics(dt=1 / 60, max_step=h), np.full((10, 2), 0.1))
        e0, p0 = energy(world), m @ world.velocities()
        world.advance(600)
        drifts.append(abs(energy(world) - e0) / e0)
        np.testing.assert_allclose(m @ world.velocities(), p0, rtol=0, atol=1e-13)
    assert drifts[0] < 6e-4 and drifts[1] < drifts[0] / 25, drifts


def test_fixed_masses_never_move():
    data = exp3().model_dump()
    data["masses"][4]["fixed"] = True
    scene = build_scene(from_data(data), GenomeLayout.of(exp3()).decode(np.full(16, 0.5)))
    world = One(scene, N60)
    world.advance(120)
    np.testing.assert_array_equal(world.positions()[4], scene.positions[4])
    np.testing.assert_array_equal(world.velocities()[4], 0.0)


@pytest.mark.parametrize("gx, slides", [(3.0, False), (6.0, True)])
def test_static_friction_holds_until_the_cone_is_exceeded(gx, slides):
    """Gravity tilted by gx: below mu g (4.905 m/s^2) the mass sticks exactly; above it slides
    with a = gx - mu g from rest: x = a t^2 / 2 (exact to rounding, measured 1e-16 m)."""
    world = One(
        build_scene(one_mass(0.05, gravity=(gx, -G))),
        N60,
    )
    world.advance(60)
    x = world.positions()[0]
    expected = 0.5 * (gx - 0.5 * G) * 1.0**2 if slides else 0.0
    assert x[0] == pytest.approx(expected, abs=1e-12)
    assert x[1] == 0.05


def test_restitution_applies_above_the_threshold_only():
    """Dropped from 1 m above contact (impact 4.43 m/s > 1 m/s) with e = 0.5: bounces to
    e^2 x 1 m = 0.25 m. The impact time is interpolated within a 1/480 s step: measured apex
    0.2497 m; tolerance 2 mm. Dropped from 0.03 m (0.77 m/s): no bounce at all."""
    world = One(build_scene(one_mass(1.05, e=0.5)), N60)
    apex, t_hit = 0.0, np.sqrt(2.0 / G)
    world.advance(round(t_hit * 60) + 3)  # just after the impact
    for _ in range(60):
        world.advance(1)
        apex = max(apex, world.positions()[0, 1] - 0.05)
    assert apex == pytest.approx(0.25, abs=2e-3)
    assert np.sqrt(2 * G * 0.03) < RESTITUTION_THRESHOLD
    low = One(build_scene(one_mass(0.08, e=0.5)), N60)
    low.advance(60)
    assert low.positions()[0, 1] == 0.05 and low.velocities()[0, 1] == 0.0


def test_internal_step_setting_is_checked():
    with pytest.raises(ValueError, match="max_step"):
        ReferenceNumerics(dt=1 / 60, max_step=0.0)
    world = One(random_scenes(1)[0], ReferenceNumerics(dt=1 / 60, max_step=1 / 200)).batch
    assert world.n_sub == 4 and world.h == pytest.approx(1 / 240)
