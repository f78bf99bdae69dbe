"""The reference engine against the closed-form cases of `morpho.analytic`."""

from __future__ import annotations

import numpy as np
import pytest

from morpho.analytic import CASES, cases, linear_oscillator, run_case
from morpho.engines import ReferenceNumerics

BY_NAME = {c.name: c for c in cases()}


@pytest.mark.parametrize("name", CASES)
def test_reference_matches_the_exact_solution(name):
    """1e-9 of the motion's size (issue 3). Measured at the default 1/480 s internal step:
    spring 2.0e-10 (the worst: RK4 phase error 4 s x omega^5 h^4 / 120), the others <= 5e-11,
    free fall, sliding block and resting mass at rounding level (< 1e-14)."""
    result = run_case(BY_NAME[name], "reference")
    assert result.error < 1e-9


def test_exact_oscillator_satisfies_its_equation():
    """The closed form itself: residual of m q'' + c q' + k q - F0 sin(W t - phi) by finite
    differences (central, h = 1e-4 s: truncation ~1e-8 of the terms), and the start values."""
    m, c, k, F0, W, phi = 0.5, 0.3, 5.0, 1.5, 2.1, 0.5
    q = linear_oscillator(m, c, k, 0.1, -0.2, F0, W, phi)
    t, h = np.linspace(0.5, 5.0, 50), 1e-4
    q0, qp, qm = q(t), q(t + h), q(t - h)
    residual = m * (qp - 2 * q0 + qm) / h**2 + c * (qp - qm) / (2 * h) + k * q0
    np.testing.assert_allclose(residual, F0 * np.sin(W * t - phi), atol=1e-5)
    assert q(np.array([0.0]))[0] == pytest.approx(0.1, abs=1e-14)
    assert (q(np.array([h]))[0] - q(np.array([-h]))[0]) / (2 * h) == pytest.approx(-0.2, abs=1e-7)


@pytest.mark.parametrize("name", ["damped_spring", "muscle"])
def test_reference_converges_at_fourth_order(name):
    """Halving the internal step divides the error by 2^4 (classical RK4). Measured slopes:
    damped_spring 4.00, muscle 4.00 over h = 1/60 .. 1/240 s; accept 3.8-4.2."""
    steps = [1 / 60, 1 / 120, 1 / 240]
    errors = [
        run_case(BY_NAME[name], "reference", ReferenceNumerics(dt=1 / 60, max_step=h)).error
        for h in steps
    ]
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 3.8 < slope < 4.2, (errors, slope)
