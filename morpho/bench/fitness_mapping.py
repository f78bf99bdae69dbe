"""Fitness gap of the Box2D mappings against the converged reference, on the real task.

Random genomes (uniform in the gene box, fixed seed) of the quadruped's experiments 1 and 3 and
of the caterpillar, 100 s trials. Ground truth: the reference engine at an internal step of
1/1920 s; a genome whose reference fitness at 1/480 s differs from it by more than 1e-3 is
*chaotic* (the reference has not converged on it) and is counted apart, never in the gaps.
The ground truth is cached in benchmarks/results/mapping_reference_truth.json.

For each Box2D setting: median, p90 and max |gap|, the share above 0.01 and 0.1, the mean signed
bias (engine - reference) over the non-chaotic genomes, and CPU seconds per trial.

    python -m morpho.bench.fitness_mapping                      # this tree's mappings
    python -m morpho.bench.fitness_mapping --tree OLD=/path     # also another tree, side by side
    python -m morpho.bench.fitness_mapping --tree x=.:b3-length # this tree with one fix undone
    python -m morpho.bench.fitness_mapping --sets fb-quadruped-exp1-random,...  # the sets of
        # `morpho bench fitness` (benchmarks/data/fitness) with that benchmark's cached truth

Results: benchmarks/results/mapping_fitness.csv (before/after at 1/120 s, 2 substeps),
mapping_ablation.csv (each fix undone), mapping_fitbench_sets.csv (the 379
non-chaotic genomes of `morpho bench fitness` at the candidate defaults; set "all" pooled).

Every tree, this one too, runs in a subprocess (this file run by its path, morpho imported from
that tree), interleaved setting by setting with this tree, so that both see the same machine
load. Writes benchmarks/results/mapping_fitness.csv. Run from the checkout's root.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

#: bench.common.RESULTS and bench.fitness.DATA (this checkout's, morpho/bench/ is two levels below
#: it), not imported: this module imports morpho only inside its functions, after `_use_tree`
#: has chosen which tree's morpho that is.
THIS_TREE = Path(__file__).resolve().parents[2]
RESULTS = THIS_TREE / "benchmarks" / "results"
CACHE = RESULTS / "mapping_reference_truth.json"
#: Sets of `morpho bench fitness` (benchmarks/data/fitness) used with that benchmark's cached
#: truth (reference at 1/480, 1/1920, 1/7680 s): name -> its set file's stem.
FITBENCH_DATA = THIS_TREE / "benchmarks" / "data" / "fitness"
FITBENCH = {f"fb-{p.stem}": p.stem for p in sorted((FITBENCH_DATA / "truth").glob("*.csv"))}
SETS = {
    "quadruped-e1": ("quadruped", 1),
    "quadruped-e3": ("quadruped", 3),
    "caterpillar": ("caterpillar", None),
}
#: label -> (engine, dt, the engine's other settings fields)
SETTINGS: dict[str, tuple[str, float, dict[str, Any]]] = {
    "box2d3 1/120 2sub": ("box2d3", 1 / 120, {"substeps": 2}),
    "box2d3 1/120 4sub": ("box2d3", 1 / 120, {"substeps": 4}),
    "box2d3 1/240 2sub": ("box2d3", 1 / 240, {"substeps": 2}),
    "box2d3 1/240 4sub": ("box2d3", 1 / 240, {"substeps": 4}),
    "box2d3 1/480 2sub": ("box2d3", 1 / 480, {"substeps": 2}),
    # the default's substep (1/480 s) in half the calls
    "box2d3 1/60 8sub": ("box2d3", 1 / 60, {"substeps": 8}),
    "box2d 1/60 8/3": ("box2d", 1 / 60, {}),
    "box2d 1/120 8/3": ("box2d", 1 / 120, {}),
    "box2d 1/120 4/2": ("box2d", 1 / 120, {"velocity_iterations": 4, "position_iterations": 2}),
    "box2d 1/240 8/3": ("box2d", 1 / 240, {}),
    "box2d 1/480 8/3": ("box2d", 1 / 480, {}),
    "reference 1/120": ("reference", 1 / 120, {"max_step": 1 / 120}),
    "reference 1/240": ("reference", 1 / 120, {"max_step": 1 / 240}),
    "reference 1/480": ("reference", 1 / 120, {"max_step": 1 / 480}),
}


def genome_sets(n: int, seed: int) -> dict[str, tuple[Any, np.ndarray]]:
    """Set name -> (its morphology, its genomes)."""
    import morpho

    out: dict[str, tuple[Any, np.ndarray]] = {}
    for name, (robot, exp) in SETS.items():
        m = morpho.load(robot)
        if exp is not None:
            m = morpho.apply_experiment(m, exp)
        layout = morpho.GenomeLayout.of(m)
        rng = np.random.default_rng([seed, len(out)])
        out[name] = (m, rng.uniform(layout.low, layout.high, (n, layout.size)))
    for name, stem in FITBENCH.items():  # read by hand: an older tree has no morpho.bench.fitness
        data = json.loads((FITBENCH_DATA / "sets" / f"{stem}.json").read_text())
        m = morpho.load(data["morphology"])
        m = morpho.apply_experiment(m, data["experiment"]) if data["experiment"] else m
        rows = len(_fitbench_truth(stem)[0])
        out[name] = (m, np.array(data["genomes"], dtype=float)[:rows])
    return out


def _fitbench_truth(stem: str) -> tuple[list[float], list[float]]:
    """(truth, a stand-in "coarse" value that differs from it by 1 where chaotic) of a set of
    `morpho bench fitness`, from its cached truth CSV: a genome counts when its finest pair of
    reference steps (1/1920, 1/7680 s) agree, as that benchmark rules."""
    with open(FITBENCH_DATA / "truth" / f"{stem}.csv") as fh:
        rows = list(csv.DictReader(fh))
    ok = [
        r["chaotic"] == "False"
        and r["truth"] != "nan"
        and abs(float(r["truth_step"]) - 1 / 7680) < 1e-12
        for r in rows
    ]
    fine = [float(r["truth"]) if good else 0.0 for r, good in zip(rows, ok, strict=True)]
    return fine, [f + (not good) for f, good in zip(fine, ok, strict=True)]


def fitnesses(morphology, genomes: np.ndarray, engine: str, numerics) -> tuple[list[float], float]:
    """Fitness of every genome (one trial each, as the GA runs it) and CPU seconds per trial."""
    from morpho.evaluate import evaluate_genome
    from morpho.genome import GenomeLayout
    from morpho.trial import TrialSettings

    layout = GenomeLayout.of(morphology)
    settings = TrialSettings(engine=engine, numerics=numerics)
    terms = tuple(morphology.environment.fitness)
    t0 = time.process_time()
    out = [evaluate_genome(morphology, layout, g, settings, terms).fitness for g in genomes]
    return out, (time.process_time() - t0) / len(genomes)


def reference_batch(morphology, genomes: np.ndarray, h: float) -> list[float]:
    """Reference fitness at internal step h, genomes integrated as batches of 10 (cheaper)."""
    from morpho.engines import ReferenceNumerics
    from morpho.fitness import score
    from morpho.genome import GenomeLayout
    from morpho.scene import build_scene
    from morpho.trial import TrialSettings, run_batch

    layout = GenomeLayout.of(morphology)
    settings = TrialSettings(engine="reference", numerics=ReferenceNumerics(dt=1 / 120, max_step=h))
    terms = tuple(morphology.environment.fitness)
    out = []
    for i in range(0, len(genomes), 10):
        scenes = [build_scene(morphology, layout.decode(g)) for g in genomes[i : i + 10]]
        for r in run_batch(scenes, settings.time_for(morphology), settings):
            out.append(score(r, terms)[0])
    return out


def ground_truth(n: int, seed: int) -> dict[str, dict[str, list[float]]]:
    out = _own_truth(n, seed)
    for name, stem in FITBENCH.items():
        fine, coarse = _fitbench_truth(stem)
        out[name] = {"fine": fine, "coarse": coarse}
    return out


def _own_truth(n: int, seed: int) -> dict[str, dict[str, list[float]]]:
    key = f"n={n} seed={seed}"
    cache = json.loads(CACHE.read_text()) if CACHE.exists() else {}
    if key not in cache:
        cache[key] = {}
        for name, (m, genomes) in genome_sets(n, seed).items():
            if name in FITBENCH:
                continue
            t0 = time.time()
            fine = reference_batch(m, genomes, 1 / 1920)
            coarse = reference_batch(m, genomes, 1 / 480)
            cache[key][name] = {"fine": fine, "coarse": coarse}
            print(f"reference {name}: {time.time() - t0:.0f} s", file=sys.stderr)
        RESULTS.mkdir(exist_ok=True)
        CACHE.write_text(json.dumps(cache, indent=1))
    return cache[key]


def _use_tree(path: str | None) -> None:
    """Import morpho from `path` (ahead of an editable install's finder)."""
    if path:
        sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in str(f)]
        sys.path.insert(0, path)


