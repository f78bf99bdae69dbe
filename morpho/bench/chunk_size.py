"""CPU per trial of one evaluation batch against the batch's size: why two chunks per worker.

The evaluator sends each worker `evaluate.CHUNKS_PER_WORKER` batches per generation, each
simulated in one Box2D world and (at `--crosscheck all`) one reference batch. Larger batches
cost less per trial; more of them balance uneven trials better. This times 48 genomes of paper
experiment 3 — 24 of the final population of an evolved run
(`benchmarks/data/fitness/sets/quadruped-exp3-s1-g100p100-final.json`) and 24 random over the
gene box (`quadruped-exp3-random.json`) — evaluated as batches of G, at the default engine and
step, with the cross-check of every individual and without, the settings interleaved
`--repeats` times; CPU seconds of this process per trial (the machine is shared: CPU time does
not grow with other jobs' load as wall time does).

    python -m morpho.bench.chunk_size          # writes benchmarks/results/chunk_size.csv
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

import morpho
from morpho.bench.common import RESULTS, load_average, write_csv
from morpho.bench.fitness import DATA
from morpho.evaluate import evaluate_batch

SETS = DATA / "sets"
OUT = RESULTS / "chunk_size.csv"


def genomes() -> np.ndarray:
    """24 evolved and 24 random experiment-3 genomes, shape (48, genes)."""
    evolved = json.loads((SETS / "quadruped-exp3-s1-g100p100-final.json").read_text())["genomes"]
    random = json.loads((SETS / "quadruped-exp3-random.json").read_text())["genomes"]
    return np.array(evolved[:24] + random[:24], dtype=float)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="48,24,12,6", help="batch sizes G (divide 48)")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    layout = morpho.GenomeLayout.of(robot)
    batch = genomes()
    settings = morpho.EvolutionSettings.of(3)
    terms = tuple(robot.environment.fitness)
    checks = {"all": settings.reference_trial(), "off": None}
    evaluate_batch(robot, layout, batch[:2], settings.trial, terms, checks["all"])  # numba load
    sizes = [int(g) for g in args.sizes.split(",")]
    times: dict[tuple[str, int], list[float]] = {(c, g): [] for c in checks for g in sizes}
    for _ in range(args.repeats):
        for (check, size), spent in times.items():
            t0 = time.process_time()
            for start in range(0, len(batch), size):
                part = batch[start : start + size]
                evaluate_batch(robot, layout, part, settings.trial, terms, checks[check])
            spent.append((time.process_time() - t0) / len(batch))
            print(f"crosscheck {check}, batches of {size}: {1e3 * spent[-1]:.1f} CPU ms per trial")
    rows = [
        {
            "crosscheck": check,
            "batch": size,
            "genomes": len(batch),
            "repeats": args.repeats,
            "cpu_ms_per_trial_median": round(1e3 * statistics.median(spent), 1),
            "cpu_ms_min": round(1e3 * min(spent), 1),
            "cpu_ms_max": round(1e3 * max(spent), 1),
            "load_1min": round(load_average(), 2),
        }
        for (check, size), spent in times.items()
    ]
    print(f"wrote {write_csv(args.out, rows)}")


if __name__ == "__main__":
    main()
