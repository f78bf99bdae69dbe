"""Property-based stress tests: random valid morphologies and genomes inside the ranges never
break a trial, never give a non-finite fitness, and every blow-up is flagged; the GA survives a
population in which every individual blows up.

The property test draws new examples in development and the same ones in CI (the "ci" profile
of tests/conftest.py). What it found so far is kept as a test of its own below.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import morpho
from morpho import fitness
from morpho.bench.scenes import Config
from morpho.bench.stability import _energy, classify, monitor
from morpho.engines import Numerics, available_engines, get_engine
from morpho.errors import MorphologyError
from morpho.genome import Parameters
from morpho.morphology import from_data
from morpho.morphology import load as load_file
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_scene

FLOOR_SKIN_ROBOT = Path(__file__).parent / "data" / "valid" / "floor_skin.json"

#: Short trials keep the whole file well under a minute; blow-ups at these stiffnesses show
#: within a few hundred steps.
TRIAL_TIME = 3.0
TWO_PI = 2 * math.pi


@st.composite
def robots(draw) -> tuple[morpho.Morphology, Parameters]:
    """A valid morphology of 2-6 masses (0.05-1 kg) and a genome inside Table 2's box."""
    n = draw(st.integers(2, 6))
    coords = st.floats(-1.0, 1.0, allow_nan=False)
    masses = []
    for i in range(n):
        r = draw(st.floats(0.02, 0.08))
        masses.append(
            {
                "id": i + 1,
                "position": [draw(coords), r + draw(st.floats(0.0, 1.5))],
                "mass": draw(st.floats(0.05, 1.0)),
                "radius": r,
                "fixed": i == 0 and draw(st.booleans()) and n > 2,
            }
        )
    pairs = [(a, b) for a in range(1, n + 1) for b in range(a + 1, n + 1)]
    chosen = draw(st.lists(st.sampled_from(pairs), min_size=1, max_size=len(pairs), unique=True))
    n_muscles = draw(st.integers(0, len(chosen)))
    muscles = [{"a": a, "b": b, "phase": 0.0, "amplitude": 0.0} for a, b in chosen[:n_muscles]]
    data = {
        "masses": masses,
        "springs": [{"a": a, "b": b} for a, b in chosen[n_muscles:]],
        "muscles": muscles,
        "damping_ratio": draw(st.floats(0.0, 1.0)),
        "environment": {
            "gravity": [0.0, draw(st.sampled_from([0.0, -9.81]))],
            "drag": draw(st.sampled_from([0.0, 0.1])),
            # Restitution up to 0.5: near e = 1 Box2D 2.3 gains energy at every bounce (the
            # impact uses a velocity that already includes the step's gravity), a silent
            # growth that the trial only flags when the mass finally leaves the field.
            "floor": {
                "enabled": draw(st.booleans()),
                "friction": draw(st.floats(0.0, 1.0)),
                "restitution": draw(st.floats(0.0, 0.5)),
            },
            "field": {"x_min": -8, "x_max": 8, "y_min": -1, "y_max": 10},
            "goal": {"x_min": 3, "x_max": 8, "y_min": -1, "y_max": 10},
            "fitness": ["distance", "altitude"],
        },
    }
    try:
        robot = from_data(data)
    except MorphologyError:
        assume(False)
    m = len(muscles)
    floats01 = st.floats(0.0, 1.0)
    params = Parameters(
        phase=np.array(draw(st.lists(st.floats(0.0, TWO_PI), min_size=m, max_size=m))),
        amplitude=np.array(draw(st.lists(floats01, min_size=m, max_size=m))),
        # k = 0 or k >= 1e-3 N/m: on box2d a k so small that Box2D's float32 frequency rounds
        # to 0 makes a rigid rod (found here: k = 1.7e-307 injected energy without a flag).
        k=draw(st.one_of(st.just(0.0), st.floats(1e-3, 125.0))),
        T=draw(st.floats(0.0, 60.0)),
        A=draw(floats01),
    )
    return robot, params


@pytest.mark.slow
@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=robots(), engine=st.sampled_from(available_engines("evolve")))
def test_random_robots_never_raise_and_every_blowup_is_flagged(robot, engine) -> None:
    robot, params = robot
    scene = build_scene(robot, params)
    result = run_scene(scene, TRIAL_TIME, TrialSettings(engine=engine))
    value, _ = fitness.score(result, robot.environment.fitness)
    assert math.isfinite(value) and 0.0 <= value <= 1.0
    if result.blowup:
        assert value == 0.0
    # The monitor's independent checks (non-finite, field, stretch, energy) on the same run.
    verdict = monitor(scene, Config(engine, engine, Numerics()), TRIAL_TIME)
    assert classify(verdict, result.blowup) != "blown_up", verdict


def test_box2d23_floor_skin_no_longer_pushes() -> None:
    """Found by the property test (energy excess 1.0129 and 1.0018 > 1 on box2d, version 0.1):
    without gravity, masses resting at y = r sat inside the 0.01 m skin of Box2D 2.3's floor
    edge and its position correction pushed them out, stretching their springs (2.6 mJ once).
    The circles are now smaller by CONTACT_SKIN, so a mass at y = r sits at the slop the
    solver leaves alone: measured energy change at most 2e-13 J (rounding) over 3 s. The
    monitor still allows lifting the robot by the skin (n_edges k skin^2 / 2), harmlessly."""
    robot = load_file(FLOOR_SKIN_ROBOT)
    scene = build_scene(robot)
    world = get_engine("box2d").build([scene], Numerics())
    e0 = _energy(scene, world.positions()[0], world.velocities()[0], scene.rest_lengths)
    gains = []
    for _ in range(30):
        world.advance(12)
        pos, vel = world.positions()[0], world.velocities()[0]
        gains.append(_energy(scene, pos, vel, scene.rest_lengths) - e0)
    assert max(abs(g) for g in gains) < 1e-9
    moved = world.positions()[0] - scene.positions
    assert np.abs(moved).max() < 5e-6  # nothing pushes it (measured 1.0e-6 m: float32)
    result = run_scene(scene, TRIAL_TIME, TrialSettings(engine="box2d"))
    verdict = monitor(scene, Config("box2d", "box2d", Numerics()), TRIAL_TIME)
    assert classify(verdict, result.blowup) == "stable", verdict


def test_ga_survives_a_population_that_all_blows_up() -> None:
    """A robot without a floor whose field ends just below it: every trial leaves the field."""
    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    data = robot.model_dump()
    data["environment"]["floor"]["enabled"] = False
    data["environment"]["field"]["y_min"] = 0.0
    robot = from_data(data)
    settings_ = morpho.EvolutionSettings(
        generations=2,
        ga=morpho.GASettings(population=6),
        trial=morpho.TrialSettings(trial_time=2.0),
        seed=3,
    )
    run = morpho.evolve(robot, settings_)
    assert run.complete and len(run.history) == 2
    assert all(record.blowups == 6 and record.best == 0.0 for record in run.history)
    assert np.all(run.final_fitness == 0.0)
