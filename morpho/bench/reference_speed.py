"""Speed of the compiled reference engine against version 0.1's numpy reference, side by side.

    python -m morpho.bench.reference_speed [--before COMMIT] [--only speed|compile|threads]
    (~5-10 min on 2 cores) writes benchmarks/results/
        reference_speed.csv    CPU us per robot-step, numpy v0.1 vs numba (and the kernel of
                               COMMIT, side by side), batch 1/10/100, 1 thread
        reference_compile.csv  first use in a fresh process: cold (empty numba cache) and warm
        reference_threads.csv  robot-steps/s of worker-process layouts (the thread recommendation)

Workload: random experiment-3 quadruped genomes (10 masses, 22 edges, floor) from the gene box,
dt = h = 1/120 s (the cross-check's reference step: one RK4 step per outer step), advanced in
calls of 12 steps (a trial sampled every 0.1 s) from t = 0. A robot-step is one internal RK4
step of one robot. The numpy implementation is v0.1's `morpho/engines/reference.py`, read from
git (commit NUMPY_COMMIT). Each implementation (numpy, the kernel of --before's commit
extracted from git, this tree's kernel) runs in its own fresh process, the processes alternated
round after round, timed in CPU seconds of the thread; the CSV gives the median and minimum over
the timings (the machine is shared: the load average range is in every row). Run from the
checkout's root (git reads the older code).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import types
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

import morpho
from morpho.engines import ReferenceNumerics
from morpho.engines.reference import ReferenceBatch
from morpho.genome import GenomeLayout
from morpho.scene import Scene, build_scene

#: bench.common.RESULTS (the checkout's, morpho/bench/ is two levels below it), not imported: a
#: `--worker` process may import another commit's morpho (all this module imports at its top
#: exists in older commits too).
RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "results"
NUMPY_COMMIT = "5cd4789"  # v0.1: the last commit with the numpy reference engine
NUMERICS = ReferenceNumerics(dt=1 / 120, max_step=1 / 120)
CALL = 12  # steps per advance call (0.1 s)
#: NUMERICS as v0.1's numpy reference reads it (v0.1's one settings record for every engine).
V01_NUMERICS = types.SimpleNamespace(dt=NUMERICS.dt, reference_max_step=NUMERICS.max_step)


def scenes(n: int, seed: int = 0) -> list[Scene]:
    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    layout = GenomeLayout.of(robot)
    genomes = np.random.default_rng(seed).uniform(layout.low, layout.high, (n, layout.size))
    return [build_scene(robot, layout.decode(g)) for g in genomes]


def numpy_reference() -> types.ModuleType:
    """v0.1's reference module, loaded from git into the morpho.engines package."""
    from morpho.bench.common import source_at  # this tree's (a worker of this tree only)

    source = source_at(NUMPY_COMMIT, "morpho/engines/reference.py")
    module = types.ModuleType("morpho.engines._reference_numpy_v01")
    module.__package__ = "morpho.engines"
    exec(compile(source, f"{NUMPY_COMMIT}:morpho/engines/reference.py", "exec"), module.__dict__)
    return module


BATCHES = (1, 10, 100)


