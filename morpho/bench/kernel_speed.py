"""The compiled kernels side by side: the RK4 reference before its trim (commit BEFORE, read from
git), the trimmed RK4 reference, and the euler engine, in one process on the same genomes.

    python -m morpho.bench.kernel_speed [--robots 100] [--rounds 3] [--skip-fitness]
    writes benchmarks/results/
        kernel_speed.csv     CPU us per robot-step and per robot-simulated-second of whole
                             trials (the trimmed kernels with the monitor inside, the old one
                             with the Python trial loop; per step the trials really took) and
                             of 1200 bare steps in one call from t = 10 s, per implementation
        kernel_fitness.csv   per genome of `bench fitness`'s sets: fitness of the old and the
                             trimmed RK4 reference at h = 1/480 s and their difference

Workload: the first --robots genomes of the fitness benchmark's quadruped-exp3-random set (10
masses, 22 edges, floor), one batch, 1 thread, the morphology's 100 s trial sampled every 0.1 s;
RK4 at h = 1/240 s (dt 1/120 s, 2 internal steps), euler at h = 1/480 s (dt 1/120 s, 4
substeps). A robot-step is one internal step of one robot. Rounds alternate the
implementations; the CSV gives the median and minimum CPU time of the thread over the rounds, the
load average and the SIMD level detected at run time in every row (the machine is shared: use
the ratios). Run from the checkout's root (git reads the old kernel).
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from morpho.bench.common import RESULTS, load_average, simd_level, source_at, write_csv
from morpho.bench.fitness import DATA, load_sets, truth_path
from morpho.engines import EulerNumerics, ReferenceNumerics
from morpho.engines.reference import ReferenceBatch
from morpho.fitness import score
from morpho.genome import GenomeLayout
from morpho.scene import build_scene
from morpho.trial import TrialMonitor, TrialSettings, _BatchSampler, run_batch, sampled_steps

BEFORE = "1802e8c"


def old_kernel(commit: str):
    """The reference kernel of `commit` as a module of its own (compiled into a temporary
    cache)."""
    source = source_at(commit, "morpho/engines/_reference_kernel.py")
    folder = Path(tempfile.gettempdir()) / f"morpho-old-kernel-{commit}"  # fixed: numba caches
    folder.mkdir(exist_ok=True)
    path = folder / "old_reference_kernel.py"
    if not path.exists() or path.read_text() != source:
        path.write_text(source)
    spec = importlib.util.spec_from_file_location("old_reference_kernel", path)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules["old_reference_kernel"] = module
    spec.loader.exec_module(module)
    return module


class OldBatch(ReferenceBatch):
    """A reference batch on the kernel of BEFORE (its State and workspace, its own sines)."""

    kernel_module = "old_reference_kernel"
    label = "old reference"

    def _start_state(self, x, v, contact, slide, lanes):  # noqa: ANN001, ANN202
        kernel = self._kernel
        model = kernel.Model(**self._model._asdict())
        self._model = model
        B, n, _ = x.shape
        return kernel.State(
            x=x, v=v, contact=contact, slide=slide, **kernel.workspace(B, n, len(model.edge_i))
        )


def old_trials(scenes, trial_time: float, settings: TrialSettings):
    """The trial loop as it was: the old kernel stepped in chunks, the monitor in Python."""
    dt = settings.numerics.dt
    n_steps, every = round(trial_time / dt), max(1, round(settings.sample_interval / dt))
    world = OldBatch(scenes, settings.numerics)
    monitors = [TrialMonitor(s, trial_time, settings) for s in scenes]
    sampler = _BatchSampler(monitors)
    for step in sampled_steps(world, scenes, dt, n_steps, every):
        if not sampler(step, world.positions()):
            break
    return [m.result() for m in monitors]


def cpu(fn):  # noqa: ANN001, ANN201
    """(CPU seconds of this thread, return value) of fn()."""
    t0 = time.thread_time()
    out = fn()
    return time.thread_time() - t0, out


def speed(robots: int, rounds: int) -> list[dict]:
    gset = next(s for s in load_sets(DATA, ["quadruped-exp3-random"]))
    robot = gset.robot()
    layout = GenomeLayout.of(robot)
    scenes = [build_scene(robot, layout.decode(g)) for g in gset.genomes[:robots]]
    trial_time = robot.environment.trial_time
    rk4 = TrialSettings(engine="reference", numerics=ReferenceNumerics(max_step=1 / 240))
    euler = TrialSettings(engine="euler", numerics=EulerNumerics(max_step=1 / 480))
    runs = {
        "rk4 before (1/240 s)": (lambda: old_trials(scenes, trial_time, rk4), 2),
        "rk4 trimmed (1/240 s)": (lambda: run_batch(scenes, trial_time, rk4), 2),
        "euler (1/480 s)": (lambda: run_batch(scenes, trial_time, euler), 4),
    }
    bare = {
        "rk4 before (1/240 s)": lambda: OldBatch(scenes, rk4.numerics),
        "rk4 trimmed (1/240 s)": lambda: ReferenceBatch(scenes, rk4.numerics),
        "euler (1/480 s)": lambda: __import__("morpho.engines.euler").engines.euler.ENGINE.build(
            scenes, euler.numerics
        ),
    }
    for fn, _ in runs.values():  # compile / load from the cache, untimed
        fn()
    times: dict[tuple[str, str], list[float]] = {}
    outer: dict[tuple[str, str], int] = {}  # outer steps of all robots (sampled trial lengths)
    loads = []
    for _ in range(rounds):
        for name, (fn, _sub) in runs.items():
            t, results = cpu(fn)
            times.setdefault((name, "trial"), []).append(t)
            outer[(name, "trial")] = sum(r.steps for r in results)
            world = bare[name]()
            world.advance(BARE_STEPS)  # past the start (falls, first impacts), untimed
            t, _ = cpu(lambda w=world: w.advance(BARE_STEPS))
            times.setdefault((name, "bare"), []).append(t)
            outer[(name, "bare")] = robots * BARE_STEPS
        loads.append(load_average())
    rows = []
    simd = simd_level()
    for (name, kind), ts in times.items():
        n_sub = runs[name][1]
        robot_steps = outer[(name, kind)] * n_sub
        simulated = outer[(name, kind)] / 120  # robot-seconds
        rows.append(
            {
                "implementation": name,
                "what": "whole trials" if kind == "trial" else f"bare, {BARE_STEPS} from 10 s",
                "robots": robots,
                "trial_s": trial_time,
                "internal_steps_per_dt": n_sub,
                "cpu_s_median": float(np.median(ts)),
                "cpu_s_min": float(min(ts)),
                "us_per_robot_step": 1e6 * float(np.median(ts)) / robot_steps,
                "us_per_robot_sim_second": 1e6 * float(np.median(ts)) / simulated,
                "rounds": rounds,
                "load_min": round(min(loads), 2),
                "load_max": round(max(loads), 2),
                "simd": simd,
            }
        )
    return rows


#: Outer steps (10 s) of the bare timing, in one call after as many untimed ones.
BARE_STEPS = 1200


def fitness_change() -> list[dict[str, Any]]:
    """Old vs trimmed RK4 at h = 1/480 s on every genome of the fitness benchmark."""
    rows: list[dict[str, Any]] = []
    settings = TrialSettings(engine="reference", numerics=ReferenceNumerics(max_step=1 / 480))
    for gset in load_sets(DATA):
        robot = gset.robot()
        layout = GenomeLayout.of(robot)
        scenes = [build_scene(robot, layout.decode(g)) for g in gset.genomes]
        terms = tuple(robot.environment.fitness)
        trial_time = settings.time_for(robot)
        old = old_trials(scenes, trial_time, settings)
        new = run_batch(scenes, trial_time, settings)
        chaotic = _chaotic(gset)
        for i, (a, b) in enumerate(zip(old, new, strict=True)):
            fa, fb = score(a, terms)[0], score(b, terms)[0]
            rows.append(
                {
                    "set": gset.name,
                    "index": i,
                    "chaotic": chaotic[i],
                    "fitness_before": fa,
                    "fitness_trimmed": fb,
                    "difference": fb - fa,
                }
            )
        print(gset.name, max(abs(r["difference"]) for r in rows if r["set"] == gset.name))
    return rows


def _chaotic(gset) -> list[str]:  # noqa: ANN001
    """Per genome of the set: "True"/"False" from its cached truth, "" where it has none."""
    with truth_path(DATA, gset).open() as f:
        known = {int(r["index"]): r["chaotic"] for r in csv.DictReader(f)}
    return [known.get(i, "") for i in range(len(gset.genomes))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--before", default=BEFORE)
    parser.add_argument("--skip-fitness", action="store_true")
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    old_kernel(args.before)
    rows = [] if args.skip_speed else speed(args.robots, args.rounds)
    for r in rows:
        print(
            f"{r['implementation']:24s} {r['what']:24s} {r['us_per_robot_step']:.3f} us/robot-step"
            f"  {r['us_per_robot_sim_second']:.1f} us/robot-sim-s  (load {r['load_min']}-"
            f"{r['load_max']}, {r['simd']})"
        )
    if rows:
        write_csv(args.out / "kernel_speed.csv", rows)
    if not args.skip_fitness:
        changes = fitness_change()
        write_csv(args.out / "kernel_fitness.csv", changes)
        for chaotic in ("False", "True", ""):
            d = [abs(r["difference"]) for r in changes if r["chaotic"] == chaotic]
            if d:
                print(
                    f"chaotic={chaotic or 'unknown'}: {len(d)} genomes, largest |change| "
                    f"{max(d):.3g}, median {np.median(d):.3g}"
                )


if __name__ == "__main__":
    main()
