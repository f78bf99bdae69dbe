"""The euler engine: the reference's model (equations of motion, floor contact and friction)
integrated by semi-implicit (symplectic) Euler, one force evaluation per step, compiled with
numba and run a whole trial of a whole batch per call (`_euler_kernel`; equations and order of
operations in docs/reference.md, "The euler engine").

Its accuracy knob is `EulerNumerics.max_step`, the largest internal step: it takes
ceil(dt / max_step) internal steps of h = dt / ceil(dt / max_step) per step dt (the default
1/480 s, chosen on `morpho bench fitness`: docs/reference.md, "The euler engine"). Eq. 3 is
evaluated at every internal step (the trial's zero-order-hold rows are ignored), from an exact
recurrence of the muscles' sines. First order on smooth motion, like Box2D; its individuals are
cross-checked on the RK4 reference like Box2D's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..scene import Scene, check_batch
from .numerics import EulerNumerics, Numerics
from .reference import ReferenceBatch

__all__ = ["ENGINE", "EulerBatch"]


class EulerBatch(ReferenceBatch):
    """A batch of B scenes of one topology integrated by the euler kernel (a `base.World` and a
    `base.WatchedWorld`); arguments, arrays and threads as `ReferenceBatch`."""

    kernel_module = "morpho.engines._euler_kernel"
    label = "euler"
    numerics_class = EulerNumerics

    def _turn_time(self) -> float:
        """Eq. 3 is evaluated once per step, at its start."""
        return self.h


class _Euler:
    name = "euler"
    version = "1"
    order = 1  # semi-implicit Euler

    def knobs(self, dt: float) -> dict[str, Numerics]:
        """The internal step h = dt / n, the engine's accuracy knob (the default first)."""
        return {f"h=dt/{n}": EulerNumerics(dt=dt, max_step=dt / n) for n in (4, 8, 2, 16)}

    def build(
        self, scenes: Sequence[Scene], numerics: Numerics, velocities: np.ndarray | None = None
    ) -> EulerBatch:
        return EulerBatch(scenes, numerics, check_batch(scenes, velocities))


ENGINE = _Euler()