def _ablate(names: str) -> None:
    """Undo one fix of this tree's mappings (to measure what it does)."""
    import math

    from morpho.engines import box2d, box2d3

    for name in filter(None, names.split(",")):
        if name == "b3-nocomp":  # 3.1: the file's damping ratio as it is

            def as_given(
                zeta: float, omega: float, h: float, alpha: float = 1.0
            ) -> tuple[float, float]:
                return zeta, zeta

            box2d3.soft_damping_ratio = as_given
        elif name == "b3-length":  # 3.1: muscles driven by setting the joint length

            def advance(self, n_steps, rest_lengths=None):
                for row in rest_lengths.tolist() if rest_lengths is not None else [None] * n_steps:
                    for joint, length in zip(self._driven, row or (), strict=False):
                        joint.max_motor_force = 0.0
                        joint.length = length
                    self._step_call(*self._step_args)

            box2d3.Box2D3World.advance = advance  # type: ignore[method-assign]
        elif name == "b23-clip":  # 2.3: compensation clipped at c' >= 0 (version 0.1)

            def clipped(k, c, m, dt, alpha=1.0, old=box2d.soft_joint):
                p, _ = old(k, c, m, dt, alpha)
                p["dampingRatio"] = max(p["dampingRatio"], 0.0)
                return p, 0.0

            box2d.soft_joint = clipped
        elif name == "b23-noskin":  # 2.3: circles of the model radius
            box2d.CONTACT_SKIN = 0.0
        else:
            raise SystemExit(f"unknown ablation {name}")
    del math


