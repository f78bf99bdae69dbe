"""The periodic shortcut measured: its fitness error and its speed-up (issue 21, item 3).

Every genome set of `morpho bench fitness` (`benchmarks/data/fitness/sets/`: genomes drawn over
the whole gene box, per-generation champions and the final populations of evolved runs, and the
contact-floor picks), the first `--limit` genomes of each, scored as `morpho evolve` scores them
(the experiment's trial time and fitness terms, state sampled every 0.1 s) on each engine at its
default settings, twice in this process: the shortcut off (every trial simulated to its end) and
on, the same batch of `--batch` genomes one after the other (one world or one kernel call per
batch, as `morpho evolve` builds them), so that the CPU-time ratio is measured side by side.
The fitness error |on - off| does not depend on the machine's load; the speed-up is the ratio
of the two CPU times of the same batches (the 1-minute load is written beside it).

Per trial (`periodic_trials.csv.gz`): engine, tolerance label, set, kind, genome, both fitnesses,
the error, whether and when the trial was shortened, the simulated time of both. Per engine,
tolerance and pool (`periodic.csv`): trials, median, p90 and max error, share of errors above
0.001 and 0.01, share of trials shortened, share of simulated time saved, CPU seconds off and on
and their ratio; the pools are `all` (every set but the contact-floor picks), `random`,
`evolved` (champions and final populations), `final`, `champions` and `floor`. `--sweep` adds
tolerance variants (`VARIANTS`) on the first engine named, to show where the default tolerance
sits.

    python -m morpho.bench.periodic                                 # the committed table
    python -m morpho.bench.periodic --engines euler --sweep --limit 40 --label sweep
    python -m morpho.bench.periodic --engines euler --limit 4 --sets caterpillar-random  # a look
"""

from __future__ import annotations

import argparse
import gzip
import io
import time
from pathlib import Path

import numpy as np

from morpho import trial
from morpho.bench.common import RESULTS, load_average, write_csv
from morpho.bench.fitness import DATA, load_sets
from morpho.fitness import score
from morpho.genome import GenomeLayout
from morpho.scene import build_scene
from morpho.trial import TrialSettings, run_batch

OUT = RESULTS
#: Tolerance variants of `--sweep` (position [m], velocity [m/s], translation drift [m]), the
#: default first.
VARIANTS = {
    "default": trial.PERIODIC_TOLERANCE,
    "tight": (1e-4, 1e-3, 1e-3),
    "drift 3 mm": (1e-3, 1e-2, 3e-3),
    "no drift test": (1e-3, 1e-2, float("inf")),
    "loose": (3e-3, 3e-2, 3e-3),
}
POOLS = {
    "all": ("random", "champions", "final"),
    "random": ("random",),
    "evolved": ("champions", "final"),
    "final": ("final",),
    "champions": ("champions",),
    "floor": ("floor",),
}


def scored(scenes, robot, engine: str, periodic: bool) -> tuple[float, list]:
    """(CPU s, trial results) of one batch."""
    settings = TrialSettings(engine=engine, periodic=periodic)
    t0 = time.process_time()
    results = run_batch(scenes, settings.time_for(robot), settings)
    return time.process_time() - t0, results


def measure(engine: str, label: str, tolerance, sets, batch: int) -> list[dict]:
    """Per-trial rows of one engine at one tolerance over the sets."""
    trial.PERIODIC_TOLERANCE = tolerance
    rows = []
    for gset in sets:
        robot = gset.robot()
        layout, terms = GenomeLayout.of(robot), tuple(robot.environment.fitness)
        run_batch([build_scene(robot)], 0.2, TrialSettings(engine=engine))  # compile, untimed
        for start in range(0, len(gset.genomes), batch):
            genomes = gset.genomes[start : start + batch]
            scenes = [build_scene(robot, layout.decode(g)) for g in genomes]
            cpu_off, full = scored(scenes, robot, engine, False)
            cpu_on, short = scored(scenes, robot, engine, True)
            for i, (a, b) in enumerate(zip(full, short, strict=True)):
                fa, fb = score(a, terms)[0], score(b, terms)[0]
                rows.append(
                    {
                        "engine": engine,
                        "tolerance": label,
                        "set": gset.name,
                        "kind": gset.kind,
                        "genome": start + i,
                        "fitness_full": fa,
                        "fitness_shortcut": fb,
                        "error": abs(fb - fa),
                        "shortened": int(b.periodic_from is not None),
                        "periodic_from": b.periodic_from if b.periodic_from is not None else "",
                        "periodic_period": b.periodic_period or "",
                        "simulated_full": a.duration,
                        "simulated_shortcut": (
                            b.periodic_from if b.periodic_from is not None else b.duration
                        ),
                        "blowup_full": a.blowup or "",
                        "blowup_shortcut": b.blowup or "",
                        "cpu_full": cpu_off / len(scenes),
                        "cpu_shortcut": cpu_on / len(scenes),
                        "load": load_average(),
                    }
                )
            print(
                f"{engine} {label} {gset.name} {start}: off {cpu_off:.2f} s, on {cpu_on:.2f} s, "
                f"shortened {sum(r.periodic_from is not None for r in short)}/{len(short)}",
                flush=True,
            )
    return rows


