"""Integration settings shared by every engine: the step and each engine's accuracy knobs, and
the scene's fastest mode, which bounds how far an engine may compensate its numerical damping
(docs/engines.md)."""

from __future__ import annotations

import math
import warnings
from typing import Annotated

import numpy as np
from pydantic import Field

from .._settings import NUMPY, Positive, Settings, settings
from ..errors import NumericalDampingWarning
from ..scene import Scene

__all__ = ["Numerics", "fastest_mode", "warn_numerical_damping"]


@settings
class Numerics(Settings):
    """Integration settings. Each engine reads the knobs it has and ignores the others.

    dt: time step [s]; velocity_iterations, position_iterations: Box2D 2.3 solver iterations
    (velocity_iterations is also Chipmunk's iteration count); substeps: sub-steps per step
    (Box2D 3.x; the default 4 at dt = 1/120 s was chosen by `morpho bench fitness`, README
    "Speed, accuracy and stability"); reference_max_step: largest internal RK4 step [s] of the
    reference engine (it takes ceil(dt / reference_max_step) per step).
    """

    dt: Positive = 1.0 / 120.0
    velocity_iterations: Annotated[int, Field(ge=1), NUMPY] = 8
    position_iterations: Annotated[int, Field(ge=1), NUMPY] = 3
    substeps: Annotated[int, Field(ge=1), NUMPY] = 4
    reference_max_step: Positive = 1.0 / 480.0

    json_name = "numerics"

    def solver_rounds(self) -> dict[str, int]:
        """The knobs that count solver rounds per step (what bounds a trial's work besides dt),
        by field name."""
        return {
            "substeps": self.substeps,
            "velocity_iterations": self.velocity_iterations,
            "position_iterations": self.position_iterations,
        }


def fastest_mode(scene: Scene) -> float:
    """The highest angular frequency [rad/s] of the scene's springs and muscles at their rest
    geometry: sqrt of the largest eigenvalue of M^-1/2 K M^-1/2, K = sum_e k u_e u_e^T over the
    edges (u_e the unit vector of edge e) on the free masses (fixed masses do not move). 0 when
    k = 0 or nothing is free."""
    free = ~scene.fixed
    if scene.stiffness <= 0 or not free.any() or not len(scene.edges):
        return 0.0
    n = scene.n_masses
    K = np.zeros((2 * n, 2 * n))
    d = scene.positions[scene.edges[:, 1]] - scene.positions[scene.edges[:, 0]]
    u = d / np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None]
    for (i, j), ue in zip(scene.edges, u, strict=True):
        block = scene.stiffness * np.outer(ue, ue)
        for a, b, sign in ((i, i, 1.0), (j, j, 1.0), (i, j, -1.0), (j, i, -1.0)):
            K[2 * a : 2 * a + 2, 2 * b : 2 * b + 2] += sign * block
    keep = np.repeat(free, 2)
    w = 1.0 / np.sqrt(np.repeat(scene.masses, 2)[keep])
    return float(
        math.sqrt(max(np.linalg.eigvalsh(w[:, None] * K[np.ix_(keep, keep)] * w).max(), 0.0))
    )


_warned: set[tuple[str, float]] = set()


def warn_numerical_damping(engine: str, h: float, asked: float, represented: float, n: int) -> None:
    """Warn (once per engine and step in a process) that `n` joints' damping ratio `asked` is
    represented as `represented` at the engine's (sub)step `h` [s]: its numerical damping could
    not be compensated there (docs/engines.md, "Numerical damping")."""
    key = (engine, round(h, 12))
    if key in _warned:
        return
    _warned.add(key)
    warnings.warn(
        f"{engine}: at a (sub)step of {h:.3g} s the numerical damping of {n} joint(s) cannot be "
        f"compensated: damping ratio {asked:.3g} behaves like {represented:.3g}; use a smaller "
        f"dt (or more substeps) for this scene",
        NumericalDampingWarning,
        stacklevel=3,
    )
