"""The euler kernel of this checkout against that of commit --base (its four kernel files
loaded from git as a package of their own), in one process: bit-identity and speed.

    python -m morpho.bench.euler_kernel [--base HEAD] [--rounds 7] [--skip-identity]
    writes benchmarks/results/
        euler_kernel_speed.csv     thread CPU s of 100 quadruped-exp3-random robots, one batch,
                                   1 thread, the engine's defaults (h = 1/480 s; the CSVs
                                   committed were measured at 1/960 s, the default of the
                                   commit they compared, 7395f8b): bare steps
                                   (1200 outer steps in one call after 1200 untimed ones) and
                                   whole trials (`run_batch`); min and median over the rounds
                                   (the kernels alternated), us per robot-step, the 1-minute load
        euler_kernel_identity.csv  per genome set and batch size: trials whose TrialResult
                                   fields and fitness, and robots whose state (x, v, contact,
                                   slide) after 20 s of bare steps, are equal (==) on both

The sets: the fitness benchmark's random genomes over the whole gene box (quadruped
experiments 1-4, caterpillar) and its evolved final populations (quadruped experiments 1 and
3, caterpillar), the first 100 genomes of each (--robots), in batches of 1, 7, 25 and 100. Run
from the checkout's root (git reads the base's kernel).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from morpho.bench.common import RESULTS, load_average, simd_level, source_at, write_csv
from morpho.bench.fitness import DATA, load_sets
from morpho.engines import euler as euler_mod
from morpho.fitness import score
from morpho.genome import GenomeLayout
from morpho.morphology import Morphology
from morpho.scene import Scene, build_scene
from morpho.trial import TrialSettings, run_batch

FILES = ("_reference_kernel.py", "_euler_kernel.py", "_monitor_kernel.py", "compile.py")
RANDOM = [f"quadruped-exp{k}-random" for k in (1, 2, 3, 4)] + ["caterpillar-random"]
EVOLVED = [
    "quadruped-exp1-s1-g40p40-final",
    "quadruped-exp3-s1-g100p100-final",
    "caterpillar-s1-g40p40-final",
]
SIZES = (1, 7, 25, 100)
#: Outer steps (10 s) of the bare timing, in one call after as many untimed ones.
BARE_STEPS = 1200
FIELDS = ("steps", "final_com", "max_com_height", "min_goal_distance", "goal_time", "blowup")


def base_batch(commit: str) -> type[euler_mod.EulerBatch]:
    """An EulerBatch on the kernel of `commit` (package base_engines in a fixed folder, so that
    numba's cache is reused)."""
    folder = Path("/tmp/morpho-euler-base") / commit / "base_engines"
    folder.mkdir(parents=True, exist_ok=True)
    for f in FILES:
        source = source_at(commit, f"morpho/engines/{f}")
        path = folder / f
        if not path.exists() or path.read_text() != source:
            path.write_text(source)
    (folder / "__init__.py").touch()
    sys.path.insert(0, str(folder.parent))

    class BaseBatch(euler_mod.EulerBatch):
        kernel_module = "base_engines._euler_kernel"
        label = f"euler {commit}"

    return BaseBatch


def scenes_of(name: str, limit: int = 100) -> tuple[list[Scene], Morphology]:
    gset = next(iter(load_sets(DATA, [name])))
    robot = gset.robot()
    layout = GenomeLayout.of(robot)
    return [build_scene(robot, layout.decode(g)) for g in gset.genomes[:limit]], robot


def trials(
    batch: type[euler_mod.EulerBatch], scenes: list, robot: Morphology, settings: TrialSettings
) -> list:
    """run_batch on `batch`'s kernel (the euler engine builds `euler_mod.EulerBatch`, looked up
    in its module at each build: replaced there for the call)."""
    saved = euler_mod.EulerBatch
    euler_mod.EulerBatch = batch  # type: ignore[misc]  # a subclass, for this call only
    try:
        return run_batch(scenes, settings.time_for(robot), settings)
    finally:
        euler_mod.EulerBatch = saved  # type: ignore[misc]


def final_state(batch: type, scenes: list, settings: TrialSettings) -> tuple:
    world = batch(scenes, settings.numerics)
    world.advance(2 * BARE_STEPS)
    return world.x, world.v, world.contact, world.slide


def identity(base: type, settings: TrialSettings, robots: int) -> list[dict]:
    new = euler_mod.EulerBatch
    rows = []
    for name in RANDOM + EVOLVED:
        scenes, robot = scenes_of(name, robots)
        terms = tuple(robot.environment.fitness)
        for size in SIZES:
            chunks = [scenes[k : k + size] for k in range(0, len(scenes), size)]
            same_trials = same_fitness = same_states = 0
            for chunk in chunks:
                a, b = (trials(k, chunk, robot, settings) for k in (base, new))
                for p, q in zip(a, b, strict=True):
                    same_trials += all(getattr(p, f) == getattr(q, f) for f in FIELDS)
                    same_fitness += score(p, terms)[0] == score(q, terms)[0]
                sa, sb = (final_state(k, chunk, settings) for k in (base, new))
                equal = [(u == w).reshape(len(chunk), -1).all(axis=1) for u, w in zip(sa, sb)]  # noqa: B905
                same_states += int(np.all(equal, axis=0).sum())
            row = dict(
                set=name,
                batch=size,
                genomes=len(scenes),
                identical_trials=same_trials,
                identical_fitness=same_fitness,
                identical_states=same_states,
            )
            rows.append(row)
            print(row, flush=True)
    return rows


def speed(base: type, settings: TrialSettings, rounds: int, robots: int) -> list[dict]:
    new = euler_mod.EulerBatch
    scenes, robot = scenes_of("quadruped-exp3-random", robots)
    kernels = {"base": base, "this": new}
    for k in kernels.values():  # compile / load from the cache, untimed
        trials(k, scenes[:2], robot, settings)
        final_state(k, scenes[:2], settings)
    times: dict[tuple[str, str], list[float]] = {}
    steps = {}
    loads = []
    for r in range(rounds):
        for name in kernels if r % 2 == 0 else list(kernels)[::-1]:
            world = kernels[name](scenes, settings.numerics)
            world.advance(BARE_STEPS)  # past the start (falls, first impacts), untimed
            t0 = time.thread_time()
            world.advance(BARE_STEPS)
            times.setdefault((name, "bare"), []).append(time.thread_time() - t0)
            steps[(name, "bare")] = len(scenes) * BARE_STEPS * world.n_sub
            t0 = time.thread_time()
            results = trials(kernels[name], scenes, robot, settings)
            times.setdefault((name, "trial"), []).append(time.thread_time() - t0)
            steps[(name, "trial")] = sum(x.steps for x in results) * world.n_sub
        loads.append(load_average())
    rows = []
    for (name, what), ts in times.items():
        rows.append(
            dict(
                kernel=name,
                what=what,
                robots=len(scenes),
                cpu_s_min=min(ts),
                cpu_s_median=statistics.median(ts),
                us_per_robot_step_min=1e6 * min(ts) / steps[(name, what)],
                us_per_robot_step_median=1e6 * statistics.median(ts) / steps[(name, what)],
                speedup_min=min(times[("base", what)]) / min(ts),
                rounds=rounds,
                load_min=round(min(loads), 2),
                load_max=round(max(loads), 2),
                simd=simd_level(),
            )
        )
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD", help="the commit whose euler kernel to compare")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--robots", type=int, default=100, help="genomes per set")
    ap.add_argument("--skip-identity", action="store_true")
    ap.add_argument("--out", type=Path, default=RESULTS)
    a = ap.parse_args()
    base = base_batch(a.base)
    settings = TrialSettings(engine="euler")
    if not a.skip_identity:
        write_csv(a.out / "euler_kernel_identity.csv", identity(base, settings, a.robots))
    write_csv(a.out / "euler_kernel_speed.csv", speed(base, settings, a.rounds, a.robots))


if __name__ == "__main__":
    main()
