"""The reference engine: the model's equations of motion integrated in float64.

It shares nothing with the Box2D engines but the `Scene` and eq. 3 of `morpho.oscillator`
(derivation and measurements in docs/reference.md). For every mass i, with edges e = (i, j) the
springs and muscles, u_e the unit vector from i to j, l_e the length and L_e(t) the rest length
(eq. 3 for a muscle, evaluated at the integrator's own stage times, never held over a step):

    m_i a_i = sum_e [k (l_e - L_e(t)) + c_e dl_e/dt] u_e  +  m_i g  -  c_drag v_i  +  C_i

C_i is the floor's contact force (floor y = 0, contact when y_i = r_i). Smooth part: classical
RK4 with a fixed internal step h = dt / ceil(dt / max_step) (`ReferenceNumerics`); local error
O(h^5), global O(h^4). Contact: rigid, unilateral, Coulomb friction, solved exactly per mass
(springs are force elements, so the contacts of different masses never couple):

- in contact, the normal force is N = max(0, -F_y) (F the sum of all other forces), so the mass
  neither sinks nor sticks to the floor; sticking: F_t = -clip(F_x, -mu N, mu N); sliding in
  direction s: F_t = -mu N s;
- the mode (free / sticking / sliding) is frozen over one internal step and updated at its end:
  a free mass that crossed y = r is put back on the floor with a Newton impact (restitution e
  only above RESTITUTION_THRESHOLD, the friction impulse limited to mu times the normal impulse);
  a sliding mass whose tangential velocity reversed is stopped at the interpolated stop point;
  a sticking mass that acquired a tangential velocity slides; a contact mass moving up leaves.

The integration itself is compiled with numba (`_reference_kernel`, imported and compiled on the
first batch built, so `import morpho` stays light); this module sets it up. The rest lengths that
`advance` receives (the trial's zero-order-hold rows) are ignored. A batch of scenes
(`ReferenceBatch`) is integrated in one compiled call per `advance`.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from types import ModuleType

import numpy as np

from ..scene import Scene, check_batch
from .compile import compiled
from .monitoring import Watch
from .numerics import KernelNumerics, Numerics, ReferenceNumerics

__all__ = [
    "ENGINE",
    "RESTITUTION_THRESHOLD",
    "ReferenceBatch",
    "default_threads",
    "set_threads",
]

#: Approach speed [m/s] below which an impact is perfectly plastic whatever the restitution
#: (the same rule as Box2D's b2_velocityThreshold, so e means the same thing in both).
RESTITUTION_THRESHOLD = 1.0


_threads = 1  # see set_threads


def default_threads() -> int:
    """Threads a batch uses when none is given (1 unless `set_threads` changed it)."""
    return _threads


def set_threads(n: int) -> None:
    """Make n (at least 1, at most numba's NUMBA_NUM_THREADS, by default the cores) the number
    of threads of every batch built afterwards without `threads`. Measured (docs/reference.md):
    on the 2-core project machine, shared with other work, 2 threads gained nothing over 1, and
    two worker processes of 2 threads each oversubscribe the cores. Keep 1 in worker processes
    of a pool; use 2 for one big batch in an otherwise idle process."""
    global _threads
    numba = importlib.import_module("numba")
    _threads = max(1, min(int(n), numba.config.NUMBA_NUM_THREADS))


def _stack(scenes: Sequence[Scene], name: str) -> np.ndarray:
    return np.stack([np.asarray(getattr(s, name), dtype=float) for s in scenes])


def _robot_last(a: np.ndarray, rows: int = 1) -> np.ndarray:
    """(B, n) -> (n, B), (B, n, 2) -> (2, n, B) with rows=2: the robot axis last, contiguous."""
    return np.ascontiguousarray(a.T if rows == 1 else np.moveaxis(a, 0, -1).transpose(1, 0, 2))


class ReferenceBatch:
    """A batch of B scenes with the same masses-and-edges topology, integrated together (the
    reference engine's `base.World`).

    positions()/velocities() have shape (B, n_masses, 2); `velocities` (B, n, 2) [m/s] sets the
    start velocities (default 0). Fixed masses (`Scene.fixed`) never move. `contact` (B, n)
    bool and `slide` (B, n) (-1 / +1 sliding direction, 0 sticking or free) are the floor
    contact modes. `threads`: numba threads for this batch's calls (default `default_threads()`;
    1 runs the robots one after the other without a thread pool). `lanes`: robots the kernel
    steps together in one group (default: the batch split evenly over the threads, at most
    `_reference_kernel.LANES`); it changes the speed only, never a result.
    """

    #: `advance` evaluates eq. 3 at its own stage times: the trial loop passes it no rows.
    rest_lengths_from_eq3 = True
    #: The compiled module (`_reference_kernel` or another with the same functions).
    kernel_module = "morpho.engines._reference_kernel"
    #: Name of the engine in the first-use compile message.
    label = "reference"
    #: The class of the engine's settings (its `max_step` sets the internal step).
    numerics_class: type[KernelNumerics] = ReferenceNumerics

    def __init__(
        self,
        scenes: Sequence[Scene],
        numerics: Numerics,
        velocities: np.ndarray | None = None,
        threads: int | None = None,
        lanes: int | None = None,
    ):
        if not scenes:
            raise ValueError("a reference batch needs at least one scene")
        s0 = scenes[0]
        for s in scenes[1:]:
            if s.edges.shape != s0.edges.shape or not np.array_equal(s.edges, s0.edges):
                raise ValueError("every scene of a reference batch must have the same edges")
            if s.n_masses != s0.n_masses or s.n_springs != s0.n_springs:
                raise ValueError("every scene of a reference batch must have the same masses")
        self.threads = default_threads() if threads is None else int(threads)
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {self.threads}")
        B, n, e = len(scenes), s0.n_masses, len(s0.edges)
        self.n_robots = B
        self.n_sub = self.numerics_class.adopt(numerics).internal_steps()
        self.h = numerics.dt / self.n_sub  # internal step [s]
        self._steps = 0  # internal steps taken; time = _steps * h
        kernel = self._kernel = self._load_kernel()
        if lanes is None:  # the whole batch in one group, or one group per thread
            lanes = min(kernel.LANES, -(-B // self.threads))
        lanes = int(lanes)
        if lanes < 1:
            raise ValueError(f"lanes must be >= 1, got {lanes}")
        masses = _stack(scenes, "masses")  # (B, n)
        ns = s0.n_springs
        fixed = np.stack([np.asarray(s.fixed, dtype=bool) for s in scenes])
        radii = _stack(scenes, "radii")
        floor = np.array([s.floor for s in scenes], dtype=bool)
        self._model = kernel.Model(  # per-robot arrays robot-last (the kernel's lanes)
            edge_i=s0.edges[:, 0].astype(np.uint32),
            edge_j=s0.edges[:, 1].astype(np.uint32),
            n_springs=ns,
            masses=_robot_last(masses),
            weight=_robot_last(masses[..., None] * _stack(scenes, "gravity")[:, None, :], 2),
            fixed=_robot_last(fixed),
            radii=_robot_last(radii),
            stiffness=np.array([s.stiffness for s in scenes], dtype=float),
            damping=_robot_last(_stack(scenes, "damping").reshape(B, e)),
            rest_lengths=_robot_last(_stack(scenes, "rest_lengths").reshape(B, e)),
            muscle_RA=_robot_last(
                np.stack([np.asarray(s.muscle_R, dtype=float) * s.A for s in scenes]).reshape(
                    B, e - ns
                )
            ),
            muscle_phi=_robot_last(_stack(scenes, "muscle_phi").reshape(B, e - ns)),
            period=np.array([s.T for s in scenes], dtype=float),
            drag=np.array([s.drag for s in scenes], dtype=float),
            floor=floor,
            friction=np.array([s.friction for s in scenes], dtype=float),
            restitution=np.array([s.restitution for s in scenes], dtype=float),
            restitution_threshold=RESTITUTION_THRESHOLD,
        )
        x = _stack(scenes, "positions").reshape(B, n, 2).copy()
        v = np.zeros_like(x) if velocities is None else np.array(velocities, float)
        if v.shape != x.shape:
            raise ValueError(f"velocities has shape {v.shape}, expected {x.shape}")
        v[fixed] = 0.0
        # Contact modes: on the floor or not, and for those on it the sliding direction
        # (-1, +1) or 0 when sticking.
        y, vy = x[..., 1], v[..., 1]
        contact = floor[:, None] & (y <= radii + 1e-12) & (vy <= 0) & ~fixed
        y[contact] = radii[contact]
        vy[contact] = 0.0
        slide = np.where(contact, np.sign(v[..., 0]), 0.0)
        self._state = self._start_state(x, v, contact, slide, lanes)
        # One group of robots, or one thread: no thread pool at all.
        self._serial = min(self.threads, len(self._state.work)) == 1
        self._advance = kernel.advance_serial if self._serial else kernel.advance_parallel

    def _start_state(self, x, v, contact, slide, lanes: int):  # noqa: ANN001, ANN202
        """The kernel's `State` from the start state (B, n, 2), (B, n) and the lanes."""
        kernel, model = self._kernel, self._model
        return kernel.State(
            x=x,
            v=v,
            contact=contact,
            slide=slide,
            turn=kernel.turn(model.period, self._turn_time()),
            **kernel.workspace(model, x.shape[0], lanes),
        )

    def _turn_time(self) -> float:
        """Time [s] between two evaluations of eq. 3 (the wave's rotation): RK4 takes it at
        t, t + h/2 and t + h."""
        return 0.5 * self.h

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self._steps * self.h

    @property
    def x(self) -> np.ndarray:
        """Positions (B, n, 2) [m], the engine's own array (do not modify)."""
        return self._state.x

    @property
    def v(self) -> np.ndarray:
        """Velocities (B, n, 2) [m/s], the engine's own array (do not modify)."""
        return self._state.v

    @property
    def contact(self) -> np.ndarray:
        """(B, n) bool: the mass is on the floor."""
        return self._state.contact

    @property
    def slide(self) -> np.ndarray:
        """(B, n): sliding direction -1 / +1 of a mass on the floor, 0 when sticking or free."""
        return self._state.slide

    # --- World protocol (batched) ----------------------------------------------------------
    def advance(self, n_steps: int, rest_lengths_rows: np.ndarray | None = None) -> None:
        """Integrate n_steps outer steps of dt (n_steps * n_sub internal steps) in one compiled
        call. The rows of zero-order-hold rest lengths are ignored: eq. 3 is evaluated at the
        stage times."""
        del rest_lengths_rows
        total = n_steps * self.n_sub
        if total <= 0:
            return
        self._call(self._advance, self._model, self._state, self._steps, total, self.h)
        self._steps += total

    def run_watched(self, n_steps: int, every: int, watch: Watch) -> None:
        """A whole trial with the monitor inside the kernel (`base.WatchedWorld`)."""
        kernel = self._kernel
        run = kernel.run_serial if self._serial else kernel.run_parallel
        self._call(run, self._model, self._state, watch, self.n_sub, n_steps, every, self.h)
        self._steps = -1  # the robots stopped at different steps: no further call

    def _call(self, function, *args) -> None:  # noqa: ANN001
        """Call a kernel function with this batch's threads (compiling it on first use)."""
        if self._steps < 0:
            raise RuntimeError("this batch ran a whole trial (run_watched): build a new one")
        compiled(self.label, function, args)
        if self._serial:
            function(*args)
            return
        numba = importlib.import_module("numba")
        previous = numba.get_num_threads()
        numba.set_num_threads(min(self.threads, numba.config.NUMBA_NUM_THREADS))
        try:
            function(*args)
        finally:
            numba.set_num_threads(previous)

    def _load_kernel(self) -> ModuleType:
        """The compiled module (importing it imports numba; each function compiles, or loads
        from numba's cache, before its first call: `compile.compiled`)."""
        return importlib.import_module(self.kernel_module)

    def set_rest_lengths(self, lengths: Sequence[float]) -> None:
        """Ignored: the reference follows eq. 3 continuously."""
        del lengths

    def step(self) -> None:
        self.advance(1)

    def positions(self) -> np.ndarray:
        return self.x.copy()

    def velocities(self) -> np.ndarray:
        return self.v.copy()


class _Reference:
    name = "reference"
    version = "1"
    order = 4  # classical RK4 on smooth motion (contact events are first order)

    def knobs(self, dt: float) -> dict[str, Numerics]:
        """The internal RK4 step, here equal to the step."""
        return {"rk4 h=dt": ReferenceNumerics(dt=dt, max_step=dt)}

    def build(
        self, scenes: Sequence[Scene], numerics: Numerics, velocities: np.ndarray | None = None
    ) -> ReferenceBatch:
        return ReferenceBatch(scenes, numerics, check_batch(scenes, velocities))


ENGINE = _Reference()
