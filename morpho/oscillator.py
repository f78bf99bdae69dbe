"""The muscle oscillator of eq. 3, shared by every engine.

    L(t) = L0 + L0 * R * A * sin(2 pi t / T - phi)

A, T are body-wide; L0, R, phi belong to each muscle. T = 0 switches the oscillator off
(L(t) = L0), as does R * A = 0 for a single muscle.
"""

from __future__ import annotations

import numpy as np

__all__ = ["is_aliased", "rest_lengths", "step_rest_lengths"]


def rest_lengths(
    L0: np.ndarray, R: np.ndarray, phi: np.ndarray, A: float, T: float, t: np.ndarray | float
) -> np.ndarray:
    """Muscle rest lengths L(t) [m] of eq. 3.

    L0, R, phi: shape (n_muscles,); t: scalar or shape (n_times,) [s].
    Returns shape (n_muscles,) for scalar t, else (n_times, n_muscles).
    """
    L0 = np.asarray(L0, dtype=float)
    if T <= 0:
        return np.broadcast_to(L0, np.shape(t) + L0.shape).copy()
    t = np.asarray(t, dtype=float)
    # fmod is exact and keeps t/T from overflowing for absurdly small (aliased) periods.
    phase = 2.0 * np.pi * (np.fmod(t, T) / T)[..., None] - np.asarray(phi, dtype=float)
    return L0 * (1.0 + np.asarray(R, dtype=float) * A * np.sin(phase))


def step_rest_lengths(
    L0: np.ndarray,
    R: np.ndarray,
    phi: np.ndarray,
    A: float,
    T: float,
    dt: float,
    n_steps: int,
    start: int = 0,
) -> np.ndarray:
    """Rest lengths to hold during steps start .. start + n_steps - 1 of size `dt`, shape
    (n_steps, n).

    An engine that holds the rest length constant over a step (zero-order hold) gets the value
    at the step's midpoint t_i + dt/2, which makes the hold error second order in dt instead of
    first order.
    """
    return rest_lengths(L0, R, phi, A, T, (np.arange(start, start + n_steps) + 0.5) * dt)


def is_aliased(T: float, dt: float) -> bool:
    """True when a period T > 0 is shorter than two steps: the step cannot resolve eq. 3."""
    return 0.0 < T < 2.0 * dt
