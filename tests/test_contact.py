"""The floor contact is the same model in every engine (docs/physics.md, "The floor"): rigid in the
limit. Box2D 3.1's soft contact is tuned to the substep (`box2d3.contact_hertz`), so that its
stiffness grows as 1/h^2; with Box2D's own fixed 30 Hz the floor stays soft whatever the step and
converged fitnesses differ from the reference's (morpho/bench/contact_floors.py).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

import morpho
from morpho.engines import Box2D3Numerics, Numerics, get_engine
from morpho.engines.box2d3 import contact_hertz
from morpho.experiments import apply_experiment
from morpho.fitness import score
from morpho.genome import GenomeLayout
from morpho.morphology import from_data
from morpho.scene import Scene, build_scene
from morpho.trial import TrialMonitor, TrialSettings, sampled_steps, trial_steps

G = 9.81  # [m/s^2]
#: The floor cases of morpho/bench/contact_floors.py, as `morpho bench fitness` reads them.
FLOOR_CASES = Path(__file__).parents[1] / "benchmarks/data/fitness/sets"
FLOOR_SET = FLOOR_CASES / "quadruped-exp3-contact-floors.json"
#: Box2D 3.1's default contact tuning (b2DefaultWorldDef): hertz, damping ratio, push speed.
BOX2D_DEFAULT = (30.0, 10.0, 3.0)


def _resting_mass() -> Scene:
    """A 0.1 kg mass of radius 0.05 m resting on the floor (its centre at y = r)."""
    return build_scene(
        from_data(
            {
                "masses": [{"id": 1, "position": [0.0, 0.05], "mass": 0.1, "radius": 0.05}],
                "springs": [],
                "muscles": [],
                "spring_constant": 0.0,
                "environment": {"floor": {"enabled": True, "friction": 1.0, "restitution": 0.0}},
            }
        )
    )


@pytest.mark.parametrize("dt, substeps", [(1 / 120, 4), (1 / 120, 2), (1 / 240, 4)])
def test_box2d3_floor_stiffens_with_the_substep(dt: float, substeps: int) -> None:
    """A resting mass sinks g / omega_c^2, omega_c = 2 pi * 2 contact_hertz(h) = pi / (2 h) (the
    static floor is solved at twice the contact hertz): 1.7e-5 m at the default, a quarter of it
    at half the substep. Measured within 0.6 %; 2 % leaves room for float32 (positions near
    0.05 m round to 4e-9 m, 0.4 % of the smallest sink here). Box2D's own 30 Hz would sink
    6.9e-5 m at every step."""
    h = dt / substeps
    world = get_engine("box2d3").build([_resting_mass()], Box2D3Numerics(dt=dt, substeps=substeps))
    world.advance(round(1.0 / dt))  # 1 s: the contact has settled (time constant 2 zeta/omega_c)
    sink = 0.05 - float(world.positions()[0, 0, 1])
    omega_c = 2 * math.pi * 2 * contact_hertz(h)
    assert omega_c * h == pytest.approx(math.pi / 2)
    assert sink == pytest.approx(G / omega_c**2, rel=0.02)


def _floor_case(origin: str) -> tuple[morpho.Morphology, np.ndarray]:
    """The floor-case genome taken from `origin` ("set[index]") and its morphology."""
    data = json.loads(FLOOR_SET.read_text())
    robot = apply_experiment(morpho.load(data["morphology"]), data["experiment"])
    return robot, np.array(data["genomes"][data["source"]["from"].index(origin)], float)


def _fitness(
    robot: morpho.Morphology,
    genome: np.ndarray,
    engine: str,
    numerics: Numerics,
    tuning: tuple[float, float, float] | None = None,
) -> float:
    """The genome's fitness as `morpho evolve` scores it, on `engine`; `tuning` (Box2D 3.1's
    contact hertz, damping ratio, push speed) replaces morpho's contact tuning."""
    scene = build_scene(robot, GenomeLayout.of(robot).decode(genome))
    settings = TrialSettings(engine, numerics)
    world = get_engine(engine).build([scene], numerics)
    if tuning is not None:
        world.world.set_contact_tuning(*tuning)  # type: ignore[attr-defined]
    trial_time = settings.time_for(robot)
    monitor = TrialMonitor(scene, trial_time, settings)
    dt = numerics.dt
    every = round(settings.sample_interval / dt)
    for step in sampled_steps(world, [scene], dt, trial_steps(trial_time, dt), every):
        monitor.sample(step, world.positions()[0])
        if not monitor.running:
            break
    return score(monitor.result(), tuple(robot.environment.fitness))[0]


def test_a_floor_case_genome_agrees_with_the_reference_only_with_the_rigid_limit() -> None:
    """The floor case quadruped-exp3-random[35]: converged, box2d3 scored 0.413 with Box2D's
    30 Hz contact and the reference 0.4705 (h 1/1920 s; 0.4716 at 1/480 s). With the contact
    tuned to the substep box2d3 scores 0.456 / 0.466 / 0.469 / 0.470 at dt 1/120 ... 1/960 s: at
    the default the gap is 0.016, the step's own first-order error (0.014 to 1/960 s). The
    tolerance 0.03 is twice that; Box2D's default contact misses the reference by 0.058."""
    robot, genome = _floor_case("quadruped-exp3-random[35]")
    reference = _fitness(robot, genome, "reference", Numerics(dt=1 / 120))
    default = Box2D3Numerics(dt=1 / 120, substeps=4)
    tuned = _fitness(robot, genome, "box2d3", default)
    soft = _fitness(robot, genome, "box2d3", default, BOX2D_DEFAULT)
    assert reference == pytest.approx(0.4716, abs=1e-3)
    assert abs(tuned - reference) < 0.03
    assert abs(soft - reference) > 0.04


def test_the_floor_set_is_reported_alone_and_kept_out_of_the_pools() -> None:
    """`bench fitness` reports the floor cases as their own set; the pools ("all", "evolved")
    describe the genomes a run meets, so the hand-picked set stays out of them."""
    from morpho.bench import fitness as F
    from morpho.bench.scenes import Config

    floor = F.load_set(FLOOR_SET).head(1)
    assert floor.kind in F.PICKED_KINDS
    sets = [
        dataclasses.replace(floor, name="a-random", kind="random"),
        dataclasses.replace(floor, name="a-final", kind="final"),
        floor,
    ]
    steps = F.TRUTH_STEPS
    row = {"truth": 0.5, "truth_step": steps[-1], "chaotic": False, "coarse_only": False}
    for h in steps:
        row |= {f"fitness_h{round(1 / h)}": 0.5, f"cpu_s_h{round(1 / h)}": 0.1}
    config = Config("box2d3 4 sub @ 1/120", "box2d3", Numerics())
    gaps = {"a-random": 0.01, "a-final": 0.02, floor.name: 0.3}
    scored = {
        (name, config.label): {
            "fitness": np.array([0.5 + gap]),
            "cpu": np.array([0.1]),
            "blowup": np.array([""], dtype=object),
        }
        for name, gap in gaps.items()
    }
    summary, _ = F.table(sets, {s.name: [dict(row)] for s in sets}, scored, [config])
    max_gap = {r["set"]: r["max_abs_gap"] for r in summary if r["setting"] == config.label}
    assert max_gap[floor.name] == pytest.approx(0.3)
    assert max_gap["all"] == pytest.approx(0.02)
    assert max_gap["evolved"] == pytest.approx(0.02)
