"""The euler engine: the reference's model (equations of motion, floor contact and friction)
integrated by semi-implicit (symplectic) Euler, one force evaluation per step, compiled with
numba and run a whole trial of a whole batch per call (`_euler_kernel`; equations and order of
operations in docs/reference.md, "The euler engine").

Its accuracy knob is `Numerics.substeps`: it takes 2 substeps internal steps of
h = dt / (2 substeps) per step dt (the default 4 at 1/120 s: h = 1/960 s, chosen on `morpho
bench fitness`). Eq. 3 is
evaluated at every internal step (the trial's zero-order-hold rows are ignored), from an exact
recurrence of the muscles' sines. First order on smooth motion, like Box2D; its individuals are
cross-checked on the RK4 reference like Box2D's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..scene import Scene, check_batch
from .numerics import Numerics
from .reference import ReferenceBatch

__all__ = ["ENGINE", "STEPS_PER_SUBSTEP", "EulerBatch"]

#: Internal steps per `Numerics.substeps`: h = dt / (2 substeps), 1/960 s at the default (dt
#: 1/120 s, 4 substeps), the cheapest step at least as accurate as Box2D's default on `bench
#: fitness`'s pools (docs/reference.md, "The euler engine"; `Numerics` keeps one shape for every
#: engine, so euler reads its step from the shared knob).
STEPS_PER_SUBSTEP = 2


class EulerBatch(ReferenceBatch):
    """A batch of B scenes of one topology integrated by the euler kernel (a `base.World` and a
    `base.WatchedWorld`); arguments, arrays and threads as `ReferenceBatch`."""

    kernel_module = "morpho.engines._euler_kernel"
    label = "euler"

    def _internal_steps(self, numerics: Numerics) -> int:
        return STEPS_PER_SUBSTEP * numerics.substeps

    def _turn_time(self) -> float:
        """Eq. 3 is evaluated once per step, at its start."""
        return self.h


class _Euler:
    name = "euler"
    version = "1"
    order = 1  # semi-implicit Euler

    def knobs(self, dt: float) -> dict[str, Numerics]:
        """Internal steps per step (h = dt / (2 substeps)), the engine's accuracy knob."""
        return {f"h=dt/{STEPS_PER_SUBSTEP * n}": Numerics(dt=dt, substeps=n) for n in (4, 2, 1, 8)}

    def build(
        self, scenes: Sequence[Scene], numerics: Numerics, velocities: np.ndarray | None = None
    ) -> EulerBatch:
        return EulerBatch(scenes, numerics, check_batch(scenes, velocities))


ENGINE = _Euler()
