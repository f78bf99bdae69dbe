"""Box2D 3.1 at the default against its floor, on paper experiment 3 (issue 21).

The floor of a run is its Box2D work alone: the time inside Box2D's native world step
(`b2World_Step`, one call per trial step for a whole batch of robots), summed over every trial
the run simulates, divided over the workers. Two runs of the same seed measure it; they
simulate the same trials, because evaluation is deterministic whatever the number of workers
(their histories are compared, and must be identical):

1. `morpho.evolve` in this process with 1 worker, every native step call timed
   (CPU time, `time.process_time`, around each `world.step`: ≈ 0.5 µs per call of a batch's
   ≈ 250 µs; CPU rather than wall time so that other load does not count), the reference
   kernel's calls (the cross-check of every individual) timed the same way, and the process's
   CPU time;
2. `morpho evolve quadruped -e 3 --seed 0 --generations G --workers W` as typed, in a fresh
   process, timed from outside (wall).

    floor = native step seconds / W          ratio = wall(2) / floor   (goal: <= 1.15)

The rest of the ratio is the trial loop's Python (the muscles' motor forces set each step, the
monitor's samples), the cross-check of every individual, the parent's own work (history,
plots, the champions' checks) and the workers' idle tail. Writes `box2d_floor.csv` (one row:
figures, load, SIMD level) into --out.

    python -m morpho.bench.box2d_floor                      # 10 generations, all cores
    python -m morpho.bench.box2d_floor --generations 100    # the paper's size
    python -m morpho.bench.box2d_floor --generations 1 --population 4 --trial-time 2 --out /tmp/f
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import morpho
from morpho.bench.common import RESULTS, load_average, simd_level, write_csv
from morpho.engines import box2d3, reference

OUT = RESULTS


class Clock:
    """CPU seconds and calls spent in the timed native calls."""

    def __init__(self) -> None:
        self.box2d_s = 0.0
        self.box2d_calls = 0
        self.robot_steps = 0
        self.reference_s = 0.0


def instrument(clock: Clock) -> None:
    """Time every native step of every `Box2D3World` and every reference batch's run."""
    build = box2d3.Box2D3World.__init__

    def timed_build(self, scenes, numerics, velocities=None):  # noqa: ANN001, ANN202
        build(self, scenes, numerics, velocities)
        step, robots = self._step_call, len(scenes)

        def timed_step(*args):  # noqa: ANN002, ANN202
            t0 = time.process_time()
            step(*args)
            clock.box2d_s += time.process_time() - t0
            clock.box2d_calls += 1
            clock.robot_steps += robots

        self._step_call = timed_step

    box2d3.Box2D3World.__init__ = timed_build  # type: ignore[method-assign]
    run = reference.ReferenceBatch.run_watched

    def timed_run(self, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        t0 = time.process_time()
        try:
            return run(self, *args, **kwargs)
        finally:
            clock.reference_s += time.process_time() - t0

    reference.ReferenceBatch.run_watched = timed_run  # type: ignore[method-assign]


def in_process(
    generations: int, population: int, trial_time: float | None, clock: Clock
) -> tuple[float, float, list[float]]:
    """Wall and CPU seconds of experiment 3 (seed 0) with 1 worker here, and its best column."""
    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    trial = morpho.TrialSettings(trial_time=trial_time) if trial_time else None
    settings = morpho.EvolutionSettings.of(
        3, generations=generations, population=population, trial=trial, seed=0, workers=1
    )
    t0, c0 = time.perf_counter(), time.process_time()
    run = morpho.evolve(robot, settings)
    return time.perf_counter() - t0, time.process_time() - c0, [r.best for r in run.history]


def as_typed(
    generations: int, population: int, trial_time: float | None, workers: int, folder: Path
) -> tuple[float, list[float]]:
    """Wall seconds of `morpho evolve quadruped -e 3` in a fresh process, and its best column."""
    command = [sys.executable, "-m", "morpho", "evolve", "quadruped", "-e", "3", "--seed", "0"]
    command += ["--generations", str(generations), "--workers", str(workers)]
    command += ["--population", str(population)]
    command += ["--trial-time", str(trial_time)] if trial_time else []
    command += ["-o", str(folder), "--quiet"]
    t0 = time.perf_counter()
    subprocess.run(command, check=True, cwd=folder.parent, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    lines = (folder / "history.csv").read_text().splitlines()
    column = lines[0].split(",").index("best")
    return wall, [float(line.split(",")[column]) for line in lines[1:]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=10)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--trial-time", type=float, help="[s] (default: the experiment's)")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    load_start = load_average()
    with tempfile.TemporaryDirectory(prefix="morpho-floor-") as tmp:
        warm = Path(tmp) / "warm"  # numba's cache and the OS's file cache, untimed
        command = [sys.executable, "-m", "morpho", "evolve", "quadruped", "-e", "3"]
        command += ["--generations", "1", "--population", "4", "--trial-time", "0.2"]
        subprocess.run([*command, "-o", str(warm), "-q"], check=True, cwd=tmp)
        sizes = (args.generations, args.population, args.trial_time)
        wall_typed, best_typed = as_typed(*sizes, args.workers, Path(tmp) / "typed")
    clock = Clock()
    instrument(clock)
    wall_1, cpu_1, best_1 = in_process(*sizes, clock)
    if best_1 != best_typed:
        raise SystemExit("the two runs differ: the floor would not be of the same trials")
    floor = clock.box2d_s / args.workers
    row = {
        "generations": args.generations,
        "population": args.population,
        "workers": args.workers,
        "wall_s_as_typed": round(wall_typed, 2),
        "native_step_s": round(clock.box2d_s, 2),
        "native_step_calls": clock.box2d_calls,
        "us_per_robot_step_native": round(1e6 * clock.box2d_s / clock.robot_steps, 3),
        "floor_s": round(floor, 2),
        "ratio_to_floor": round(wall_typed / floor, 3),
        "wall_s_1_worker": round(wall_1, 2),
        "cpu_s_1_worker": round(cpu_1, 2),
        "ratio_1_worker": round(cpu_1 / clock.box2d_s, 3),
        "crosscheck_s_1_worker": round(clock.reference_s, 2),
        "crosscheck_share_of_native": round(clock.reference_s / clock.box2d_s, 4),
        "load_1min_start": round(load_start, 2),
        "load_1min_end": round(load_average(), 2),
        "simd": simd_level(),
    }
    print(row, flush=True)
    write_csv(args.out / "box2d_floor.csv", [row])


if __name__ == "__main__":
    main()
