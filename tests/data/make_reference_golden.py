"""Write tests/data/reference_golden.npz: trajectories of the numpy reference engine of v0.1.

The compiled reference (`morpho/engines/_reference_kernel.py`) must reproduce what the numpy
implementation of version 0.1 computed; this script recorded that, and is kept so the data can
be regenerated and audited. Run it with the v0.1 install, from the repository root:

    /work/v01/.venv/bin/python tests/data/make_reference_golden.py

(the script's own folder comes first on sys.path, so `import morpho` is whichever morpho the
interpreter has installed: v0.1's for its venv). Every case stores the scene arrays the engine
read (not the genomes, so the data does not depend on the genome decoding staying the same), the
numerics, the start velocities and, every `every` outer steps, positions [m], velocities [m/s]
and the contact state (on the floor, sliding direction) of every mass.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import morpho
from morpho.analytic import SAMPLE_INTERVAL, cases
from morpho.engines import Numerics, ReferenceNumerics
from morpho.engines.reference import ReferenceBatch
from morpho.genome import GenomeLayout, Parameters
from morpho.morphology import from_data
from morpho.scene import Scene, build_scene

OUT = Path(__file__).with_name("reference_golden.npz")
G = 9.81
#: Scene fields stacked over the batch (the engine reads these and nothing else).
PER_SCENE = (
    "positions",
    "masses",
    "fixed",
    "radii",
    "rest_lengths",
    "stiffness",
    "damping",
    "muscle_R",
    "muscle_phi",
    "A",
    "T",
    "gravity",
    "drag",
    "floor",
    "friction",
    "restitution",
)


def record(
    name: str,
    scenes: list[Scene],
    numerics: Numerics,
    every: int,
    n_samples: int,
    velocities: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    world = ReferenceBatch(scenes, numerics, velocities)
    frames = []
    for i in range(n_samples + 1):
        if i:
            world.advance(every)
        frames.append(
            (world.positions(), world.velocities(), world.contact.copy(), world.slide.copy())
        )
    x, v, contact, slide = (np.stack(f) for f in zip(*frames, strict=True))
    out = {
        f"{name}.{field}": np.stack([np.asarray(getattr(s, field)) for s in scenes])
        for field in PER_SCENE
    }
    s0 = scenes[0]
    n = s0.n_masses
    out |= {
        f"{name}.edges": s0.edges,
        f"{name}.n_springs": np.array(s0.n_springs),
        f"{name}.dt": np.array(numerics.dt),
        f"{name}.reference_max_step": np.array(numerics.max_step),
        f"{name}.every": np.array(every),
        f"{name}.start_velocities": (
            np.zeros((len(scenes), n, 2)) if velocities is None else np.asarray(velocities)
        ),
        f"{name}.x": x,
        f"{name}.v": v,
        f"{name}.contact": contact,
        f"{name}.slide": slide,  # -1, 0, +1 (NaN once a blown-up mass has NaN velocity)
    }
    return out


def genome_scenes(robot: morpho.Morphology, n: int, seed: int) -> list[Scene]:
    """n genomes drawn uniformly from the robot's gene box."""
    layout = GenomeLayout.of(robot)
    genomes = np.random.default_rng(seed).uniform(layout.low, layout.high, (n, layout.size))
    return [build_scene(robot, layout.decode(g)) for g in genomes]


def robot_file(masses, springs=(), floor=None, gravity=(0.0, -G), drag=0.0, zeta=0.0, k=125.0):
    return from_data(
        {
            "masses": masses,
            "springs": list(springs),
            "spring_constant": k,
            "damping_ratio": zeta,
            "environment": {
                "gravity": list(gravity),
                "drag": drag,
                "floor": floor or {"enabled": False},
                "goal": {"x_min": 4, "x_max": 5, "y_min": -1, "y_max": 10},
                "fitness": ["distance"],
            },
        }
    )


def one_mass(y, mu=0.5, e=0.0, gravity=(0.0, -G)):
    floor = {"enabled": True, "friction": mu, "restitution": e}
    return build_scene(
        robot_file(
            [{"id": 1, "position": [0.0, y], "mass": 1.0, "radius": 0.05}],
            floor=floor,
            gravity=gravity,
        )
    )


