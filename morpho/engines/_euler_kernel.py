"""The euler engine's integrator, compiled with numba (imported only by `euler.py`).

Semi-implicit (symplectic) Euler with one force evaluation per step, on the reference's model
and its contact model (`_reference_kernel.floor_force` and `contact_events`, the same compiled
functions). Layout as in `_reference_kernel`: robots in lanes (the robot index last and
contiguous in every array of a group, so the innermost loops vectorise), groups of up to
`LANES` robots run one after the other (`advance_serial`, `run_serial`) or over numba's threads
(`advance_parallel`, `run_parallel`), and nothing is allocated per step.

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
    anchor,
    contact_events,
    floor_force,
    muscle_lengths,
    rotate,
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
N_ROWS = 6
# x, v and x1, v1 (the state at the start and the end of a step, alternately), the forces on
# the masses, 1.0 where a mass is fixed (else 0.0)
X, V, X1, V1, F_ROW, FIXED = 0, 1, 2, 3, 4, 5


def workspace(n_robots: int, n_masses: int, n_edges: int, n_muscles: int, lanes: int) -> dict:
    """Zeroed scratch arrays of `State` for n_robots in groups of min(lanes, n_robots) (the
    rest-length rows: one per group, (1, e, W))."""
    w = max(1, min(lanes, n_robots))
    g = -(-n_robots // w)
    return {
        "work": np.zeros((g, N_ROWS, 2, n_masses, w)),
        "lengths": np.zeros((g, 1, n_edges, w)),
        "lane_contact": np.zeros((g, n_masses, w), dtype=np.bool_),
        "lane_slide": np.zeros((g, n_masses, w)),
        "wave": np.zeros((g, 2, n_muscles, w)),
    }


@njit(inline="always", **_JIT)
def _step(h, model, b0, nb, L, contact, slide, still, F, x, v, x1, v1) -> None:
    """One step of h [s] of the group's lanes from x, v to x1, v1 (2, n, W), F (2, n, W) zero
    on entry, L the rest lengths (e, W), still (2, n, W) 1.0 where a mass is fixed."""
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
    # the accelerations a = F / m (in F), then the update: two loops, each with few enough
    # arrays that the compiler's run-time overlap checks let it vectorise
    for i in range(n):
        for j in range(nb):
            b = b0 + j
            Fx = F[0, i, j] + weight[0, i, b] - drag[b] * v[0, i, j]
            Fy = F[1, i, j] + weight[1, i, b] - drag[b] * v[1, i, j]
            if contact[i, j]:
                Fx, Fy = floor_force(Fx, Fy, slide[i, j], mu[b])
            F[0, i, j] = Fx / m[i, b]
            F[1, i, j] = Fy / m[i, b]
    # a fixed mass keeps its x and v (a select: every lane stores, no masked store)
    for d in range(2):
        for i in range(n):
            for j in range(nb):
                velocity = v[d, i, j] + h * F[d, i, j]
                fixed = still[d, i, j] != 0.0
                v1[d, i, j] = v[d, i, j] if fixed else velocity
                x1[d, i, j] = x[d, i, j] if fixed else x[d, i, j] + h * velocity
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
def _advance_group(model: Model, state: State, g: int, step0: int, n_steps: int, h: float) -> None:
    """Group g: n_steps semi-implicit Euler steps of h [s] from step number step0."""
    w = state.work[g]
    x, v, x1, v1, F, still = w[X], w[V], w[X1], w[V1], w[F_ROW], w[FIXED]
    L, wave = state.lengths[g, 0], state.wave[g]
    contact, slide = state.lane_contact[g], state.lane_slide[g]
    n_robots, width = state.x.shape[0], w.shape[-1]
    b0 = np.uint64(g * width)
    nb = np.uint64(min(width, n_robots - g * width))
    ns, fixed = model.n_springs, model.fixed
    L0, RA, phi, T = model.rest_lengths, model.muscle_RA, model.muscle_phi, model.period
    n = fixed.shape[0]
    wf = w.reshape(N_ROWS, 2 * n * width)
    size = np.uint64(wf.shape[1])
    for i in range(n):
        for j in range(nb):
            b = b0 + j
            x[0, i, j], x[1, i, j] = state.x[b, i, 0], state.x[b, i, 1]
            v[0, i, j], v[1, i, j] = state.v[b, i, 0], state.v[b, i, 1]
            contact[i, j], slide[i, j] = state.contact[b, i], state.slide[b, i]
            w[FIXED, 0, i, j] = w[FIXED, 1, i, j] = 1.0 if fixed[i, b] else 0.0
    for e in range(ns):
        for j in range(nb):
            L[e, j] = L0[e, b0 + j]
    flip = False
    for step in range(step0, step0 + n_steps):
        if step % ANCHOR == 0:
            anchor(phi, T, step * h, b0, nb, wave)
        muscle_lengths(L0, RA, ns, b0, nb, wave, L)
        for q in range(size):
            wf[F_ROW, q] = 0.0
        # the state is in rows X, V at even steps of this call, in X1, V1 at odd ones: each
        # step reads one pair and writes the other (no copy of the step's start)
        if flip:
            _step(h, model, b0, nb, L, contact, slide, still, F, x1, v1, x, v)
        else:
            _step(h, model, b0, nb, L, contact, slide, still, F, x, v, x1, v1)
        flip = not flip
        rotate(state.turn, b0, nb, wave)
    if flip:
        x, v = x1, v1
    for i in range(n):
        for j in range(nb):
            b = b0 + j
            state.x[b, i, 0], state.x[b, i, 1] = x[0, i, j], x[1, i, j]
            state.v[b, i, 0], state.v[b, i, 1] = v[0, i, j], v[1, i, j]
            state.contact[b, i], state.slide[b, i] = contact[i, j], slide[i, j]


@njit(**_JIT)
def advance_serial(model: Model, state: State, step0: int, n_steps: int, h: float) -> None:
    """n_steps steps of every robot, one group after the other on the calling thread."""
    for g in range(state.work.shape[0]):
        _advance_group(model, state, g, step0, n_steps, h)


@njit(parallel=True, **_JIT)
def advance_parallel(model: Model, state: State, step0: int, n_steps: int, h: float) -> None:
    """n_steps steps of every robot, the groups split over numba's threads."""
    for g in prange(state.work.shape[0]):
        _advance_group(model, state, g, step0, n_steps, h)


