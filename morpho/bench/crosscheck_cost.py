"""Cost of the cross-check of every individual, as a share of a generation.

Paper experiment 3 at the default engine and step (100 individuals, 100 s trials): the same
seed evolved for a few generations in this process (`workers=1`) with the cross-check off, at
the champions only, of every individual at several reference steps, and the whole GA on
`--engine reference`, the settings interleaved round after round. The cost is CPU seconds of
this process per generation (the machine is shared: CPU time, unlike wall time, does not grow
with the other sessions' load; with N workers a generation's wall time is its CPU time over N
at the measured parallel efficiency, so the share is the same). Generation 0 pays numba's cache
load and is timed after a warm-up. Per setting: median, min and max CPU seconds per generation
and the extra over "off" as a share of an "off" generation.

    python -m morpho.bench.crosscheck_cost     # writes benchmarks/results/crosscheck_cost.csv
    python -m morpho.bench.crosscheck_cost --generations 2 --rounds 1 --steps 120,240
    python -m morpho.bench.crosscheck_cost --trials 20 --repeats 3   # crosscheck_cost_trials.csv
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

import morpho
from morpho.bench.common import RESULTS, write_csv
from morpho.evaluate import evaluate_batch

OUT = RESULTS / "crosscheck_cost.csv"
TRIALS_OUT = RESULTS / "crosscheck_cost_trials.csv"


def generation_cpu(robot, generations: int, population: int, **kw) -> list[float]:
    """CPU seconds of each generation (its evaluation, champion checks and bookkeeping)."""
    settings = morpho.EvolutionSettings.of(
        3, generations=generations, population=population, seed=1, workers=1, **kw
    )
    stamps = [time.process_time()]
    morpho.evolve(robot, settings, lambda record, state: stamps.append(time.process_time()))
    return np.diff(stamps).tolist()


def trial_cpu(robot, n_genomes: int, repeats: int, steps: list[int], out: Path) -> None:
    """CPU seconds per trial of one batch of `n_genomes` random experiment-3 genomes (seed 0)
    evaluated as the evaluator does, without and with the reference at each step 1/N s, the
    settings interleaved `repeats` times; written to `out`."""
    layout = morpho.GenomeLayout.of(robot)
    genomes = np.random.default_rng(0).uniform(layout.low, layout.high, (n_genomes, layout.size))
    terms = robot.environment.fitness
    trial = morpho.TrialSettings()
    configs: dict[str, morpho.TrialSettings | None] = {"off": None}
    for n in steps:
        evolution = morpho.EvolutionSettings(trial=trial, crosscheck_step=1.0 / n)
        configs[f"all h=1/{n}"] = evolution.reference_trial()
    times: dict[str, list[float]] = {name: [] for name in configs}
    for _ in range(repeats):
        for name, reference in configs.items():
            t0 = time.process_time()
            evaluate_batch(robot, layout, genomes, trial, terms, reference)
            times[name].append((time.process_time() - t0) / n_genomes)
    base = statistics.median(times["off"])
    rows = [
        {
            "setting": name,
            "genomes": n_genomes,
            "repeats": repeats,
            "cpu_ms_per_trial_median": round(1e3 * statistics.median(t), 2),
            "cpu_ms_min": round(1e3 * min(t), 2),
            "cpu_ms_max": round(1e3 * max(t), 2),
            "extra_vs_off_pct": round(100 * (statistics.median(t) - base) / base, 1),
            "load_1min": round(os.getloadavg()[0], 2),
        }
        for name, t in times.items()
    ]
    for row in rows:
        print(row, flush=True)
    write_csv(out, rows)


def warm_up(robot) -> None:
    """Load numba's compiled kernel (from its cache) before anything is timed."""
    layout = morpho.GenomeLayout.of(robot)
    warm = morpho.EvolutionSettings(trial=morpho.TrialSettings(trial_time=1.0)).reference_trial()
    evaluate_batch(robot, layout, layout.low[None], warm, robot.environment.fitness, warm)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=3)
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--steps", default="120,240,480", help="reference steps 1/N s")
    parser.add_argument(
        "--out", type=Path, help=f"the CSV to write (default {OUT}; with --trials {TRIALS_OUT})"
    )
    parser.add_argument(
        "--trials", type=int, default=0, help="instead: CPU per trial of one batch of N genomes"
    )
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    robot = morpho.apply_experiment(morpho.load("quadruped"), 3)
    steps = [int(n) for n in args.steps.split(",") if n]
    if args.trials:
        warm_up(robot)
        trial_cpu(robot, args.trials, args.repeats, steps, args.out or TRIALS_OUT)
        return
    warm_up(robot)
    configs: dict[str, dict[str, Any]] = {
        "off": {"crosscheck": "off"},
        "champions": {"crosscheck": "champions"},
    }
    for n in steps:
        configs[f"all h=1/{n}"] = {"crosscheck": "all", "crosscheck_step": 1.0 / n}
    # The whole GA on the batched reference at its default internal step (1/480 s).
    configs["engine reference"] = {"trial": morpho.TrialSettings(engine="reference")}
    times: dict[str, list[float]] = {name: [] for name in configs}
    loads: dict[str, list[float]] = {name: [] for name in configs}
    for round_ in range(args.rounds):
        for name, kw in configs.items():
            t = generation_cpu(robot, args.generations, args.population, **kw)
            times[name] += t
            loads[name].append(os.getloadavg()[0])
            print(f"round {round_} {name:14s} CPU s per generation {[f'{x:.2f}' for x in t]}")
    base = statistics.median(times["off"])
    rows = []
    for name in configs:
        median = statistics.median(times[name])
        rows.append(
            {
                "setting": name,
                "generations_timed": len(times[name]),
                "cpu_s_median": round(median, 3),
                "cpu_s_min": round(min(times[name]), 3),
                "cpu_s_max": round(max(times[name]), 3),
                "extra_vs_off_pct": round(100 * (median - base) / base, 1),
                "population": args.population,
                "load_1min": round(statistics.mean(loads[name]), 2),
            }
        )
        print(rows[-1], flush=True)
    write_csv(args.out or OUT, rows)


if __name__ == "__main__":
    main()