def summarise(rows: list[dict]) -> list[dict]:
    """Per engine, tolerance and pool: the error distribution, shortening and speed-up."""
    out = []
    keys = sorted({(r["engine"], r["tolerance"]) for r in rows}, key=str)
    for engine, label in keys:
        mine = [r for r in rows if r["engine"] == engine and r["tolerance"] == label]
        for pool, kinds in POOLS.items():
            part = [r for r in mine if r["kind"] in kinds]
            if not part:
                continue
            err = np.array([r["error"] for r in part])
            full = sum(r["simulated_full"] for r in part)
            simulated = sum(r["simulated_shortcut"] for r in part)
            cpu_full = sum(r["cpu_full"] for r in part)
            cpu_short = sum(r["cpu_shortcut"] for r in part)
            out.append(
                {
                    "engine": engine,
                    "tolerance": label,
                    "position_m": VARIANTS.get(label, trial.PERIODIC_TOLERANCE)[0],
                    "pool": pool,
                    "trials": len(part),
                    "median": float(np.median(err)),
                    "p90": float(np.quantile(err, 0.9)),
                    "max": float(err.max()),
                    "over_0.001": float(np.mean(err > 0.001)),
                    "over_0.01": float(np.mean(err > 0.01)),
                    "shortened": float(np.mean([r["shortened"] for r in part])),
                    "simulated_saved": 1.0 - simulated / full,
                    "cpu_full_s": cpu_full,
                    "cpu_shortcut_s": cpu_short,
                    "speedup": cpu_full / cpu_short,
                    "load_min": min(r["load"] for r in part),
                    "load_max": max(r["load"] for r in part),
                }
            )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--engines", default="euler,reference,box2d3")
    ap.add_argument("--limit", type=int, default=20, help="genomes per set")
    ap.add_argument("--batch", type=int, default=10, help="genomes per world / kernel call")
    ap.add_argument("--sets", default="", help="comma-separated set names (default: all)")
    ap.add_argument("--sweep", action="store_true", help="tolerance variants on the first engine")
    ap.add_argument("--label", default="", help="suffix of the output files")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    names = [n for n in args.sets.split(",") if n] or None
    sets = [s.head(args.limit) for s in load_sets(DATA, names)]
    engines = [e for e in args.engines.split(",") if e]
    rows: list[dict] = []
    for k, engine in enumerate(engines):
        variants = VARIANTS if args.sweep and k == 0 else {"default": trial.PERIODIC_TOLERANCE}
        for label, tolerance in variants.items():
            rows += measure(engine, label, tolerance, sets, args.batch)
    suffix = f"_{args.label}" if args.label else ""
    summary = summarise(rows)
    write_csv(args.out / f"periodic{suffix}.csv", summary)
    buffer = io.StringIO()
    keys = list(rows[0])
    buffer.write(",".join(keys) + "\n")
    for r in rows:
        buffer.write(",".join(str(r[k]) for k in keys) + "\n")
    path = args.out / f"periodic{suffix}_trials.csv.gz"
    path.write_bytes(gzip.compress(buffer.getvalue().encode(), mtime=0))
    for r in summary:
        if r["pool"] == "all":
            print(
                f"{r['engine']:9} {r['tolerance']:13} p90 {r['p90']:.2g} max {r['max']:.2g} "
                f"shortened {r['shortened']:.0%} saved {r['simulated_saved']:.0%} "
                f"speed-up {r['speedup']:.2f}x (load {r['load_min']:.1f}-{r['load_max']:.1f})"
            )


if __name__ == "__main__":
    main()
