"""Closed-form test cases of the model's equations, and their errors on any engine.

Each case is a small scene (built from a `Morphology`, so it is a valid robot file), start
velocities, a duration and the exact positions x(t). A mass "on a spring" is the relative
coordinate q = l - L0 of two free masses, whose equation is the linear oscillator

    m_eff q'' + c q' + k q = k (L(t) - L0),   m_eff = m_a m_b / (m_a + m_b)

(L(t) of eq. 3 for a muscle, L0 for a spring) while the centre of mass moves uniformly.
Errors are the largest distance [m] from the exact positions over the samples, divided by the
case's `scale` [m] (the size of its motion).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .engines import Numerics, check_engine
from .morphology import Morphology, from_data
from .scene import Scene, build_scene
from .trial import TrialSettings, run_batch

__all__ = [
    "CASES",
    "comparison_json",
    "comparison_lines",
    "REFERENCE_TOLERANCE",
    "Case",
    "CaseResult",
    "Comparison",
    "cases",
    "compare",
    "linear_oscillator",
    "run_case",
]

G = 9.81
#: Interval [s] at which case trajectories are compared with the exact solution.
SAMPLE_INTERVAL = 0.05
#: Largest relative error of the reference engine on a closed-form case (issue 3); measured
#: worst 2.0e-10 (the undamped spring, tests/test_analytic.py).
REFERENCE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Case:
    """A closed-form case. `exact(times)` gives positions (n_times, n_masses, 2) [m]."""

    name: str
    description: str
    morphology: Morphology
    velocities: np.ndarray  # (n_masses, 2) start velocities [m/s]
    duration: float  # [s]
    scale: float  # size of the motion [m], the denominator of the relative error
    smooth: bool  # False when the solution has a kink (contact events)
    exact: Callable[[np.ndarray], np.ndarray]

    @property
    def scene(self) -> Scene:
        return build_scene(self.morphology)


@dataclass(frozen=True)
class CaseResult:
    """A case run on one engine: sample times (n,) [s], positions (n, n_masses, 2) [m], the
    relative error max_t |x - x_exact| / scale (NaN when the trial blew up) and the blow-up."""

    case: str
    engine: str
    times: np.ndarray
    positions: np.ndarray
    error: float
    blowup: str | None = None


def linear_oscillator(
    m: float, c: float, k: float, q0: float, v0: float, F0: float, Omega: float, phi: float
) -> Callable[[np.ndarray], np.ndarray]:
    """Exact q(t) of m q'' + c q' + k q = F0 sin(Omega t - phi), q(0) = q0, q'(0) = v0.

    Steady state X sin(Omega t - phi - delta) plus the free transient that matches the start
    values; requires c^2 != 4 m k (not critically damped).
    """
    X = F0 / math.hypot(k - m * Omega**2, c * Omega)
    delta = math.atan2(c * Omega, k - m * Omega**2)
    y0 = q0 - X * math.sin(-phi - delta)
    dy0 = v0 - X * Omega * math.cos(-phi - delta)
    disc = np.sqrt(complex(c * c - 4.0 * m * k))
    r1, r2 = (-c + disc) / (2.0 * m), (-c - disc) / (2.0 * m)
    a = (dy0 - r2 * y0) / (r1 - r2)
    b = y0 - a

    def q(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        free = (a * np.exp(r1 * t) + b * np.exp(r2 * t)).real
        return free + X * np.sin(Omega * t - phi - delta)

    return q


def _world(
    masses: list[dict],
    gravity: tuple[float, float] = (0.0, 0.0),
    floor: dict | None = None,
    drag: float = 0.0,
    **extra: Any,
) -> Morphology:
    return from_data(
        {
            "masses": masses,
            "environment": {
                "gravity": list(gravity),
                "drag": drag,
                "floor": floor or {"enabled": False},
                "field": {"x_min": -50, "x_max": 50, "y_min": -50, "y_max": 50},
                "goal": {"x_min": 40, "x_max": 50, "y_min": -50, "y_max": 50},
                "fitness": ["distance"],
            },
            **extra,
        }
    )


def _pair(
    name: str,
    description: str,
    m_a: float,
    m_b: float,
    k: float,
    zeta: float,
    com_velocity: tuple[float, float],
    separation_rate: float,
    muscle: dict | None = None,
    oscillator: dict | None = None,
    duration: float = 4.0,
) -> Case:
    """Two masses 1 m apart on the x axis, joined by a spring (or a muscle)."""
    L0 = 1.0
    extra: dict[str, Any] = {"oscillator": oscillator} if oscillator else {}
    link: dict[str, Any] = (
        {"muscles": [{"a": 1, "b": 2, **muscle}]} if muscle else {"springs": [{"a": 1, "b": 2}]}
    )
    morph = _world(
        [
            {"id": 1, "position": [-0.5, 2.0], "mass": m_a},
            {"id": 2, "position": [0.5, 2.0], "mass": m_b},
        ],
        spring_constant=k,
        damping_ratio=zeta,
        **link,
        **extra,
    )
    M, m_eff = m_a + m_b, m_a * m_b / (m_a + m_b)
    c = 2.0 * zeta * math.sqrt(k * m_eff)
    if muscle and oscillator:
        R, phi = muscle["amplitude"], muscle["phase"]
        F0, Omega = k * L0 * R * oscillator["amplitude"], 2.0 * math.pi / oscillator["period"]
    else:
        F0, Omega, phi = 0.0, 1.0, 0.0
    q = linear_oscillator(m_eff, c, k, 0.0, separation_rate, F0, Omega, phi)
    V = np.array(com_velocity)
    velocities = np.array(
        [V - [m_b / M * separation_rate, 0.0], V + [m_a / M * separation_rate, 0.0]]
    )
    com0 = (m_a * np.array([-0.5, 2.0]) + m_b * np.array([0.5, 2.0])) / M

    def exact(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        com = com0 + t[:, None] * V
        s = L0 + q(t)
        out = np.empty((len(t), 2, 2))
        out[:, 0] = com - (m_b / M * s)[:, None] * [1.0, 0.0]
        out[:, 1] = com + (m_a / M * s)[:, None] * [1.0, 0.0]
        return out

    sample = exact(np.linspace(0.0, duration, 401))
    scale = float(np.abs(sample - sample[0]).max())
    return Case(name, description, morph, velocities, duration, scale, True, exact)


def _free_fall(drag: float) -> Case:
    m, y0, v0 = 0.5, 10.0, np.array([0.8, 2.0])
    morph = _world([{"id": 1, "position": [0.0, y0], "mass": m}], gravity=(0.0, -G), drag=drag)
    g = np.array([0.0, -G])

    def exact(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)[:, None]
        if drag == 0.0:
            x = np.array([0.0, y0]) + v0 * t + 0.5 * g * t**2
        else:  # m v' = m g - c v: v -> v_inf = m g / c exponentially with rate c / m
            rate, v_inf = drag / m, m * g / drag
            x = np.array([0.0, y0]) + v_inf * t + (v0 - v_inf) * (-np.expm1(-rate * t)) / rate
        return x[:, None, :]

    duration = 1.0
    scale = float(np.abs(exact(np.array([duration]))[0, 0] - [0.0, y0]).max())
    name = "free_fall_drag" if drag else "free_fall"
    text = f"a mass thrown up in gravity, drag {drag:g} N s/m" if drag else "a mass thrown up"
    return Case(name, text, morph, v0[None].copy(), duration, scale, True, exact)


def _floor(mu: float) -> dict:
    return {"enabled": True, "friction": mu, "restitution": 0.0}


def _sliding_block() -> Case:
    mu, r, v0 = 0.5, 0.05, 2.0
    morph = _world(
        [{"id": 1, "position": [0.0, r], "mass": 1.0, "radius": r}],
        gravity=(0.0, -G),
        floor=_floor(mu),
    )
    t_stop = v0 / (mu * G)

    def exact(t: np.ndarray) -> np.ndarray:
        s = np.minimum(np.asarray(t, dtype=float), t_stop)
        x = v0 * s - 0.5 * mu * G * s**2
        return np.stack([x, np.full_like(x, r)], axis=-1)[:, None, :]

    text = f"a block sliding at {v0:g} m/s, mu {mu:g}: stops after {v0**2 / (2 * mu * G):.4f} m"
    velocities = np.array([[v0, 0.0]])
    return Case("sliding_block", text, morph, velocities, 1.0, v0**2 / (2 * mu * G), False, exact)


def _resting_mass() -> Case:
    r = 0.05
    morph = _world(
        [{"id": 1, "position": [0.3, r], "mass": 2.0, "radius": r}],
        gravity=(0.0, -G),
        floor=_floor(1.0),
    )

    def exact(t: np.ndarray) -> np.ndarray:
        return np.broadcast_to([[0.3, r]], (len(t), 1, 2)).copy()

    return Case(
        "resting_mass",
        "a mass resting on the floor (no drift)",
        morph,
        np.zeros((1, 2)),
        5.0,
        r,
        True,
        exact,
    )


def cases() -> list[Case]:
    """Every closed-form case, in a fixed order."""
    k = 5.0  # [N/m]: omega = sqrt(k / m_eff) = 3.16 rad/s for two 1 kg masses
    return [
        _pair(
            "spring",
            "undamped mass on a spring (two 1 kg masses)",
            1.0,
            1.0,
            k,
            0.0,
            (0.0, 0.0),
            0.6,
        ),
        _pair(
            "damped_spring", "damped mass on a spring, zeta 0.2", 1.0, 1.0, k, 0.2, (0.0, 0.0), 0.6
        ),
        _pair(
            "muscle",
            "mass on a muscle driven by eq. 3 (R 1, A 0.3, T 3 s), zeta 0.1",
            1.0,
            1.0,
            k,
            0.1,
            (0.0, 0.0),
            0.0,
            muscle={"phase": 0.5, "amplitude": 1.0},
            oscillator={"amplitude": 0.3, "period": 3.0},
            duration=6.0,
        ),
        _pair(
            "two_masses",
            "1 kg and 3 kg joined by a spring, centre of mass drifting",
            1.0,
            3.0,
            k,
            0.05,
            (0.3, 0.1),
            0.4,
        ),
        _free_fall(0.0),
        _free_fall(0.5),
        _sliding_block(),
        _resting_mass(),
    ]


CASES: tuple[str, ...] = tuple(c.name for c in cases())


def run_case(case: Case, engine: str, numerics: Numerics | None = None) -> CaseResult:
    """Simulate `case` on `engine` (a recorded trial sampled every SAMPLE_INTERVAL seconds,
    `trial.run_batch`), and score it; a trial that blew up has error NaN."""
    numerics = numerics or Numerics()
    every = max(1, round(SAMPLE_INTERVAL / numerics.dt))
    n_samples = round(case.duration / (every * numerics.dt))
    settings = TrialSettings(
        engine=engine,
        numerics=numerics,
        sample_interval=every * numerics.dt,
        record=True,
    )
    (trial,) = run_batch(
        [case.scene], n_samples * every * numerics.dt, settings, case.velocities[None]
    )
    times, positions = trial.recording()
    gap = np.linalg.norm(positions - case.exact(times), axis=-1).max()
    error = math.nan if trial.blowup else float(gap / case.scale)
    return CaseResult(case.name, engine, times, positions, error, trial.blowup)


@dataclass(frozen=True)
class Comparison:
    """One case on the reference and on another engine: relative errors, and whether the
    reference is within `REFERENCE_TOLERANCE`."""

    case: str
    description: str
    reference_error: float
    engine_error: float

    @property
    def ok(self) -> bool:
        return self.reference_error <= REFERENCE_TOLERANCE


def compare(engine: str, numerics: Numerics | None = None) -> list[Comparison]:
    """Every case on the reference (the registry's engine of role "check") at its defaults and
    on `engine` with `numerics`, both at the same step dt."""
    return [
        Comparison(
            case.name,
            case.description,
            run_case(case, check_engine(), Numerics(dt=(numerics or Numerics()).dt)).error,
            run_case(case, engine, numerics).error,
        )
        for case in cases()
    ]


def comparison_json(rows: list[Comparison], engine: str) -> list[dict[str, Any]]:
    """`compare`'s rows as JSON objects (the engine's error under `ENGINE_error`)."""
    keys = ("case", "description", "reference_error", f"{engine}_error", "ok")
    values = [(r.case, r.description, r.reference_error, r.engine_error, r.ok) for r in rows]
    return [dict(zip(keys, v, strict=True)) for v in values]


def comparison_lines(rows: list[Comparison], engine: str, dt: float) -> list[str]:
    """`compare`'s rows as a table: a heading, then a case per line (FAIL past the tolerance)."""
    lines = [
        f"relative error max_t |x - x_exact| / scale, dt {dt:.6g} s",
        f"{'case':16s} {'reference':>11s} {engine:>11s}  description",
    ]
    for r in rows:
        mark = "" if r.ok else f"  FAIL (> {REFERENCE_TOLERANCE:g})"
        lines.append(
            f"{r.case:16s} {r.reference_error:11.3e} {r.engine_error:11.3e}  {r.description}{mark}"
        )
    return lines