def chain(drag: float, swing: bool) -> Scene:
    """Five 0.2 kg masses on damped springs (zeta 0.05), hanging from a fixed mass; started
    straight down (sag only) or horizontal (a nonlinear swing)."""
    pos = [(0.3 * i, 2.0) if swing else (0.0, 2.0 - 0.3 * i) for i in range(6)]
    masses = [
        {"id": i + 1, "position": list(p), "mass": 0.2, "fixed": i == 0} for i, p in enumerate(pos)
    ]
    springs = [{"a": i + 1, "b": i + 2} for i in range(5)]
    return build_scene(robot_file(masses, springs, drag=drag, zeta=0.05, k=60.0))


def main() -> None:
    quadruped = morpho.load("quadruped")
    exp = {i: morpho.apply_experiment(quadruped, i) for i in (1, 2, 3, 4)}
    n120 = ReferenceNumerics(dt=1 / 120, max_step=1 / 120)  # the cross-check's setting
    data: dict[str, np.ndarray] = {}
    # The closed-form cases exactly as `run_case` runs them (default numerics).
    for case in cases():
        every = max(1, round(SAMPLE_INTERVAL / Numerics().dt))
        n_samples = round(case.duration / (every * Numerics().dt))
        data |= record(
            f"analytic_{case.name}",
            [case.scene],
            Numerics(),
            every,
            n_samples,
            case.velocities[None],
        )
    # Robots: 10 s, sampled every 0.25 s.
    data |= record("exp3_h120", genome_scenes(exp[3], 6, 2025), n120, 30, 40)
    data |= record("exp3_h480", genome_scenes(exp[3], 3, 2026), Numerics(dt=1 / 120), 30, 40)
    data |= record("exp1_h120", genome_scenes(exp[1], 4, 2027), n120, 30, 40)
    caterpillar = morpho.load("caterpillar")
    data |= record("caterpillar", genome_scenes(caterpillar, 4, 2028), Numerics(dt=1 / 120), 30, 40)
    # One batch mixing the four experiments' genomes, the gene box's corners and the file's own
    # values, at dt = 1/60 s (8 internal steps per outer step).
    mixed = [genome_scenes(exp[i], 1, 2029 + i)[0] for i in (1, 2, 3, 4)]
    layout = GenomeLayout.of(exp[1])
    mixed += [
        build_scene(exp[1], layout.decode(layout.low)),
        build_scene(exp[1], layout.decode(layout.high)),
    ]
    mixed.append(build_scene(quadruped, Parameters.of(quadruped)))
    data |= record("mixed", mixed, Numerics(dt=1 / 60), 15, 40)
    # Point masses on the floor, dt = 1/60 s, sampled every 0.05 s for 4 s.
    n60 = Numerics(dt=1 / 60)
    bounce = [one_mass(1.05, e=0.5), one_mass(2.05, mu=0.3, e=0.8), one_mass(0.08, e=0.5)]
    v_bounce = np.array([[[0.0, 0.0]], [[1.5, 0.0]], [[0.0, 0.0]]])
    data |= record("bounce", bounce, n60, 3, 80, v_bounce)
    sliding = [
        one_mass(0.05),  # the analytic sliding block's set-up, 2 m/s
        one_mass(0.05, gravity=(3.0, -G)),  # tilted below mu g: sticks
        one_mass(0.05, gravity=(6.0, -G)),  # tilted above mu g: slides from rest
        one_mass(0.05, gravity=(6.0, -G)),  # thrown against the tilt: stops, slides back
    ]
    v_sliding = np.array([[[2.0, 0.0]], [[0.0, 0.0]], [[0.0, 0.0]], [[-2.0, 0.0]]])
    data |= record("sliding", sliding, n60, 3, 80, v_sliding)
    # Hanging chains from a fixed mass: no floor, with and without drag (0.3 N s/m).
    chains = [chain(0.0, False), chain(0.3, False), chain(0.0, True), chain(0.3, True)]
    data |= record("chain", chains, Numerics(dt=1 / 120), 30, 40)
    data["generator"] = np.array(f"numpy ReferenceBatch of {morpho.__file__}")
    np.savez_compressed(OUT, **data)
    print(f"{OUT}: {OUT.stat().st_size / 1024:.0f} KiB from {morpho.__file__}", file=sys.stderr)


if __name__ == "__main__":
    main()
