"""Each engine's integration settings: the step every engine has (`Numerics`) and, in one
subclass per engine, that engine's own accuracy knobs; and the scene's fastest mode, which
bounds how far an engine may compensate its numerical damping (docs/engines.md).

The registry (`morpho.engines.ENGINES`) names each engine's class; `morpho.trial.TrialSettings`
holds the class of its engine. Records written before the engines had their own settings held
one shared record with every engine's knobs (`LEGACY_FIELDS`); `Numerics.from_record` reads
them as what they ran.
"""

from __future__ import annotations

import math
import warnings
from typing import Annotated, Any, Self

import numpy as np
from pydantic import Field

from .._settings import NUMPY, Positive, Settings, settings
from ..errors import NumericalDampingWarning, SettingsError
from ..scene import Scene

__all__ = [
    "Box2D3Numerics",
    "Box2DNumerics",
    "EulerNumerics",
    "KernelNumerics",
    "LEGACY_FIELDS",
    "Numerics",
    "PymunkNumerics",
    "ReferenceNumerics",
    "SharedNumerics",
    "fastest_mode",
    "warn_numerical_damping",
]

#: The fields of the shared record of morpho 0.1 and early 0.2.0.dev0 (before each engine had
#: its own settings class, 1140b01), and
#: their defaults: a stored record holding them is read by `Numerics.from_record`.
LEGACY_FIELDS = {
    "velocity_iterations": 8,
    "position_iterations": 3,
    "substeps": 4,
    "reference_max_step": 1.0 / 480.0,
}

Rounds = Annotated[int, Field(ge=1), NUMPY]


@settings
class SharedNumerics(Settings):
    """The one shared record of every engine's knobs of morpho 0.1 and early 0.2.0.dev0
    (`LEGACY_FIELDS`), as it was stored: read back only, to validate a stored record before it
    is converted."""

    dt: Positive = 1.0 / 120.0
    """The time step [s]."""
    velocity_iterations: Rounds = 8
    """Box2D 2.3's velocity iterations (pymunk's iterations)."""
    position_iterations: Rounds = 3
    """Box2D 2.3's position iterations."""
    substeps: Rounds = 4
    """Box2D 3.x's substeps (euler's meant h = dt / (2 substeps))."""
    reference_max_step: Positive = 1.0 / 480.0
    """The reference's largest internal RK4 step [s]."""

    json_name = "numerics"


@settings
class Numerics(Settings):
    """What every engine's integration settings have: dt. An engine's own class adds its
    knobs; this class itself stands for "the engine's defaults at dt" (a `TrialSettings`
    converts it to its engine's class)."""

    #: (described in the annotation, not a docstring: subclasses inherit it with the field)
    dt: Annotated[Positive, Field(description="The time step [s].")] = 1.0 / 120.0

    json_name = "numerics"

    def solver_rounds(self) -> dict[str, int]:
        """The knobs that count solver rounds per step (what bounds a trial's work besides dt),
        by field name."""
        return {}

    @classmethod
    def adopt(cls, numerics: Numerics) -> Self:
        """`numerics` as this class: itself if it is one; the bare `Numerics`, or another
        engine's settings at that engine's defaults (what `replace(trial, engine=...)` carries
        over), as this class's defaults at its dt. SettingsError for another engine's settings
        with a knob set (it would mean nothing here)."""
        if isinstance(numerics, cls):
            return numerics
        if numerics != type(numerics)(dt=numerics.dt):
            raise SettingsError(
                f"TrialSettings.numerics: {type(numerics).__name__} is another engine's "
                f"settings; this engine takes {cls.__name__}"
            )
        return cls(dt=numerics.dt)

    @classmethod
    def from_record(cls, data: Any) -> Self:
        """The settings of a stored JSON object `data`. A legacy shared record (one holding a
        field of `LEGACY_FIELDS` this class lacks) is first validated as one (`SharedNumerics`:
        any other field, a mixed record included, is refused), then loses the fields this engine
        did not read and has those it read renamed (`_legacy`). SettingsError otherwise."""
        legacy = (
            set(data) & (set(LEGACY_FIELDS) - set(cls.fields())) if isinstance(data, dict) else ()
        )
        if legacy:
            own = set(data) & (set(cls.fields()) - set(LEGACY_FIELDS) - set(Numerics.fields()))
            if own:  # a record of this class with a field of the old shared one
                raise SettingsError(
                    f"{cls.__name__}: {', '.join(map(repr, sorted(legacy)))} is not a field of "
                    f"it ({', '.join(cls.fields())})"
                )
            try:
                data = cls._legacy(SharedNumerics.from_json(data).to_json())
            except SettingsError as e:  # name the record as the user knows it
                shared = str(e).replace("SharedNumerics", "numerics")
                raise SettingsError(
                    f"{shared} (the shared settings record of morpho 0.1 and early 0.2.0.dev0)"
                ) from None
        return cls.from_json(data)

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        """The names of this class's fields."""
        return tuple(cls.__dataclass_fields__)

    @classmethod
    def _legacy(cls, data: dict[str, Any]) -> dict[str, Any]:
        """This engine's fields from a legacy shared record (every `LEGACY_FIELDS` present)."""
        return {k: v for k, v in data.items() if k in cls.fields() or k not in LEGACY_FIELDS}