def converged(truth: dict[str, list[float]]) -> np.ndarray:
    """Genomes on which the reference has converged (1/480 s and 1/1920 s agree to 1e-3)."""
    return np.abs(np.array(truth["fine"]) - np.array(truth["coarse"])) <= 1e-3


def worker(n: int, seed: int, label: str, sets: list[str]) -> None:
    """One setting on the converged genomes of `sets`, in this process's morpho: JSON on
    stdout (NaN for the chaotic genomes, which are not run)."""
    from morpho.engines import numerics_class

    _ablate(os.environ.get("MORPHO_ABLATE", ""))
    truth = ground_truth(n, seed)
    engine, dt, extra = SETTINGS[label]
    out = {}
    for name, (m, genomes) in genome_sets(n, seed).items():
        if name not in sets:
            continue
        ok = converged(truth[name])
        if not ok.any():
            continue
        f, cpu = fitnesses(m, genomes[ok], engine, numerics_class(engine)(dt=dt, **extra))
        full = np.full(len(genomes), np.nan)
        full[ok] = f
        out[name] = {"fitness": full.tolist(), "cpu": cpu}
    print(json.dumps(out))


def stats(f: np.ndarray, ref: np.ndarray, ok: np.ndarray) -> dict[str, float]:
    gap = (f - ref)[ok]
    a = np.abs(gap)
    return {
        "median": float(np.median(a)),
        "p90": float(np.quantile(a, 0.9)),
        "max": float(a.max()),
        "share>0.01": float(np.mean(a > 0.01)),
        "share>0.1": float(np.mean(a > 0.1)),
        "bias": float(gap.mean()),
    }


