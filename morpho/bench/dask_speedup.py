"""Speed-up of Dask-distributed evaluation: one LocalCluster worker process against two.

Evaluates the same 100 random experiment-3 genomes (100 s trials) through `Evaluator` on a
real `distributed.LocalCluster`, median of 3 repeats, and checks the results are identical.

    python -m morpho.bench.dask_speedup    # writes benchmarks/results/dask_speedup.csv
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import time
from pathlib import Path

import numpy as np

import morpho
from morpho.bench.common import RESULTS
from morpho.evaluate import Evaluator

OUT = RESULTS / "dask_speedup.csv"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--genomes", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    from distributed import LocalCluster  # the dask extra

    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    layout = morpho.GenomeLayout.of(robot)
    shape = (args.genomes, layout.size)
    genomes = np.random.default_rng(0).uniform(layout.low, layout.high, shape)
    rows, reference = [], None
    for n in (1, 2):
        with (
            LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster,
            Evaluator(
                robot,
                morpho.TrialSettings(),
                robot.environment.fitness,
                scheduler=cluster.scheduler_address,
            ) as evaluate,
        ):
            evaluate(genomes[:4])  # warm the workers
            times = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                out = [e.fitness for e in evaluate(genomes)]
                times.append(time.perf_counter() - t0)
        reference = reference or out
        assert out == reference, "results differ between cluster sizes"
        rows.append(
            {
                "workers": n,
                "seconds_median": statistics.median(times),
                "seconds_min": min(times),
                "seconds_max": max(times),
                "load_1min": os.getloadavg()[0],
            }
        )
    for r in rows:
        r["speedup"] = rows[0]["seconds_median"] / r["seconds_median"]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for r in rows:
        print(r)


if __name__ == "__main__":
    main()
