"""The engine contract (morpho/engines/base.py), checked on every registered engine.

A new engine passes this file, unchanged, once it is one module and one registry line.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from typer.testing import CliRunner

import morpho
from morpho import engines
from morpho.analytic import cases, run_case
from morpho.cli import app
from morpho.engines import ENGINES, Numerics, Registration, get_engine
from morpho.errors import EngineUnavailable, SettingsError
from morpho.genome import GenomeLayout
from morpho.morphology import from_data
from morpho.scene import build_scene, muscle_table
from morpho.trial import TrialSettings, run_batch, run_scene

#: Engines compute in float32 (Box2D) or float64: values read back match float64 inputs to
#: float32's relative rounding (6e-8) on positions of about 1 m; 1e-6 m leaves a margin of 15.
F32 = 1e-6


def driven(seed: int = 0, floor: bool = True, experiment: int = 3):
    """Quadruped of `experiment` (3: k fixed; 1: k a gene) with a random genome from the whole
    gene box."""
    robot = morpho.apply_experiment(morpho.load("quadruped"), experiment)
    if not floor:
        data = robot.model_dump()
        data["environment"]["floor"]["enabled"] = False
        data["environment"]["gravity"] = [0.0, 0.0]
        robot = from_data(data)
    layout = GenomeLayout.of(robot)
    genome = np.random.default_rng(seed).uniform(layout.low, layout.high)
    return build_scene(robot, layout.decode(genome))


def test_registered_with_name_version_order_and_knobs(any_engine):
    engine = get_engine(any_engine)
    assert engine.name == any_engine
    assert isinstance(engine.version, str) and engine.version
    assert engine.order in (1, 2, 4)
    knobs = engine.knobs(1 / 60)
    assert knobs and all(isinstance(n, Numerics) and n.dt == 1 / 60 for n in knobs.values())


def test_build_gives_float64_arrays_of_batch_shape(any_engine):
    scenes = [driven(0), driven(1)]
    world = get_engine(any_engine).build(scenes, Numerics())
    assert world.n_robots == 2
    pos, vel = world.positions(), world.velocities()
    assert pos.shape == vel.shape == (2, scenes[0].n_masses, 2)
    assert pos.dtype == vel.dtype == np.float64
    for b, scene in enumerate(scenes):
        np.testing.assert_allclose(pos[b], scene.positions, rtol=0, atol=F32)
    assert not vel.any()  # at rest unless told otherwise
    world.advance(12, muscle_table(scenes, Numerics().dt, 12))
    assert world.positions().shape == (2, scenes[0].n_masses, 2)


def test_start_velocities(any_engine):
    """One free mass, no gravity, no floor: x(t) = x0 + v t, exactly for every integrator
    (no force acts), to float32 rounding of a 1 m position."""
    robot = from_data(
        {
            "masses": [{"id": 1, "position": [0.0, 1.0], "mass": 0.5}],
            "environment": {
                "gravity": [0, 0],
                "floor": {"enabled": False},
                "fitness": ["distance"],
            },
        }
    )
    v = np.array([[[0.3, -0.2]]])
    world = get_engine(any_engine).build([build_scene(robot)], Numerics(dt=1 / 60), v)
    np.testing.assert_allclose(world.velocities(), v, rtol=0, atol=F32)
    world.advance(60)
    np.testing.assert_allclose(world.positions()[0, 0], [0.3, 0.8], rtol=0, atol=F32)


def test_advance_is_set_rest_lengths_then_a_bare_step(any_engine):
    """`advance(n, table)` is exactly n times `set_rest_lengths(row)` then `step()`."""
    scene, numerics, n = driven(3), Numerics(), 90
    table = muscle_table([scene], numerics.dt, n)
    a = get_engine(any_engine).build([scene], numerics)
    b = get_engine(any_engine).build([scene], numerics)
    a.advance(n, table)
    for row in table:
        b.set_rest_lengths(row)
        b.step()
    np.testing.assert_array_equal(a.positions(), b.positions())
    np.testing.assert_array_equal(a.velocities(), b.velocities())


def test_a_closed_form_case_converges_at_the_engines_order(any_engine):
    """The damped mass on a spring (morpho.analytic, smooth: no contact) with the engine's first
    knob: halving the step divides the error by 2^order. Measured ratios at 1/120 -> 1/240 s:
    box2d 1.99, box2d3 1.94, pymunk 2.01 (order 1), reference 16.03 (order 4); accept 2^order
    within 15 %. And the error itself is below 3 (omega h)^order (omega h = 0.026 at 1/120 s;
    measured 0.24, 2.3, 0.33 and 0.02 times (omega h)^order)."""
    engine = get_engine(any_engine)
    case = {c.name: c for c in cases()}["damped_spring"]

    def error(dt: float) -> float:
        numerics = next(iter(engine.knobs(dt).values()))
        return run_case(case, any_engine, numerics).error

    e1, e2 = error(1 / 120), error(1 / 240)
    assert e1 / e2 == pytest.approx(2.0**engine.order, rel=0.15), (e1, e2)
    omega_h = math.sqrt(5.0 / 0.5) / 120  # k = 5 N/m on m_eff = 0.5 kg
    assert e1 < 3 * omega_h**engine.order


@pytest.mark.parametrize("floor", [True, False])
def test_a_batch_of_two_equals_each_robot_alone(any_engine, floor):
    """Measured on every engine (2 to 100 robots per world, experiments 1-3, 10-30 s): a robot's
    trajectory in a batch is bit-identical to the same robot alone in its own world."""
    scenes = [driven(4, floor), driven(5, floor)]
    scenes += [driven(4, floor, experiment=1), driven(5, floor, experiment=1)]  # k differs
    assert scenes[2].stiffness != scenes[3].stiffness
    settings = TrialSettings(engine=any_engine, record=True)
    batch = run_batch(scenes[:2], 5.0, settings) + run_batch(scenes[2:], 5.0, settings)
    for scene, together in zip(scenes, batch, strict=True):
        alone = run_scene(scene, 5.0, settings)
        assert together.summary() == alone.summary()
        np.testing.assert_array_equal(together.trajectory, alone.trajectory)


def test_robots_of_a_batch_do_not_collide(any_engine):
    """Two copies of one robot in the same place, standing still: if they collided they would
    push each other apart; they stay on top of each other, on the floor."""
    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)  # R = 0: muscles still
    scene = build_scene(robot)
    world = get_engine(any_engine).build([scene, scene], Numerics())
    world.advance(240)
    pos = world.positions()
    np.testing.assert_array_equal(pos[0], pos[1])
    assert np.abs(pos[0] - scene.positions).max() < 0.05  # standing, not thrown


def test_a_batch_needs_one_morphology(any_engine):
    """A caller's mistake is a SettingsError from the engine and from the trial loop, never a
    blow-up flag."""
    other = build_scene(morpho.load("caterpillar"))
    with pytest.raises(SettingsError, match="scenes\\[1\\]"):
        get_engine(any_engine).build([driven(0), other], Numerics())
    with pytest.raises(SettingsError, match="velocities has shape"):
        get_engine(any_engine).build([driven(0)], Numerics(), np.zeros((2, 3, 2)))
    with pytest.raises(SettingsError, match="scenes\\[1\\]"):
        run_batch([driven(0), other], 1.0, TrialSettings(engine=any_engine))


# A missing binding ----------------------------------------------------------------------------
@pytest.fixture
def ghost(monkeypatch) -> str:
    """An engine registered with a module whose binding is not installed (a real failing
    import: the module does not exist)."""
    monkeypatch.setitem(
        ENGINES,
        "ghost",
        Registration("ghost_binding_for_tests", "pip install ghost-binding", Numerics),
    )
    return "ghost"


def test_a_missing_binding_is_engine_unavailable_with_the_install_command(ghost):
    assert not engines.available(ghost)
    with pytest.raises(EngineUnavailable, match="pip install ghost-binding"):
        get_engine(ghost)
    with pytest.raises(EngineUnavailable, match="pip install ghost-binding"):
        morpho.run_trial(morpho.load("quadruped"), None, TrialSettings(engine=ghost))


def test_the_cli_says_how_to_install_a_missing_engine(monkeypatch):
    # --engine is a choice among the engines registered at import, so the ghost binding takes
    # the place of a registered one.
    monkeypatch.setitem(
        ENGINES,
        "pymunk",
        Registration("ghost_binding_for_tests", "pip install ghost-binding", Numerics),
    )
    result = CliRunner().invoke(app, ["simulate", "quadruped", "--engine", "pymunk"])
    assert result.exit_code == 2, result.output
    assert "pip install ghost-binding" in result.stderr
    assert "engine_error" not in result.output and "Traceback" not in result.output