@njit(**_JIT)
def _run_group(model, state, watch, g, n_sub, n_steps, every, h) -> None:
    """Group g's trials: n_steps outer steps of n_sub internal steps of h [s] from the start,
    sampled every `every` outer steps and checked at each robot's whole periods (the periodic
    shortcut, `_monitor_kernel.check`), until each of the group's robots has ended."""
    width = state.work.shape[-1]
    b0 = g * width
    nb = min(width, state.x.shape[0] - b0)
    step = 0
    while step < n_steps:
        end = min((step // every + 1) * every, n_steps)  # the next sample
        stop = end  # or an earlier periodicity check (`_monitor_kernel.check`)
        for b in range(b0, b0 + nb):
            if watch.running[b] and step < watch.next_check[b] < stop:
                stop = watch.next_check[b]
        _advance_group(model, state, g, step * n_sub, (stop - step) * n_sub, h)
        step = stop
        running = False
        for b in range(b0, b0 + nb):
            if watch.running[b] and watch.next_check[b] == step:
                check(watch, b, step, n_steps, state.x, state.v, state.contact, state.slide)
            if watch.running[b] and step == end:
                sample(watch, b, step, state.x)
            running |= watch.running[b]
        if not running:
            return


@njit(**_JIT)
def run_serial(model, state, watch, n_sub: int, n_steps: int, every: int, h: float) -> None:
    """Every robot's whole trial (`_run_group`), one group after the other."""
    for g in range(state.work.shape[0]):
        _run_group(model, state, watch, g, n_sub, n_steps, every, h)


@njit(parallel=True, **_JIT)
def run_parallel(model, state, watch, n_sub: int, n_steps: int, every: int, h: float) -> None:
    """Every robot's whole trial (`_run_group`), the groups split over numba's threads."""
    for g in prange(state.work.shape[0]):
        _run_group(model, state, watch, g, n_sub, n_steps, every, h)
