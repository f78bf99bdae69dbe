"""The trial monitor compiled (numba), for kernels that run a whole trial in one call.

`sample` does for one robot what `morpho.trial.TrialMonitor.update` does at a sample (the same
tests in the same order: record, field box, stretch, centre of mass, highest centre of mass,
goal), on the arrays of a `Watch` (`morpho.engines.monitoring`), so that a compiled engine can
step and sample a whole batch with no Python per sample.
"""

from __future__ import annotations

import math

from .compile import JIT_OPTIONS, choose_cache_dir

choose_cache_dir()  # before numba reads its configuration

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

__all__ = ["sample"]

# Blow-up codes (`morpho.engines.monitoring.BLOWUPS`): 0 none.
NON_FINITE, LEFT_FIELD, STRETCH = 1, 2, 3


@njit(**JIT_OPTIONS)
def sample(watch, b: int, step: int, x: np.ndarray) -> None:
    """Sample robot b's positions x[b] (x: (B, n, 2) [m]) after `step` steps into `watch`."""
    n = x.shape[1]
    watch.steps[b] = step
    if watch.frames.shape[0] > 0:
        k = watch.n_frames[b]
        for i in range(n):
            watch.frames[k, b, i, 0] = x[b, i, 0]
            watch.frames[k, b, i, 1] = x[b, i, 1]
        watch.n_frames[b] = k + 1
    finite = True
    x0, y0, x1, y1 = math.inf, math.inf, -math.inf, -math.inf
    for i in range(n):
        px, py = x[b, i, 0], x[b, i, 1]
        if not (math.isfinite(px) and math.isfinite(py)):
            finite = False
        x0, x1 = min(x0, px), max(x1, px)
        y0, y1 = min(y0, py), max(y1, py)
    box = watch.bounds[b]  # lo_x, lo_y, hi_x, hi_y
    if not finite or not (x0 >= box[0] and y0 >= box[1] and x1 <= box[2] and y1 <= box[3]):
        watch.blowup[b] = NON_FINITE if not finite else LEFT_FIELD
        watch.running[b] = False
        return
    if (x1 - x0) ** 2 + (y1 - y0) ** 2 > watch.box_limit_sq[b]:
        edge_i, edge_j, limit = watch.edge_i, watch.edge_j, watch.stretch_sq[b]
        for e in range(edge_i.shape[0]):
            dx = x[b, edge_j[e], 0] - x[b, edge_i[e], 0]
            dy = x[b, edge_j[e], 1] - x[b, edge_i[e], 1]
            if dx * dx + dy * dy > limit[e]:
                watch.blowup[b] = STRETCH
                watch.running[b] = False
                return
    cx, cy = 0.0, 0.0
    for i in range(n):
        cx += watch.weights[b, i] * x[b, i, 0]
        cy += watch.weights[b, i] * x[b, i, 1]
    watch.com[b, 0], watch.com[b, 1] = cx, cy
    watch.max_height[b] = max(watch.max_height[b], cy)
    goal = watch.goal[b]  # x_min, x_max, y_min, y_max
    dx = max(goal[0] - cx, 0.0, cx - goal[1])
    dy = max(goal[2] - cy, 0.0, cy - goal[3])
    distance = math.hypot(dx, dy)
    watch.min_distance[b] = min(watch.min_distance[b], distance)
    if distance == 0.0:
        watch.goal_step[b] = step
        watch.running[b] = False
