"""The euler engine's integrator, compiled with numba (imported only by `euler.py`).

Semi-implicit (symplectic) Euler with one force evaluation per step, on the reference's model
and its contact model (`_reference_kernel.floor_force` and `contact_events`, the same compiled
functions). Layout as in `_reference_kernel`: robots in lanes (the robot index last and
contiguous in every array of a group, so the innermost loops vectorise), groups of up to
`LANES` robots run one after the other (`advance_serial`, `run_serial`) or over numba's threads
(`advance_parallel`, `run_parallel`), nothing is allocated per step, and each call steps only
the robots of its lane map, copied with their parameters into the first lanes (lane
compaction, `_reference_kernel.load_lanes`): in a whole trial, the robots still running.

One step of h from t_n = n h (docs/reference.md, "The euler engine"):

    L_e = L0_e (1 + R_e A sin psi_e(t_n))         muscles, from the wave (sin, cos) of psi_e
    a_n = F(x_n, v_n, L) / m                      edges + weight - drag + floor (one evaluation)
    v_{n+1} = v_n + h a_n,   x_{n+1} = x_n + h v_{n+1}
    contact events on (x_n, v_n) -> (x_{n+1}, v_{n+1})        as the reference
    (sin, cos) psi_e(t_{n+1}) = rotation of (sin, cos) psi_e(t_n) by 2 pi h / T

The wave is set from sin and cos of psi = 2 pi fmod(t, T) / T - phi at every step that is a
multiple of `ANCHOR` (so its rounding drift is bounded, and a robot's arithmetic does not
depend on how its steps are split into calls) and rotated in between: no `sin` per step.
`run_serial`/`run_parallel` run whole trials with the monitor (`_monitor_kernel.sample`)
inside.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ._monitor_kernel import check, sample
from ._reference_kernel import (
    _JIT,
    ANCHOR,
    LANES,
    Model,
    State,
    all_lanes,
    anchor,
    contact_events,
    floor_force,
    lane_model,
    lane_workspace,
    load_lanes,
    muscle_lengths,
    rotate,
    running_lanes,
    store_lanes,
    turn,
)

__all__ = [
    "ANCHOR",
    "LANES",
    "Model",
    "State",
    "advance_parallel",
    "advance_serial",
    "run_parallel",
    "run_serial",
    "turn",
    "workspace",
]

#: Rows (each (2, n, W): x and y components) of a group's workspace.
N_ROWS = 5
# x, v and x1, v1 (the state at the start and the end of a step, alternately), the forces on
# the masses
X, V, X1, V1, F_ROW = 0, 1, 2, 3, 4


def workspace(model: Model, n_robots: int, lanes: int) -> dict:
    """`_reference_kernel.lane_workspace` of the euler kernel (`N_ROWS` rows, one row of rest
    lengths (e, W) a group)."""
    return lane_workspace(model, n_robots, lanes, N_ROWS, 1)


@njit(inline="always", **_JIT)
def _step(h, model, b0, nb, L, contact, slide, F, x, v, x1, v1) -> None:
    """One step of h [s] of the group's lanes from x, v to x1, v1 (2, n, na), F (2, n, na)
    zero on entry and on return, L the rest lengths (e, na); `model` the lanes' parameters
    (`lane_model`, b0 = 0: lane j's in column j)."""
    edge_i, edge_j = model.edge_i, model.edge_j
    k, c, drag, mu, m, weight = (
        model.stiffness,
        model.damping,
        model.drag,
        model.friction,
        model.masses,
        model.weight,
    )
    n, n_edges = m.shape[0], edge_i.shape[0]
    for e in range(n_edges):
        mi, mj = edge_i[e], edge_j[e]
        for j in range(nb):
            dx = x[0, mj, j] - x[0, mi, j]
            dy = x[1, mj, j] - x[1, mi, j]
            length = math.sqrt(dx * dx + dy * dy)
            ux = dx / length
            uy = dy / length
            rate = (v[0, mj, j] - v[0, mi, j]) * ux + (v[1, mj, j] - v[1, mi, j]) * uy
            tension = k[b0 + j] * (length - L[e, j]) + c[e, b0 + j] * rate
            pull_x = tension * ux
            pull_y = tension * uy
            F[0, mi, j] += pull_x
            F[1, mi, j] += pull_y
            F[0, mj, j] -= pull_x
            F[1, mj, j] -= pull_y
    # + weight - drag (+ the floor for a mass on it), a = F / m in F (slide and mu loaded in
    # every lane: no masked load)
    for i in range(n):
        for j in range(nb):
            b = b0 + j
            Fx = F[0, i, j] + weight[0, i, b] - drag[b] * v[0, i, j]
            Fy = F[1, i, j] + weight[1, i, b] - drag[b] * v[1, i, j]
            s, friction = slide[i, j], mu[b]
            if contact[i, j]:
                Fx, Fy = floor_force(Fx, Fy, s, friction)
            F[0, i, j] = Fx / m[i, b]
            F[1, i, j] = Fy / m[i, b]
    # v + h a, x + h (v + h a), F zeroed for the next step; a fixed mass keeps its x and v (a
    # select: every lane stores, no masked store)
    fixed = model.fixed
    for d in range(2):
        for i in range(n):
            for j in range(nb):
                xq, vq = x[d, i, j], v[d, i, j]
                velocity = vq + h * F[d, i, j]
                position = xq + h * velocity
                still = fixed[i, b0 + j]
                F[d, i, j] = 0.0
                v1[d, i, j] = vq if still else velocity
                x1[d, i, j] = xq if still else position
    contact_events(
        h,
        model.radii,
        model.floor,
        model.fixed,
        mu,
        model.restitution,
        model.restitution_threshold,
        b0,
        nb,
        x,
        v,
        x1,
        v1,
        contact,
        slide,
    )


@njit(**_JIT)
def _advance_group(
    model: Model, state: State, g: int, na: int, step0: int, n_steps: int, h: float
) -> None:
    """The na robots state.robots[g, :na] of group g, in lanes 0 .. na - 1: n_steps
    semi-implicit Euler steps of h [s] from step number step0."""
    n, n_edges = model.masses.shape[0], model.edge_i.shape[0]
    n_muscles = model.muscle_phi.shape[0]
    w = state.work[g, : N_ROWS * 2 * n * na].reshape(N_ROWS, 2, n, na)
    x, v, x1, v1, F = w[X], w[V], w[X1], w[V1], w[F_ROW]
    L = state.lengths[g, : n_edges * na].reshape(n_edges, na)
    contact = state.lane_contact[g, : n * na].reshape(n, na)
    slide = state.lane_slide[g, : n * na].reshape(n, na)
    wave = state.lane_wave[g, : 2 * n_muscles * na].reshape(2, n_muscles, na)
    lane, turn = lane_model(model, state, g, na)
    load_lanes(model, state, g, na, lane, turn, x, v, contact, slide, wave)
    b0, nb = np.uint64(0), np.uint64(na)  # lane j's parameters are in column j
    ns = lane.n_springs
    L0, RA, phi, T = lane.rest_lengths, lane.muscle_RA, lane.muscle_phi, lane.period
    F[:] = 0.0  # and each step leaves it zero
    for e in range(ns):
        for j in range(nb):
            L[e, j] = L0[e, j]
    flip = False
    for step in range(step0, step0 + n_steps):
        if step % ANCHOR == 0:
            anchor(phi, T, step * h, b0, nb, wave)
        muscle_lengths(L0, RA, ns, b0, nb, wave, L)
        # the state is in rows X, V at even steps of this call, in X1, V1 at odd ones: each
        # step reads one pair and writes the other (no copy of the step's start)
        if flip:
            _step(h, lane, b0, nb, L, contact, slide, F, x1, v1, x, v)
        else:
            _step(h, lane, b0, nb, L, contact, slide, F, x, v, x1, v1)
        flip = not flip
        rotate(turn, b0, nb, wave)
    if flip:
        x, v = x1, v1
    store_lanes(state, g, na, x, v, contact, slide, wave)


@njit(**_JIT)
def _advance_all(model: Model, state: State, g: int, step0: int, n_steps: int, h: float) -> None:
    """`_advance_group` of every robot of group g (a function of its own: the parallel loop's
    body is one call, as numba's parfors handle best)."""
    _advance_group(model, state, g, all_lanes(state, g), step0, n_steps, h)


@njit(**_JIT)
def advance_serial(model: Model, state: State, step0: int, n_steps: int, h: float) -> None:
    """n_steps steps of every robot, one group after the other on the calling thread."""
    for g in range(state.robots.shape[0]):
        _advance_all(model, state, g, step0, n_steps, h)


@njit(parallel=True, **_JIT)
def advance_parallel(model: Model, state: State, step0: int, n_steps: int, h: float) -> None:
    """n_steps steps of every robot, the groups split over numba's threads."""
    for g in prange(state.robots.shape[0]):
        _advance_all(model, state, g, step0, n_steps, h)


@njit(**_JIT)
def _run_group(model, state, watch, g, n_sub, n_steps, every, h) -> None:
    """Group g's trials: n_steps outer steps of n_sub internal steps of h [s] from the start,
    sampled every `every` outer steps and checked at each robot's whole periods (the periodic
    shortcut, `_monitor_kernel.check`), until each of the group's robots has ended. Each call
    steps only the robots still running (`running_lanes`). The same loop as
    `_reference_kernel._run_group` around this module's `_advance_group`: two copies, because
    numba caches module-level functions only (a factory or a function argument would compile
    anew in every process)."""
    na = running_lanes(watch, state, g, all_lanes(state, g))
    robots = state.robots[g]
    step = 0
    while step < n_steps and na > 0:
        end = min((step // every + 1) * every, n_steps)  # the next sample
        stop = end  # or an earlier periodicity check (`_monitor_kernel.check`)
        for j in range(na):
            if step < watch.next_check[robots[j]] < stop:
                stop = watch.next_check[robots[j]]
        _advance_group(model, state, g, na, step * n_sub, (stop - step) * n_sub, h)
        step = stop
        for j in range(na):
            b = robots[j]
            if watch.next_check[b] == step:
                check(watch, b, step, n_steps, state.x, state.v, state.contact, state.slide)
            if watch.running[b] and step == end:
                sample(watch, b, step, state.x)
        na = running_lanes(watch, state, g, na)


@njit(**_JIT)
def run_serial(model, state, watch, n_sub: int, n_steps: int, every: int, h: float) -> None:
    """Every robot's whole trial (`_run_group`), one group after the other."""
    for g in range(state.robots.shape[0]):
        _run_group(model, state, watch, g, n_sub, n_steps, every, h)


@njit(parallel=True, **_JIT)
def run_parallel(model, state, watch, n_sub: int, n_steps: int, every: int, h: float) -> None:
    """Every robot's whole trial (`_run_group`), the groups split over numba's threads."""
    for g in prange(state.robots.shape[0]):
        _run_group(model, state, watch, g, n_sub, n_steps, every, h)
