"""Lane compaction measured: CPU time of whole trials on this code's kernels against those of
commit PARENT (the code before lane compaction, its four kernel files loaded from git as a
package of their own), the same batches alternated in one process (thread CPU time, median of
--rounds). Results and the TrialResult fields that decide a fitness must be equal.

    python benchmarks/lanes_speed.py [--engines euler,reference] [--sizes 25,100] [--rounds 3]
    writes benchmarks/results/lanes_speed.csv (per engine, set, batch size: CPU s of both,
    their ratio, identical, the 1-minute load)
"""

import argparse
import csv
import statistics
import subprocess
import sys
import time
from pathlib import Path

PARENT = "46869c5"
pkg = Path("/tmp/morpho-parent-kernels") / PARENT
(pkg / "parent_engines").mkdir(parents=True, exist_ok=True)
for f in ("_reference_kernel.py", "_euler_kernel.py", "_monitor_kernel.py", "compile.py"):
    src = subprocess.run(
        ["git", "show", f"{PARENT}:morpho/engines/{f}"], check=True, capture_output=True, text=True
    ).stdout
    p = pkg / "parent_engines" / f
    if not p.exists() or p.read_text() != src:
        p.write_text(src)
(pkg / "parent_engines" / "__init__.py").write_text("")
sys.path.insert(0, str(pkg))

from morpho.bench.common import load_average  # noqa: E402 (after the path insert)
from morpho.bench.fitness import DATA, load_sets  # noqa: E402 (after the path insert)
from morpho.engines import euler as euler_mod  # noqa: E402 (after the path insert)
from morpho.engines import reference as ref_mod  # noqa: E402 (after the path insert)
from morpho.genome import GenomeLayout  # noqa: E402 (after the path insert)
from morpho.scene import build_scene  # noqa: E402 (after the path insert)
from morpho.trial import TrialSettings, run_batch  # noqa: E402 (after the path insert)

NewEuler, NewRef = euler_mod.EulerBatch, ref_mod.ReferenceBatch


def parent_start_state(self, x, v, contact, slide, lanes):
    kernel, model = self._kernel, self._model
    B, n, _ = x.shape
    return kernel.State(
        x=x,
        v=v,
        contact=contact,
        slide=slide,
        turn=kernel.turn(model.period, self._turn_time()),
        **kernel.workspace(B, n, len(model.edge_i), len(model.muscle_phi), lanes),
    )


class ParentEuler(NewEuler):
    kernel_module = "parent_engines._euler_kernel"
    label = "parent euler"
    _start_state = parent_start_state


class ParentRef(NewRef):
    kernel_module = "parent_engines._reference_kernel"
    label = "parent reference"
    _start_state = parent_start_state


def use(which):
    euler_mod.EulerBatch = ParentEuler if which == "parent" else NewEuler
    ref_mod.ReferenceBatch = ParentRef if which == "parent" else NewRef


ap = argparse.ArgumentParser()
ap.add_argument("--rounds", type=int, default=3)
ap.add_argument("--engines", default="euler")
ap.add_argument("--sizes", default="25,100")
ap.add_argument("--out", default="benchmarks/results/lanes_speed.csv")
a = ap.parse_args()
SETS = ["quadruped-exp3-random", "quadruped-exp3-s1-g100p100-final"]
sets = {s.name: s for s in load_sets(DATA, SETS)}
rows = []
for engine in a.engines.split(","):
    settings = TrialSettings(
        engine=engine.split("-")[0], periodic=True if engine.endswith("-periodic") else None
    )
    for name in SETS:
        gset = sets[name]
        robot = gset.robot()
        layout = GenomeLayout.of(robot)
        for size in map(int, a.sizes.split(",")):
            scenes = [build_scene(robot, layout.decode(g)) for g in gset.genomes[:size]]
            tt = robot.environment.trial_time
            times = {"parent": [], "lanes": []}
            results = {}
            for which in ("parent", "lanes"):  # warm-up / compile
                use(which)
                results[which] = run_batch(scenes, tt, settings)
            same = all(
                p == q
                for p, q in zip(  # noqa: B905
                    [
                        (
                            r.steps,
                            r.final_com,
                            r.max_com_height,
                            r.min_goal_distance,
                            r.goal_time,
                            r.blowup,
                            r.periodic_from,
                        )
                        for r in results["parent"]
                    ],
                    [
                        (
                            r.steps,
                            r.final_com,
                            r.max_com_height,
                            r.min_goal_distance,
                            r.goal_time,
                            r.blowup,
                            r.periodic_from,
                        )
                        for r in results["lanes"]
                    ],
                )
            )
            loads = []
            for k in range(a.rounds):
                order = ("parent", "lanes") if k % 2 == 0 else ("lanes", "parent")
                for which in order:
                    use(which)
                    t0 = time.thread_time()
                    run_batch(scenes, tt, settings)
                    times[which].append(time.thread_time() - t0)
                loads.append(load_average())
            full = len(scenes) * round(tt * 120)
            simulated = sum(r.steps for r in results["lanes"])
            row = dict(
                engine=engine,
                set=name,
                robots=size,
                parent_s=statistics.median(times["parent"]),
                lanes_s=statistics.median(times["lanes"]),
                speedup=statistics.median(times["parent"]) / statistics.median(times["lanes"]),
                steps_simulated_share=simulated / full,
                identical=same,
                load=f"{min(loads):.1f}-{max(loads):.1f}",
                rounds=a.rounds,
            )
            rows.append(row)
            print(row, flush=True)
with open(a.out, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
