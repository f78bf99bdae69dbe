"""Lane compaction measured: CPU time of whole trials on this code's kernels against those of
commit PARENT (the code before lane compaction, its four kernel files loaded from git as a
package of their own), the same batches alternated in one process (thread CPU time, median of
--rounds). Results and the TrialResult fields that decide a fitness must be equal.

    python -m morpho.bench.lanes_speed [--engines euler,reference] [--sizes 25,100] [--rounds 3]
    writes benchmarks/results/lanes_speed.csv (per engine, set, batch size: CPU s of both,
    their ratio, identical, the 1-minute load)

An engine named NAME-periodic runs with the periodic shortcut on. Run from the checkout's root
(git reads PARENT's kernels).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from morpho.bench.common import RESULTS, load_average, source_at, write_csv
from morpho.bench.fitness import DATA, load_sets
from morpho.engines import euler as euler_mod
from morpho.engines import reference as ref_mod
from morpho.engines.euler import EulerBatch
from morpho.engines.reference import ReferenceBatch
from morpho.genome import GenomeLayout
from morpho.scene import build_scene
from morpho.trial import TrialResult, TrialSettings, run_batch

PARENT = "46869c5"
KERNEL_FILES = ("_reference_kernel.py", "_euler_kernel.py", "_monitor_kernel.py", "compile.py")
SETS = ["quadruped-exp3-random", "quadruped-exp3-s1-g100p100-final"]
#: (euler, reference) batch classes. The engines build `euler_mod.EulerBatch` and
#: `ref_mod.ReferenceBatch`, looked up in their modules at each build: `use` replaces them there.
Batches = tuple[type[EulerBatch], type[ReferenceBatch]]
#: This code's (the names imported above stay bound to them).
NEW: Batches = (EulerBatch, ReferenceBatch)


def parent_batches(commit: str = PARENT) -> Batches:
    """(euler, reference) batch classes on the kernels of `commit` (package parent_engines in a
    fixed folder, so that numba's cache is reused), with the start state as that commit's kernel
    builds it (its workspace takes the sizes, not the model)."""
    folder = Path("/tmp/morpho-parent-kernels") / commit
    (folder / "parent_engines").mkdir(parents=True, exist_ok=True)
    for f in KERNEL_FILES:
        source = source_at(commit, f"morpho/engines/{f}")
        path = folder / "parent_engines" / f
        if not path.exists() or path.read_text() != source:
            path.write_text(source)
    (folder / "parent_engines" / "__init__.py").write_text("")
    sys.path.insert(0, str(folder))

    def parent_start_state(self, x, v, contact, slide, lanes):  # noqa: ANN001, ANN202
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

    class ParentEuler(EulerBatch):
        kernel_module = "parent_engines._euler_kernel"
        label = "parent euler"
        _start_state = parent_start_state

    class ParentReference(ReferenceBatch):
        kernel_module = "parent_engines._reference_kernel"
        label = "parent reference"
        _start_state = parent_start_state

    return ParentEuler, ParentReference


def use(batches: Batches) -> None:
    """The engines build (euler, reference) `batches` from now on."""
    euler_mod.EulerBatch, ref_mod.ReferenceBatch = batches  # type: ignore[misc]


def decisive(r: TrialResult) -> tuple:
    """The fields of a trial that decide its fitness (and whether the shortcut was taken)."""
    return (
        r.steps,
        r.final_com,
        r.max_com_height,
        r.min_goal_distance,
        r.goal_time,
        r.blowup,
        r.periodic_from,
    )


def measure(engine: str, name: str, size: int, rounds: int, parent: Batches) -> dict:
    """One row: the first `size` genomes of set `name` on `engine`, parent and lanes alternated."""
    kernels = {"parent": parent, "lanes": NEW}
    settings = TrialSettings(
        engine=engine.split("-")[0], periodic=True if engine.endswith("-periodic") else None
    )
    gset = next(iter(load_sets(DATA, [name])))
    robot = gset.robot()
    layout = GenomeLayout.of(robot)
    scenes = [build_scene(robot, layout.decode(g)) for g in gset.genomes[:size]]
    tt = robot.environment.trial_time
    times: dict[str, list[float]] = {"parent": [], "lanes": []}
    results = {}
    for which in kernels:  # warm-up / compile
        use(kernels[which])
        results[which] = run_batch(scenes, tt, settings)
    same = [decisive(r) for r in results["parent"]] == [decisive(r) for r in results["lanes"]]
    loads = []
    for k in range(rounds):
        for which in ("parent", "lanes") if k % 2 == 0 else ("lanes", "parent"):
            use(kernels[which])
            t0 = time.thread_time()
            run_batch(scenes, tt, settings)
            times[which].append(time.thread_time() - t0)
        loads.append(load_average())
    use(kernels["lanes"])
    full = len(scenes) * round(tt * 120)
    simulated = sum(r.steps for r in results["lanes"])
    return dict(
        engine=engine,
        set=name,
        robots=size,
        parent_s=statistics.median(times["parent"]),
        lanes_s=statistics.median(times["lanes"]),
        speedup=statistics.median(times["parent"]) / statistics.median(times["lanes"]),
        steps_simulated_share=simulated / full,
        identical=same,
        load=f"{min(loads):.1f}-{max(loads):.1f}",
        rounds=rounds,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--engines", default="euler", help="comma-separated (NAME-periodic: shortcut)")
    ap.add_argument("--sizes", default="25,100", help="comma-separated batch sizes")
    ap.add_argument("--out", type=Path, default=RESULTS / "lanes_speed.csv")
    a = ap.parse_args()
    parent = parent_batches()
    rows = []
    for engine in a.engines.split(","):
        for name in SETS:
            for size in map(int, a.sizes.split(",")):
                rows.append(measure(engine, name, size, a.rounds, parent))
                print(rows[-1], flush=True)
    write_csv(a.out, rows)


if __name__ == "__main__":
    main()
