"""The per-call lane copy (in and out, parameters included) measured inside numba, against one
sample interval's internal steps, 100 robots, both kernels.

    python -m morpho.bench.lanes_copy    # writes benchmarks/results/lanes_copy.csv
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

from morpho.bench.common import RESULTS, load_average, write_csv
from morpho.bench.fitness import DATA, load_sets
from morpho.engines import _reference_kernel as rk
from morpho.engines import get_engine
from morpho.engines.reference import ReferenceBatch
from morpho.genome import GenomeLayout
from morpho.scene import build_scene
from morpho.trial import TrialSettings


def compiled_copies() -> Callable:
    """copies(model, state, na, k): k times, group 0's first `na` robots copied into its lanes
    and back (`lane_model`, `load_lanes`, `store_lanes`), compiled."""
    from numba import njit

    @njit
    def copies(model, state, na, k):  # noqa: ANN001, ANN202
        for _ in range(k):
            n, m = model.masses.shape[0], model.muscle_phi.shape[0]
            w = state.work[0, : 2 * 2 * n * na].reshape(2, 2, n, na)
            contact = state.lane_contact[0, : n * na].reshape(n, na)
            slide = state.lane_slide[0, : n * na].reshape(n, na)
            wave = state.lane_wave[0, : 2 * m * na].reshape(2, m, na)
            lane, turn = rk.lane_model(model, state, 0, na)
            rk.load_lanes(model, state, 0, na, lane, turn, w[0], w[1], contact, slide, wave)
            rk.store_lanes(state, 0, na, w[0], w[1], contact, slide, wave)

    return copies


def measure(engine: str, robots: int, repeats: int, copies: Callable) -> dict:
    """One row: µs of a copy of `robots` robots against µs of one sample interval's steps."""
    gset = next(iter(load_sets(DATA, ["quadruped-exp3-random"])))
    robot = gset.robot()
    layout = GenomeLayout.of(robot)
    scenes = [build_scene(robot, layout.decode(g)) for g in gset.genomes[:robots]]
    world = get_engine(engine).build(scenes, TrialSettings(engine=engine).numerics)
    assert isinstance(world, ReferenceBatch)  # euler's batch is one too: the same lanes
    world.advance(120)
    k, st, m = world._kernel, world._state, world._model
    copies(m, st, robots, 1)
    t0 = time.thread_time()
    copies(m, st, robots, repeats)
    copy = (time.thread_time() - t0) / repeats
    steps = world.n_sub * 12
    t0 = time.thread_time()
    for r in range(20):
        k.advance_serial(m, st, 1024 + r * steps, steps, world.h)
    interval = (time.thread_time() - t0) / 20
    return dict(
        engine=engine,
        robots=robots,
        copy_us=round(copy * 1e6, 2),
        interval_us=round(interval * 1e6, 1),
        internal_steps=steps,
        copy_share=round(copy / interval, 4),
        load=f"{load_average():.1f}",
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=2000, help="copies timed")
    ap.add_argument("--out", type=Path, default=RESULTS / "lanes_copy.csv")
    a = ap.parse_args()
    copies = compiled_copies()
    rows = []
    for engine in ("euler", "reference"):
        rows.append(measure(engine, a.robots, a.repeats, copies))
        print(rows[-1], flush=True)
    write_csv(a.out, rows)


if __name__ == "__main__":
    main()
