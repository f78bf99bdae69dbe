"""The trial monitor compiled (numba), for kernels that run a whole trial in one call.

`sample` does for one robot what `morpho.trial.TrialMonitor.update` does at a sample (the same
tests in the same order: record, field box, stretch, centre of mass, highest centre of mass,
goal), on the arrays of a `Watch` (`morpho.engines.monitoring`), so that a compiled engine can
step and sample a whole batch with no Python per sample. `check` is the periodic shortcut's
state comparison (`morpho.trial.Periodic.read` in numpy; docs/physics.md, "The periodic
shortcut"): the same tests in the same order.
"""

from __future__ import annotations

import math

from .compile import JIT_OPTIONS, choose_cache_dir

choose_cache_dir()  # before numba reads its configuration

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

__all__ = ["check", "sample"]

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
        return
    if watch.n_knots[b] > 0:  # a check has been made: the period's sampled path
        _knot(watch, b, float(step), x[b])


@njit(**JIT_OPTIONS)
def _knot(watch, b: int, time: float, x: np.ndarray) -> None:
    """Append a knot (time [outer steps], centre of mass, bounding box of x (n, 2)) to robot
    b's period path; a path that outgrows its room ends the robot's checks."""
    k = watch.n_knots[b]
    if k >= watch.knots.shape[1]:
        watch.next_check[b] = -1
        watch.n_knots[b] = 0
        return
    cx, cy = 0.0, 0.0
    x0, y0, x1, y1 = math.inf, math.inf, -math.inf, -math.inf
    for i in range(x.shape[0]):
        px, py = x[i, 0], x[i, 1]
        cx += watch.weights[b, i] * px
        cy += watch.weights[b, i] * py
        x0, x1 = min(x0, px), max(x1, px)
        y0, y1 = min(y0, py), max(y1, py)
    row = watch.knots[b, k]
    row[0], row[1], row[2], row[3], row[4], row[5], row[6] = time, cx, cy, x0, y0, x1, y1
    watch.n_knots[b] = k + 1


#: Fractions of a step below which a check time counts as a whole step.
WHOLE = 1e-9


@njit(**JIT_OPTIONS)
def check(watch, b: int, step: int, n_steps: int, x, v, contact, slide) -> None:
    """Robot b's periodicity check after `step` of `n_steps` outer steps (x, v (B, n, 2),
    contact, slide (B, n): the state). Check k is at time k P (P = check_period outer steps);
    when k P is not a whole step, the state at it is interpolated linearly between the steps
    floor(k P) (kept in pre_x, pre_v at the first of the two reads) and floor(k P) + 1. The
    state repeats when the contact modes are those of check k - 1, every position (x relative
    to the centre of mass's translation) and velocity is within `tolerance` of check k - 1's,
    and the translation changed from the period before by so little that over the periods
    left it adds up to at most `tolerance[2]`: the robot then stops (running False,
    repeat_step, shift); otherwise the state becomes the new snapshot."""
    P = watch.check_period[b]
    k = watch.checks[b] + 1
    target = k * P
    whole = math.floor(target + WHOLE)
    frac = target - whole
    n = x.shape[1]
    if frac > WHOLE and step == whole:  # the step before the check time: keep it
        for i in range(n):
            for d in range(2):
                watch.pre_x[b, i, d] = x[b, i, d]
                watch.pre_v[b, i, d] = v[b, i, d]
        watch.next_check[b] = whole + 1
        return
    xi, vi = watch.pre_x[b], watch.pre_v[b]  # the state at k P, in place of the kept step
    if frac > WHOLE:
        for i in range(n):
            for d in range(2):
                xi[i, d] += frac * (x[b, i, d] - xi[i, d])
                vi[i, d] += frac * (v[b, i, d] - vi[i, d])
    else:
        for i in range(n):
            for d in range(2):
                xi[i, d], vi[i, d] = x[b, i, d], v[b, i, d]
    left = (n_steps - step) / P  # periods left
    if watch.n_knots[b] > 0 and _repeats(watch, b, xi, vi, contact[b], slide[b], k, left):
        _knot(watch, b, target, xi)
        watch.repeat_step[b] = step
        watch.running[b] = False
        return
    for i in range(n):
        watch.snap_contact[b, i], watch.snap_slide[b, i] = contact[b, i], slide[b, i]
        for d in range(2):
            watch.snap_x[b, i, d], watch.snap_v[b, i, d] = xi[i, d], vi[i, d]
    watch.n_knots[b] = 0
    _knot(watch, b, target, xi)
    watch.checks[b] = k
    watch.next_check[b] = math.floor((k + 1) * P + WHOLE)


@njit(**JIT_OPTIONS)
def _repeats(watch, b: int, xi, vi, contact, slide, k: int, left: float) -> bool:
    """Whether the state (xi, vi (n, 2), contact, slide (n,)) at check k repeats robot b's
    snapshot within `tolerance`, relative to the translation of the centre of mass along x
    (shift[b]: kept for the next check), with `left` periods left."""
    n = xi.shape[0]
    shift = 0.0
    for i in range(n):
        shift += watch.weights[b, i] * (xi[i, 0] - watch.snap_x[b, i, 0])
    drift = abs(shift - watch.shift[b]) * left
    watch.shift[b] = shift
    if k < 3 or not drift <= watch.tolerance[2]:  # two translations are needed to compare
        return False
    for i in range(n):
        if contact[i] != watch.snap_contact[b, i] or slide[i] != watch.snap_slide[b, i]:
            return False
    position, velocity = watch.tolerance[0], watch.tolerance[1]
    for i in range(n):
        if not (
            abs(xi[i, 0] - watch.snap_x[b, i, 0] - shift) <= position
            and abs(xi[i, 1] - watch.snap_x[b, i, 1]) <= position
            and abs(vi[i, 0] - watch.snap_v[b, i, 0]) <= velocity
            and abs(vi[i, 1] - watch.snap_v[b, i, 1]) <= velocity
        ):
            return False
    return True