@settings
class Box2DNumerics(Numerics):
    """Box2D 2.3's settings: its solver's iterations per step."""

    velocity_iterations: Rounds = 8
    """Velocity iterations of Box2D 2.3's solver per step."""
    position_iterations: Rounds = 3
    """Position iterations of Box2D 2.3's solver per step."""

    def solver_rounds(self) -> dict[str, int]:
        return {
            "velocity_iterations": self.velocity_iterations,
            "position_iterations": self.position_iterations,
        }


@settings
class Box2D3Numerics(Numerics):
    """Box2D 3.x's settings (the default 4 substeps at dt = 1/120 s was chosen by `morpho bench
    fitness`, README "Speed and accuracy")."""

    substeps: Rounds = 4
    """Box2D 3.x's substeps per step."""

    def solver_rounds(self) -> dict[str, int]:
        return {"substeps": self.substeps}


@settings
class PymunkNumerics(Numerics):
    """Chipmunk's (pymunk's) settings."""

    iterations: Rounds = 8
    """Chipmunk's solver iterations per step (contacts only)."""

    def solver_rounds(self) -> dict[str, int]:
        return {"iterations": self.iterations}

    @classmethod
    def _legacy(cls, data: dict[str, Any]) -> dict[str, Any]:
        return {"dt": data["dt"], "iterations": data["velocity_iterations"]}


@settings
class KernelNumerics(Numerics):
    """A compiled kernel's settings: it takes `internal_steps()` = ceil(dt / max_step) equal
    steps of h = dt / internal_steps() per dt."""

    max_step: Annotated[Positive, Field(description="The largest internal step [s].")] = 1 / 480

    def internal_steps(self) -> int:
        """Internal steps per step dt (at least 1)."""
        return max(1, math.ceil(self.dt / self.max_step - 1e-9))


@settings
class ReferenceNumerics(KernelNumerics):
    """The RK4 reference's settings (max_step 1/480 s: its fitness error is below the engines'
    on `bench fitness`, docs/reference.md)."""

    max_step: Annotated[
        Positive,
        Field(
            description="The reference engine's largest internal RK4 step [s]: ceil(dt / "
            "step) equal steps per step dt."
        ),
    ] = 1 / 480

    @classmethod
    def _legacy(cls, data: dict[str, Any]) -> dict[str, Any]:
        return {"dt": data["dt"], "max_step": data["reference_max_step"]}


@settings
class EulerNumerics(KernelNumerics):
    """The semi-implicit Euler kernel's settings: max_step is its largest internal step (1/480
    s: the cheapest step at least as accurate as Box2D's default on `bench fitness`,
    docs/reference.md, "The euler engine")."""

    @classmethod
    def _legacy(cls, data: dict[str, Any]) -> dict[str, Any]:
        """The shared record's `substeps` n meant h = dt / (2 n)."""
        return {"dt": data["dt"], "max_step": data["dt"] / (2 * data["substeps"])}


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