def _named_tree(given: str) -> tuple[str, str]:
    """NAME=PATH -> (NAME, PATH)."""
    name, _, path = given.partition("=")
    if not path:
        raise SystemExit(f"--tree {given!r}: expected NAME=PATH")
    return name, path


def _path_ablation(given: str) -> tuple[str, str]:
    """PATH[:ablation,...] -> (PATH, ablations)."""
    path, _, ablate = given.partition(":")
    return path, ablate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=50)
    p.add_argument("--seed", type=int, default=11)
    p.add_argument("--tree", action="append", default=[], help="NAME=PATH of another morpho tree")
    p.add_argument("--settings", default=",".join(SETTINGS), help="comma-separated labels")
    p.add_argument("--out", default=str(RESULTS / "mapping_fitness.csv"))
    p.add_argument(
        "--sets",
        default=",".join(SETS),
        help="comma-separated set names (fb-*: sets of morpho bench fitness)",
    )
    p.add_argument("--worker", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.worker:
        _use_tree(os.environ.get("MORPHO_TREE"))
        return worker(a.n, a.seed, a.worker, a.sets.split(","))
    truth = ground_truth(a.n, a.seed)
    named = [("this", str(THIS_TREE))] + [_named_tree(t) for t in a.tree]
    # NAME=PATH:ablation,... runs that tree with some fixes undone
    trees = [(t, *_path_ablation(p)) for t, p in named]
    rows = []
    for label in a.settings.split(","):
        for tree, path, ablate in trees:
            env = dict(os.environ, MORPHO_TREE=path, MORPHO_ABLATE=ablate)
            cmd = [sys.executable, __file__, "--n", str(a.n), "--seed", str(a.seed)]
            cmd += ["--sets", a.sets, "--worker", label]
            res = json.loads(
                subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
            )
            pooled: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
            cpu = []
            for name, r in res.items():
                fine, ok = np.array(truth[name]["fine"]), converged(truth[name])
                pooled.append((np.array(r["fitness"]), fine, ok))
                cpu += [r["cpu"]] * int(ok.sum())
                row = {"tree": tree, "set": name, "setting": label, "chaotic": int((~ok).sum())}
                row |= stats(np.array(r["fitness"]), fine, ok) | {"cpu_s": r["cpu"]}
                rows.append(row)
                print(
                    f"{tree:6} {name:13} {label:18} med {row['median']:.4f} p90 {row['p90']:.4f} "
                    f"max {row['max']:.3f} >.01 {row['share>0.01']:.2f} >.1 {row['share>0.1']:.2f} "
                    f"bias {row['bias']:+.4f} cpu {row['cpu_s']:.3f} s (chaotic {row['chaotic']})",
                    flush=True,
                )
            if len(pooled) > 1:
                f, fine, ok = (np.concatenate(a) for a in zip(*pooled, strict=True))
                row = {"tree": tree, "set": "all", "setting": label, "chaotic": int((~ok).sum())}
                row |= stats(f, fine, ok) | {"cpu_s": float(np.mean(cpu))}
                rows.append(row)
                print(
                    f"{tree:6} all ({int(ok.sum())}) {label:18} "
                    + " ".join(
                        f"{k} {row[k]:.4f}"
                        for k in (
                            "median",
                            "p90",
                            "max",
                            "share>0.01",
                            "share>0.1",
                            "bias",
                            "cpu_s",
                        )
                    ),
                    flush=True,
                )
    with open(a.out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