def seconds_per_robot_step(world, batch: int, steps: int) -> float:
    """CPU seconds of this thread per robot-step (a shared machine's other jobs do not count,
    as they would in wall time; one thread only)."""
    t0 = time.thread_time()
    for _ in range(steps // CALL):
        world.advance(CALL)
    return (time.thread_time() - t0) / (batch * (steps // CALL) * CALL)


def _time_worlds(implementation: str, repeats: int) -> dict[int, list[float]]:
    """us per robot-step of one implementation, `repeats` timings per batch size, 1 thread."""
    if implementation == "numpy v0.1":
        batch_class = numpy_reference().ReferenceBatch
    else:
        batch_class = ReferenceBatch
    pool = scenes(100)
    out = {}
    for batch in BATCHES:
        steps = {1: 240, 10: 120, 100: 36}[batch]  # numpy: ~0.1-0.3 s per repeat
        if implementation != "numpy v0.1":
            steps *= 20
        world = (
            batch_class(pool[:batch], V01_NUMERICS)
            if implementation == "numpy v0.1"
            else batch_class(pool[:batch], NUMERICS, threads=1)
        )
        world.advance(CALL)  # compile / warm
        out[batch] = [1e6 * seconds_per_robot_step(world, batch, steps) for _ in range(repeats)]
    return out


def _tree_of(commit: str, into: Path) -> Path:
    """The morpho package of `commit`, extracted from git into `into`."""
    git = subprocess.run(["git", "archive", commit, "morpho"], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=git.stdout, check=True)
    return into


def speed_rows(before: str | None, rounds: int = 5, repeats: int = 3) -> list[dict]:
    """numpy v0.1, the kernel of commit `before` (if given) and this tree's kernel, each in its
    own fresh process, the processes alternated `rounds` times (so that a change of the
    machine's load hits all alike); median and minimum over rounds x repeats."""
    implementations = ["numpy v0.1", "numba"]
    with tempfile.TemporaryDirectory() as tmp:
        paths: dict[str, Path | None] = {"numpy v0.1": None, "numba": None}
        if before:
            implementations.insert(1, f"numba {before}")
            paths[f"numba {before}"] = _tree_of(before, Path(tmp))
        times: dict[str, dict[int, list[float]]] = {
            name: {b: [] for b in BATCHES} for name in implementations
        }
        loads = []
        for _ in range(rounds):
            for name in implementations:
                env = dict(os.environ)
                if paths[name] is not None:  # ahead of this tree's (editable) install
                    env["PYTHONPATH"] = str(paths[name])
                # this file run by its path, so that its `import morpho` finds PYTHONPATH's
                # (`-m morpho.bench...` would look for this module in the older tree)
                out = subprocess.run(
                    [sys.executable, __file__, "--worker", name, "--repeats", str(repeats)],
                    env=env,
                    capture_output=True,
                    text=True,
                    check=True,
                ).stdout
                for batch, t in json.loads(out.splitlines()[-1]).items():
                    times[name][int(batch)] += t
                loads.append(os.getloadavg()[0])
    rows = []
    for batch in BATCHES:
        numpy_median = statistics.median(times["numpy v0.1"][batch])
        for name in implementations:
            t = times[name][batch]
            rows.append(
                {
                    "implementation": name,
                    "threads": 1,
                    "batch": batch,
                    "h_s": NUMERICS.max_step,
                    "us_per_robot_step_median": statistics.median(t),
                    "us_per_robot_step_min": min(t),
                    "speedup_vs_numpy_median": numpy_median / statistics.median(t),
                    "timings": len(t),
                    "load_1min_min": min(loads),
                    "load_1min_max": max(loads),
                }
            )
            print(rows[-1], flush=True)
    return rows


_FIRST_USE = """
import time
t0 = time.perf_counter()
import numba
t1 = time.perf_counter()
from morpho.bench.reference_speed import NUMERICS, scenes
from morpho.engines.reference import ReferenceBatch
batch = scenes(2)
for threads in (1, 2):
    t2 = time.perf_counter()
    ReferenceBatch(batch, NUMERICS, threads=threads).advance(1)
    print(threads, t1 - t0, time.perf_counter() - t2)
"""


def compile_rows() -> list[dict]:
    """First use of the serial and the parallel kernel in a fresh process, with an empty
    numba cache (cold: compiles) and with the cache that run left (warm: loads)."""
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for start in ("cold", "warm"):
            c0 = os.times()
            out = subprocess.run(
                [sys.executable, "-c", _FIRST_USE],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            ).stdout
            c1 = os.times()
            for line in out.split("\n"):
                if line:
                    threads, import_s, first_s = line.split()
                    rows.append(
                        {
                            "cache": start,
                            "kernel": "serial" if threads == "1" else "parallel",
                            "import_numba_s": float(import_s),
                            "first_advance_s": float(first_s),
                            "process_cpu_s": (c1.children_user + c1.children_system)
                            - (c0.children_user + c0.children_system),
                            "load_1min": os.getloadavg()[0],
                        }
                    )
                    print(rows[-1], flush=True)
    return rows


def _worker_init(threads: int) -> None:
    from morpho.engines import reference

    reference.set_threads(threads)


def _worker_run(args: tuple[int, int, int]) -> float:
    """Integrate `batch` robots for `steps` steps; returns the seconds it took."""
    batch, steps, seed = args
    world = ReferenceBatch(scenes(batch, seed), NUMERICS)
    world.advance(CALL)  # load the compiled kernel
    t0 = time.perf_counter()
    for _ in range(steps // CALL):
        world.advance(CALL)
    return time.perf_counter() - t0


def thread_rows(batch: int = 100, steps: int = 2400, repeats: int = 3) -> list[dict]:
    """robot-steps/s of 100 robots (one batch of 100, or two workers with 50 each), with
    numba's threads per process set by `set_threads` in the worker initialiser."""
    rows = []
    layouts = [(1, 1), (1, 2), (2, 1), (2, 2)]  # (processes, threads per process)
    for processes, threads in layouts:
        rates = []
        ctx = get_context("spawn")
        with ProcessPoolExecutor(
            processes, mp_context=ctx, initializer=_worker_init, initargs=(threads,)
        ) as pool:
            per = batch // processes
            list(pool.map(_worker_run, [(per, CALL, i) for i in range(processes)]))  # warm
            for _ in range(repeats):
                t0 = time.perf_counter()
                list(pool.map(_worker_run, [(per, steps, i) for i in range(processes)]))
                rates.append(batch * steps / (time.perf_counter() - t0))
        rows.append(
            {
                "processes": processes,
                "threads_per_process": threads,
                "robots": batch,
                "robot_steps_per_s_median": statistics.median(rates),
                "us_per_robot_step_median": 1e6 / statistics.median(rates),
                "load_1min": os.getloadavg()[0],
            }
        )
        print(rows[-1], flush=True)
    return rows


def write(path: Path, rows: list[dict]) -> None:
    from morpho.bench.common import write_csv  # this tree's (not imported by a worker)

    write_csv(path, rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--before", help="also time the kernel of this git commit, side by side")
    parser.add_argument("--only", choices=["speed", "compile", "threads"], action="append")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--repeats", type=int, default=3, help="speed: timings per process")
    parser.add_argument("--rounds", type=int, default=5, help="speed: processes per implementation")
    parser.add_argument("--out", type=Path, default=RESULTS, help="folder of the CSV files")
    args = parser.parse_args()
    if args.worker:  # one implementation's timings, as JSON on the last line
        import morpho.engines.reference as used

        print(used.__file__, file=sys.stderr)
        print(json.dumps(_time_worlds(args.worker, args.repeats)))
        return
    only = args.only or ["compile", "speed", "threads"]
    if "compile" in only:
        write(args.out / "reference_compile.csv", compile_rows())
    if "speed" in only:
        write(args.out / "reference_speed.csv", speed_rows(args.before, args.rounds, args.repeats))
    if "threads" in only:
        write(args.out / "reference_threads.csv", thread_rows())


if __name__ == "__main__":
    main()
