"""The reference engine's integrator, compiled with numba (imported only by `reference.py`).

One call integrates every robot of a batch over many internal RK4 steps. The robots are
independent and share one topology, so they are integrated in lanes: a group of up to W robots
(`State.work`'s last axis) is stepped together, every quantity held per robot in the last,
contiguous axis of its array (robot-minor, structure of arrays), so that the innermost loop of
every operation runs over the robots of a group and the compiler turns it into SIMD
instructions. The groups are split over threads (`advance_parallel`, `prange`) or run in order
(`advance_serial`, no thread pool: what a worker process that is itself one of several should
use). Everything lives in a preallocated workspace: nothing is allocated per step.

Lane compaction: each call of `_advance_group` copies the robots it steps (`State.robots`, the
lane -> robot map) into lanes 0 .. na - 1 of the group's workspace, with their state (x, v,
contact modes, the muscles' wave) and a copy of their model parameters (`lane_model`: the
lane-local rows of `State.lane_params`, `lane_flags`), steps na lanes and copies the state back.
In a whole trial (`_run_group`) the map holds only the robots still running, so a robot that
has ended (goal, blow-up, periodic shortcut) costs nothing more; `advance_serial` and
`advance_parallel` step every robot of each group.

Each robot's arithmetic follows the numpy implementation of morpho 0.1 operation by operation
(same operands, same order, no fused multiply-add, no fastmath); a lane changes only which robots
an instruction works on, never a robot's operations, so the results do not depend on the group
size or on the other robots of the group, and agree with v0.1 to the last bit except where a
library function rounds differently (see docs/reference.md). With NUMBA_DISABLE_JIT=1 the same
code runs as plain Python, for debugging.
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

from .compile import JIT_OPTIONS, choose_cache_dir

# GNU OpenMP threads spin while they wait: on a machine whose cores are busy with other work that
# made the parallel kernel 3x slower than the serial one (docs/reference.md). Set before numba
# loads its OpenMP threading layer; an explicit setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
choose_cache_dir()  # before numba reads its configuration

import numpy as np  # noqa: E402
from numba import njit, prange  # noqa: E402

from ._monitor_kernel import check, sample  # noqa: E402

__all__ = [
    "ANCHOR",
    "LANES",
    "Model",
    "State",
    "advance_parallel",
    "advance_serial",
    "anchor",
    "contact_events",
    "floor_force",
    "lane_model",
    "lane_workspace",
    "load_lanes",
    "muscle_lengths",
    "rotate",
    "run_parallel",
    "run_serial",
    "store_lanes",
    "turn",
    "workspace",
]

TWO_PI = 2.0 * np.pi
_JIT = JIT_OPTIONS

#: Rows (each (2, n_masses, W): x and y components) of a group's workspace; see `_advance_group`.
N_ROWS = 14
# Rows of a group's workspace: x, v, x1, v1, a stage's positions, the 4 stages' velocities and
# accelerations, the forces on the masses.
X, V, X1, V1, P, VS, A, F_ROW = 0, 1, 2, 3, 4, 5, 9, 13
#: Most robots per group (W): the loops' fixed costs shrink with W, the workspace (about
#: 2.2 kB per robot) must stay in the core's L2 cache; 128 measured fastest for 100 robots.
LANES = 128


class Model(NamedTuple):
    """What the robots are made of, SI units. Per-robot arrays have the robot (B) LAST, so that
    the robots of a group are contiguous."""

    # Indices are unsigned, so numba indexes with them without a negative-index check.
    edge_i: np.ndarray  # (e,) uint32: edge e joins masses edge_i[e] -> edge_j[e]
    edge_j: np.ndarray  # (e,) uint32
    n_springs: int  # edges[:n_springs] are springs, the rest muscles
    masses: np.ndarray  # (n, B) [kg]
    weight: np.ndarray  # (2, n, B) m g [N]
    fixed: np.ndarray  # (n, B) bool
    radii: np.ndarray  # (n, B) [m]
    stiffness: np.ndarray  # (B,) k [N/m]
    damping: np.ndarray  # (e, B) c [N s/m]
    rest_lengths: np.ndarray  # (e, B) L0 [m]
    muscle_RA: np.ndarray  # (n_muscles, B) R * A of eq. 3
    muscle_phi: np.ndarray  # (n_muscles, B) [rad]
    period: np.ndarray  # (B,) T [s]; T <= 0 holds every muscle at L0
    drag: np.ndarray  # (B,) [N s/m]
    floor: np.ndarray  # (B,) bool
    friction: np.ndarray  # (B,) mu
    restitution: np.ndarray  # (B,) e
    restitution_threshold: float  # [m/s]


class State(NamedTuple):
    """What changes: arrays the kernel updates in place. x, v, contact, slide and wave are
    indexed by robot first (the engine's public layout); a group's workspace (G groups of W
    lanes, the lane last) is flat per group and viewed at each call with the width na of the
    robots it steps (e.g. work[g] as (N_ROWS, 2, n, na)), so that na lanes are contiguous;
    the robots' state is copied into it and back once per call (`load_lanes`, `store_lanes`)."""

    x: np.ndarray  # (B, n, 2) positions [m]
    v: np.ndarray  # (B, n, 2) velocities [m/s]
    contact: np.ndarray  # (B, n) bool: on the floor
    slide: np.ndarray  # (B, n) sliding direction -1 / +1, 0 when sticking or free
    wave: np.ndarray  # (B, 2, n_muscles): sin, cos of psi at the robot's next step (kept)
    turn: np.ndarray  # (2, B): cos, sin of the angle pi h / T of half a step (1, 0 if T <= 0)
    robots: np.ndarray  # (G, W) int64: the robot of each lane of the group's call
    work: np.ndarray  # (G, N_ROWS * 2 * n * W) scratch, as (N_ROWS, 2, n, na)
    lengths: np.ndarray  # (G, rows * e * W) scratch, as (rows, e, na): L at t, t + h/2, t + h
    lane_contact: np.ndarray  # (G, n * W) bool, as (n, na): contact of the lanes' robots
    lane_slide: np.ndarray  # (G, n * W), as (n, na): slide of the lanes' robots
    lane_wave: np.ndarray  # (G, 2 * n_muscles * W), as (2, n_muscles, na): their wave
    lane_params: np.ndarray  # (G, PARAM_ROWS * W): their float parameters (`lane_model`)
    lane_flags: np.ndarray  # (G, (n + 1) * W) bool: their fixed masses and floor


def _param_rows(n_masses: int, n_edges: int, n_muscles: int) -> int:
    """Rows of na values of `State.lane_params` (`lane_model`): masses, weight (2), radii per
    mass, damping and rest length per edge, R A and phi per muscle, stiffness, period, drag,
    friction, restitution, the turn's cos and sin."""
    return 4 * n_masses + 2 * n_edges + 2 * n_muscles + 7


def lane_workspace(model: Model, n_robots: int, lanes: int, rows: int, length_rows: int) -> dict:
    """Zeroed scratch arrays of `State` for n_robots in groups of min(lanes, n_robots) lanes,
    with `rows` workspace rows (2, n, W) and `length_rows` rows of rest lengths (e, W) a group."""
    w = max(1, min(lanes, n_robots))
    g = -(-n_robots // w)
    n, e, m = model.masses.shape[0], len(model.edge_i), model.muscle_phi.shape[0]
    return {
        "wave": np.zeros((n_robots, 2, m)),
        "robots": np.zeros((g, w), dtype=np.int64),
        "work": np.zeros((g, rows * 2 * n * w)),
        "lengths": np.zeros((g, length_rows * e * w)),
        "lane_contact": np.zeros((g, n * w), dtype=np.bool_),
        "lane_slide": np.zeros((g, n * w)),
        "lane_wave": np.zeros((g, 2 * m * w)),
        "lane_params": np.zeros((g, _param_rows(n, e, m) * w)),
        "lane_flags": np.zeros((g, (n + 1) * w), dtype=np.bool_),
    }


def workspace(model: Model, n_robots: int, lanes: int) -> dict:
    """`lane_workspace` of the RK4 kernel (`N_ROWS` rows, 3 rows of rest lengths)."""
    return lane_workspace(model, n_robots, lanes, N_ROWS, 3)


def turn(period: np.ndarray, angle_step: float) -> np.ndarray:
    """(2, B) cos and sin of the wave's rotation 2 pi angle_step / T per robot (angle_step [s]
    of time per rotation; no rotation where T <= 0), as `State.turn`."""
    angle = np.where(period > 0, TWO_PI * angle_step / np.where(period > 0, period, 1.0), 0.0)
    return np.ascontiguousarray(np.stack([np.cos(angle), np.sin(angle)]))


@njit(inline="always", **_JIT)  # no call: the loops that use it vectorise
def _sign(a: float) -> float:
    """np.sign: -1, 0 or +1, NaN for NaN."""
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    return a if a != a else 0.0


@njit(inline="always", **_JIT)  # no call: the loops that use it vectorise
def _maximum(a: float, b: float) -> float:
    """np.maximum: NaN if either is NaN."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@njit(inline="always", **_JIT)  # no call: the loops that use it vectorise
def _minimum(a: float, b: float) -> float:
    """np.minimum: NaN if either is NaN."""
    if a != a or b != b:
        return a + b
    return a if a <= b else b


@njit(inline="always", **_JIT)  # no call: the loops that use it vectorise
def _clip(a: float, low: float, high: float) -> float:
    """np.clip: NaN if any is NaN."""
    return _minimum(_maximum(a, low), high)


#: Steps between two exact evaluations of the muscles' (sin, cos) (`anchor`); in between the
#: wave is rotated (`rotate`). Measured drift over this many steps: docs/reference.md.
ANCHOR = 1024


@njit(inline="always", **_JIT)
def anchor(phi, T, t, b0, nb, wave) -> None:
    """wave[:, m, j] = sin, cos of psi_m(t) = 2 pi fmod(t, T) / T - phi_m of robots b0 + j at
    time t [s], as `morpho.oscillator.rest_lengths` takes the sine (0, 1 when T <= 0: the
    muscle is held at L0)."""
    for j in range(nb):
        b = b0 + j
        period = T[b]
        theta = TWO_PI * (np.fmod(t, period) / period) if period > 0.0 else 0.0
        for m in range(phi.shape[0]):
            if period > 0.0:
                wave[0, m, j] = math.sin(theta - phi[m, b])
                wave[1, m, j] = math.cos(theta - phi[m, b])
            else:
                wave[0, m, j], wave[1, m, j] = 0.0, 1.0


@njit(inline="always", **_JIT)
def rotate(turn, b0, nb, wave) -> None:
    """Advance the wave (sin, cos) of robots b0 + j by their angle (turn (2, B): its cos, sin):
    sin(a + d) = sin a cos d + cos a sin d, cos(a + d) = cos a cos d - sin a sin d."""
    for q in range(wave.shape[1]):
        for j in range(nb):
            cos_turn, sin_turn = turn[0, b0 + j], turn[1, b0 + j]
            s, co = wave[0, q, j], wave[1, q, j]
            wave[0, q, j] = s * cos_turn + co * sin_turn
            wave[1, q, j] = co * cos_turn - s * sin_turn


@njit(inline="always", **_JIT)
def muscle_lengths(L0, RA, n_springs, b0, nb, wave, out) -> None:
    """Eq. 3 from the wave: out[n_springs + m, j] = L0 (1 + R A sin psi_m) of robots b0 + j
    (out (e, W), L0 (e, B), R A (n_muscles, B))."""
    for m in range(RA.shape[0]):
        e = n_springs + m
        for j in range(nb):
            out[e, j] = L0[e, b0 + j] * (1.0 + RA[m, b0 + j] * wave[0, m, j])


@njit(inline="always", **_JIT)  # no call: the loops that use it vectorise
def floor_force(Fx: float, Fy: float, slide: float, mu: float) -> tuple[float, float]:
    """The force (Fx, Fy) [N] on a mass in contact with the floor plus the floor's rigid
    Coulomb reaction: the normal force N = max(0, -Fy) (the mass neither sinks nor sticks),
    friction -mu N slide when sliding in direction `slide` (-1 / +1), else the force that holds
    it, -clip(Fx, -mu N, mu N). Every compiled engine calls this one function (and
    `contact_events`): one contact model."""
    N = _maximum(-Fy, 0.0)
    cone = mu * N
    if slide != 0.0:
        Fx += -cone * slide
    else:
        Fx += -_clip(Fx, -cone, cone)
    return Fx, Fy + N


@njit(inline="always", **_JIT)  # inlined into the step: no call, no reference counts
def contact_events(
    h, radii, floor, fixed, mu, restitution, threshold, b0, nb, x0, v0, x1, v1, contact, slide
) -> None:
    """Update the contact modes (n, W) of robots b0 .. b0 + nb - 1 at the end of a step from
    positions x0 and velocities v0 (2, n, W) to x1, v1 (modified in place); radii and fixed
    (n, B), floor, mu and restitution (B,) as in `Model`."""
    for i in range(radii.shape[0]):
        for j in range(nb):
            b = b0 + j
            r = radii[i, b]
            if contact[i, j]:
                if v1[1, i, j] > 0.0:  # a contact mass moving up has left the floor
                    contact[i, j] = False
                    slide[i, j] = 0.0
                    continue
                x1[1, i, j] = r  # the others stay exactly on it
                v1[1, i, j] = 0.0
                s = slide[i, j]
                if s != 0.0 and s * v1[0, i, j] <= 0.0:
                    # a sliding mass whose tangential velocity reversed stops where the cubic
                    # Hermite interpolant of x over the step (exact for constant deceleration)
                    # has zero velocity
                    va, vb = v0[0, i, j], v1[0, i, j]
                    th = va / (va - vb)
                    h00 = 2 * th**3.0 - 3 * (th * th) + 1
                    h10 = th**3.0 - 2 * (th * th) + th
                    h01 = -2 * th**3.0 + 3 * (th * th)
                    h11 = th**3.0 - th * th
                    x1[0, i, j] = (
                        h00 * x0[0, i, j] + h10 * h * va + h01 * x1[0, i, j] + h11 * h * vb
                    )
                    v1[0, i, j] = 0.0
                    slide[i, j] = 0.0
                elif s == 0.0 and v1[0, i, j] != 0.0:  # a sticking mass that acquired a velocity
                    slide[i, j] = _sign(v1[0, i, j])  # slides
            elif floor[b] and not fixed[i, b] and x1[1, i, j] < r:
                # a free mass crossed the floor: Newton impact with Coulomb friction
                y0, y1, vy0, vy1 = x0[1, i, j], x1[1, i, j], v0[1, i, j], v1[1, i, j]
                th = _clip((y0 - r) / (y0 - y1), 0.0, 1.0)
                approach = -(vy0 + th * (vy1 - vy0))  # > 0 [m/s]
                e = restitution[b] if approach > threshold else 0.0
                # velocity change = normal impulse / m over the step, which bounds the friction
                dvy = _maximum(e * approach - vy1, 0.0)
                vx = v1[0, i, j]
                v1[0, i, j] = vx - _sign(vx) * _minimum(abs(vx), mu[b] * dvy)
                x1[1, i, j] = r
                v1[1, i, j] = e * approach
                if e * approach == 0.0:
                    contact[i, j] = True
                    slide[i, j] = _sign(v1[0, i, j])


@njit(inline="always", **_JIT)
def _rows(buf, first, rows, na):
    """Rows first .. first + rows - 1 of na values of a group's flat buffer, as (rows, na)."""
    return buf[first * na : (first + rows) * na].reshape(rows, na)


@njit(inline="always", **_JIT)
def lane_model(model: Model, state: State, g: int, na: int) -> tuple[Model, np.ndarray]:
    """The parameters of the na robots of group g's call as a `Model` whose per-robot arrays
    are lane-local views (..., na) of `State.lane_params` and `lane_flags` (filled by
    `load_lanes`), and their turn (2, na)."""
    n, e, m = model.masses.shape[0], model.edge_i.shape[0], model.muscle_phi.shape[0]
    p, f = state.lane_params[g], state.lane_flags[g]
    o = 4 * n + 2 * e + 2 * m  # the one-value rows follow the per-mass, -edge, -muscle ones
    lane = Model(
        edge_i=model.edge_i,
        edge_j=model.edge_j,
        n_springs=model.n_springs,
        masses=_rows(p, 0, n, na),
        weight=p[n * na : 3 * n * na].reshape(2, n, na),
        fixed=_rows(f, 0, n, na),
        radii=_rows(p, 3 * n, n, na),
        stiffness=p[o * na : (o + 1) * na],
        damping=_rows(p, 4 * n, e, na),
        rest_lengths=_rows(p, 4 * n + e, e, na),
        muscle_RA=_rows(p, 4 * n + 2 * e, m, na),
        muscle_phi=_rows(p, 4 * n + 2 * e + m, m, na),
        period=p[(o + 1) * na : (o + 2) * na],
        drag=p[(o + 2) * na : (o + 3) * na],
        floor=f[n * na : (n + 1) * na],
        friction=p[(o + 3) * na : (o + 4) * na],
        restitution=p[(o + 4) * na : (o + 5) * na],
        restitution_threshold=model.restitution_threshold,
    )
    return lane, _rows(p, o + 5, 2, na)


@njit(inline="always", **_JIT)
def _gather(source, robots, na, out) -> None:
    """out[r, j] = source[r, robots[j]] (source (rows, B), out (rows, na))."""
    for r in range(source.shape[0]):
        for j in range(na):
            out[r, j] = source[r, robots[j]]


@njit(inline="always", **_JIT)
def _gather1(source, robots, na, out) -> None:
    """out[j] = source[robots[j]] (source (B,), out (na,))."""
    for j in range(na):
        out[j] = source[robots[j]]


@njit(inline="always", **_JIT)
def load_lanes(model, state, g, na, lane, turn, x, v, contact, slide, wave) -> None:
    """Copy the parameters and the state of the robots state.robots[g, :na] into lanes 0 ..
    na - 1: `lane` and turn from `lane_model`, x, v (2, n, na), contact, slide (n, na) and
    wave (2, n_muscles, na) views of the group's workspace."""
    robots, B, n = state.robots[g], state.x.shape[0], model.masses.shape[0]
    _gather(model.masses, robots, na, lane.masses)
    _gather(model.weight.reshape(2 * n, B), robots, na, lane.weight.reshape(2 * n, na))
    _gather(model.fixed, robots, na, lane.fixed)
    _gather(model.radii, robots, na, lane.radii)
    _gather(model.damping, robots, na, lane.damping)
    _gather(model.rest_lengths, robots, na, lane.rest_lengths)
    _gather(model.muscle_RA, robots, na, lane.muscle_RA)
    _gather(model.muscle_phi, robots, na, lane.muscle_phi)
    _gather(state.turn, robots, na, turn)
    _gather1(model.stiffness, robots, na, lane.stiffness)
    _gather1(model.period, robots, na, lane.period)
    _gather1(model.drag, robots, na, lane.drag)
    _gather1(model.floor, robots, na, lane.floor)
    _gather1(model.friction, robots, na, lane.friction)
    _gather1(model.restitution, robots, na, lane.restitution)
    for j in range(na):
        b = robots[j]
        for i in range(n):
            x[0, i, j], x[1, i, j] = state.x[b, i, 0], state.x[b, i, 1]
            v[0, i, j], v[1, i, j] = state.v[b, i, 0], state.v[b, i, 1]
            contact[i, j], slide[i, j] = state.contact[b, i], state.slide[b, i]
        for q in range(wave.shape[1]):
            wave[0, q, j], wave[1, q, j] = state.wave[b, 0, q], state.wave[b, 1, q]


@njit(inline="always", **_JIT)
def store_lanes(state, g, na, x, v, contact, slide, wave) -> None:
    """Copy the state of lanes 0 .. na - 1 back to their robots state.robots[g, :na]."""
    robots = state.robots[g]
    for j in range(na):
        b = robots[j]
        for i in range(x.shape[1]):
            state.x[b, i, 0], state.x[b, i, 1] = x[0, i, j], x[1, i, j]
            state.v[b, i, 0], state.v[b, i, 1] = v[0, i, j], v[1, i, j]
            state.contact[b, i], state.slide[b, i] = contact[i, j], slide[i, j]
        for q in range(wave.shape[1]):
            state.wave[b, 0, q], state.wave[b, 1, q] = wave[0, q, j], wave[1, q, j]


@njit(inline="always", **_JIT)
def all_lanes(state: State, g: int) -> int:
    """Map the lanes of group g to all its robots (g W + j); their number."""
    width = state.robots.shape[1]
    nb = min(width, state.x.shape[0] - g * width)
    for j in range(nb):
        state.robots[g, j] = g * width + j
    return nb


@njit(inline="always", **_JIT)
def running_lanes(watch, state: State, g: int, na: int) -> int:
    """Keep in group g's lane map only its robots still running (in order); their number."""
    robots, k = state.robots[g], 0
    for j in range(na):
        if watch.running[robots[j]]:
            robots[k] = robots[j]
            k += 1
    return k


@njit(**_JIT)
def _advance_group(
    model: Model, state: State, g: int, na: int, step0: int, n_steps: int, h: float
) -> None:
    """The na robots state.robots[g, :na] of group g, in lanes 0 .. na - 1: n_steps internal
    RK4 steps of h [s] from step number step0. Every innermost loop runs over the lanes j."""
    n, n_edges = model.masses.shape[0], model.edge_i.shape[0]
    n_muscles = model.muscle_phi.shape[0]
    w = state.work[g, : N_ROWS * 2 * n * na].reshape(N_ROWS, 2, n, na)
    x, v, x1, v1 = w[0], w[1], w[2], w[3]  # state at the start and the end of the step
    p, F = w[4], w[13]  # a stage's positions, the forces on the masses
    # w[VS + s], w[A + s] (2, n, na): stage s's velocities and accelerations (indexed into w
    # directly: a slice of w would have run-time strides, and the loops over j would not
    # vectorise)
    L = state.lengths[g, : 3 * n_edges * na].reshape(3, n_edges, na)  # L at t, t + h/2, t + h
    contact = state.lane_contact[g, : n * na].reshape(n, na)
    slide = state.lane_slide[g, : n * na].reshape(n, na)
    wave = state.lane_wave[g, : 2 * n_muscles * na].reshape(2, n_muscles, na)  # at the start
    lane, turn = lane_model(model, state, g, na)
    load_lanes(model, state, g, na, lane, turn, x, v, contact, slide, wave)
    # Lane j's parameters are in column j (b0 = 0). Unsigned, so that the lane index j of the
    # innermost loops needs no negative-index check (with one, the compiler cannot prove the
    # accesses contiguous and does not vectorise).
    b0, nb = np.uint64(0), np.uint64(na)
    edge_i, edge_j, ns = lane.edge_i, lane.edge_j, lane.n_springs
    L0, RA, phi, T = lane.rest_lengths, lane.muscle_RA, lane.muscle_phi, lane.period
    k, c, drag, mu = lane.stiffness, lane.damping, lane.drag, lane.friction
    m, weight, fixed = lane.masses, lane.weight, lane.fixed
    radii, floor, restitution = lane.radii, lane.floor, lane.restitution
    threshold = lane.restitution_threshold
    # The same rows flat, (N_ROWS, 2 n na): what is done to every element of a row is one loop.
    wf = w.reshape(N_ROWS, 2 * n * na)
    size = np.uint64(wf.shape[1])
    for e in range(ns):
        for j in range(nb):
            L[0, e, j] = L[1, e, j] = L[2, e, j] = L0[e, j]
    muscle_lengths(L0, RA, ns, b0, nb, wave, L[0])
    half, sixth = 0.5 * h, h / 6.0
    coefficient = (0.0, half, half, h)  # stage s starts from x + c_s v_{s-1}, v + c_s a_{s-1}
    lengths_row = (0, 1, 1, 2)  # and uses the rest lengths at t, t + h/2, t + h/2, t + h
    for step in range(step0, step0 + n_steps):
        if step % ANCHOR == 0:
            anchor(phi, T, step * h, b0, nb, wave)
            muscle_lengths(L0, RA, ns, b0, nb, wave, L[0])
        rotate(turn, b0, nb, wave)  # to t + h/2
        muscle_lengths(L0, RA, ns, b0, nb, wave, L[1])
        rotate(turn, b0, nb, wave)  # to t + h
        muscle_lengths(L0, RA, ns, b0, nb, wave, L[2])
        # Inside the step only scalars are indexed: a view made here would cost two atomic
        # reference-count updates. p is the stage's positions.
        for s in range(4):
            cs = coefficient[s]
            if s == 0:
                for q in range(size):
                    wf[P, q] = wf[X, q]
                    wf[VS, q] = wf[V, q]
            else:
                for q in range(size):
                    wf[P, q] = wf[X, q] + cs * wf[VS + s - 1, q]
                    wf[VS + s, q] = wf[V, q] + cs * wf[A + s - 1, q]
            for q in range(size):
                wf[F_ROW, q] = 0.0
            # edge tensions k (l - L) + c dl/dt along the unit vectors u, summed on the masses
            # in edge order (+ at i, - at j)
            row = lengths_row[s]
            for e in range(n_edges):
                mi, mj = edge_i[e], edge_j[e]
                for j in range(nb):
                    dx = p[0, mj, j] - p[0, mi, j]
                    dy = p[1, mj, j] - p[1, mi, j]
                    length = math.sqrt(dx * dx + dy * dy)
                    ux = dx / length
                    uy = dy / length
                    rate = (w[VS + s, 0, mj, j] - w[VS + s, 0, mi, j]) * ux + (
                        w[VS + s, 1, mj, j] - w[VS + s, 1, mi, j]
                    ) * uy  # dl/dt
                    tension = k[j] * (length - L[row, e, j]) + c[e, j] * rate
                    pull_x = tension * ux
                    pull_y = tension * uy
                    F[0, mi, j] += pull_x
                    F[1, mi, j] += pull_y
                    F[0, mj, j] -= pull_x
                    F[1, mj, j] -= pull_y
            # + weight - drag, + the floor's rigid Coulomb contact (its mode frozen over the step)
            for i in range(n):
                for j in range(nb):
                    Fx = F[0, i, j] + weight[0, i, j] - drag[j] * w[VS + s, 0, i, j]
                    Fy = F[1, i, j] + weight[1, i, j] - drag[j] * w[VS + s, 1, i, j]
                    if contact[i, j]:
                        Fx, Fy = floor_force(Fx, Fy, slide[i, j], mu[j])
                    if fixed[i, j]:
                        w[A + s, 0, i, j] = 0.0
                        w[A + s, 1, i, j] = 0.0
                    else:
                        w[A + s, 0, i, j] = Fx / m[i, j]
                        w[A + s, 1, i, j] = Fy / m[i, j]
        for q in range(size):
            wf[X1, q] = wf[X, q] + sixth * (
                wf[VS + 0, q] + 2.0 * (wf[VS + 1, q] + wf[VS + 2, q]) + wf[VS + 3, q]
            )
            wf[V1, q] = wf[V, q] + sixth * (
                wf[A + 0, q] + 2.0 * (wf[A + 1, q] + wf[A + 2, q]) + wf[A + 3, q]
            )
        contact_events(
            h, radii, floor, fixed, mu, restitution, threshold, b0, nb, x, v, x1, v1, contact, slide
        )
        for q in range(size):
            wf[X, q] = wf[X1, q]
            wf[V, q] = wf[V1, q]
        for e in range(ns, n_edges):
            for j in range(nb):
                L[0, e, j] = L[2, e, j]
    store_lanes(state, g, na, x, v, contact, slide, wave)


@njit(**_JIT)
def _advance_all(model: Model, state: State, g: int, step0: int, n_steps: int, h: float) -> None:
    """`_advance_group` of every robot of group g (a function of its own: the parallel loop's
    body is one call, as numba's parfors handle best)."""
    _advance_group(model, state, g, all_lanes(state, g), step0, n_steps, h)


@njit(**_JIT)
def advance_serial(model: Model, state: State, step0: int, n_steps: int, h: float) -> None:
    """n_steps internal steps of every robot, one group after the other on the calling thread."""
    for g in range(state.robots.shape[0]):
        _advance_all(model, state, g, step0, n_steps, h)


@njit(parallel=True, **_JIT)
def advance_parallel(model: Model, state: State, step0: int, n_steps: int, h: float) -> None:
    """n_steps internal steps of every robot, the groups split over numba's threads."""
    for g in prange(state.robots.shape[0]):
        _advance_all(model, state, g, step0, n_steps, h)


@njit(**_JIT)
def _run_group(model, state, watch, g, n_sub, n_steps, every, h) -> None:
    """Group g's trials: n_steps outer steps of n_sub internal steps of h [s] from the start,
    sampled every `every` outer steps (`_monitor_kernel.sample`) and checked at each robot's
    whole periods (the periodic shortcut, `_monitor_kernel.check`), until each of the group's
    robots has ended. Each call steps only the robots still running (`running_lanes`)."""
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
