"""The per-call lane copy (in and out, parameters included) measured inside numba, against one
sample interval's internal steps, 100 robots, both kernels.

    python benchmarks/lanes_copy.py    # writes benchmarks/results/lanes_copy.csv
"""

import csv
import time

from numba import njit

from morpho.bench.common import load_average
from morpho.bench.fitness import DATA, load_sets
from morpho.engines import _reference_kernel as rk
from morpho.engines import get_engine
from morpho.genome import GenomeLayout
from morpho.scene import build_scene
from morpho.trial import TrialSettings


@njit
def copies(model, state, na, k):
    for _ in range(k):
        n, m = model.masses.shape[0], model.muscle_phi.shape[0]
        w = state.work[0, : 2 * 2 * n * na].reshape(2, 2, n, na)
        contact = state.lane_contact[0, : n * na].reshape(n, na)
        slide = state.lane_slide[0, : n * na].reshape(n, na)
        wave = state.lane_wave[0, : 2 * m * na].reshape(2, m, na)
        lane, turn = rk.lane_model(model, state, 0, na)
        rk.load_lanes(model, state, 0, na, lane, turn, w[0], w[1], contact, slide, wave)
        rk.store_lanes(state, 0, na, w[0], w[1], contact, slide, wave)


gset = next(iter(load_sets(DATA, ["quadruped-exp3-random"])))
robot = gset.robot()
layout = GenomeLayout.of(robot)
scenes = [build_scene(robot, layout.decode(g)) for g in gset.genomes[:100]]
rows = []
for engine in ("euler", "reference"):
    world = get_engine(engine).build(scenes, TrialSettings(engine=engine).numerics)
    world.advance(120)
    k, st, m = world._kernel, world._state, world._model
    copies(m, st, 100, 1)
    t0 = time.thread_time()
    copies(m, st, 100, 2000)
    copy = (time.thread_time() - t0) / 2000
    steps = world.n_sub * 12
    t0 = time.thread_time()
    for r in range(20):
        k.advance_serial(m, st, 1024 + r * steps, steps, world.h)
    interval = (time.thread_time() - t0) / 20
    row = dict(
        engine=engine,
        robots=100,
        copy_us=round(copy * 1e6, 2),
        interval_us=round(interval * 1e6, 1),
        internal_steps=steps,
        copy_share=round(copy / interval, 4),
        load=f"{load_average():.1f}",
    )
    rows.append(row)
    print(row, flush=True)
with open("benchmarks/results/lanes_copy.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
