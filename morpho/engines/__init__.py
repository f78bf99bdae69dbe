"""Physics engines behind one small interface.

An engine turns a `Scene` into a `World` that advances in fixed steps while the trial holds each
driven muscle's rest length for the step; the world reports positions and velocities as float64
arrays. Engines are looked up by name and imported lazily, so an optional engine's binding is only
needed when it is used.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..scene import Scene

__all__ = [
    "DEFAULT_ENGINE",
    "ENGINES",
    "Engine",
    "EngineUnavailable",
    "Numerics",
    "World",
    "get_engine",
]


@dataclass(frozen=True)
class Numerics:
    """Integration settings. Each engine reads the knobs it has and ignores the others.

    dt: time step [s]; velocity_iterations, position_iterations: Box2D 2.3 solver iterations;
    substeps: sub-steps per step (Box2D 3.x); reference_max_step: largest internal RK4 step
    [s] of the reference engine (it takes ceil(dt / reference_max_step) per step).
    """

    dt: float = 1.0 / 120.0
    velocity_iterations: int = 8
    position_iterations: int = 3
    substeps: int = 2
    reference_max_step: float = 1.0 / 480.0

    def __post_init__(self) -> None:
        if not (self.dt > 0 and np.isfinite(self.dt)):
            raise ValueError(f"time step must be a positive number of seconds, got {self.dt}")
        if not (self.reference_max_step > 0 and np.isfinite(self.reference_max_step)):
            raise ValueError(
                f"reference_max_step must be a positive number of seconds, got "
                f"{self.reference_max_step}"
            )
        for name in ("velocity_iterations", "position_iterations", "substeps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")


class World(Protocol):
    """A built scene that can be stepped."""

    def advance(self, n_steps: int, rest_lengths: list[list[float]] | None = None) -> None:
        """Take `n_steps` steps. `rest_lengths[i][j]` is the rest length [m] of the scene's
        j-th active muscle during step i (None when no muscle is active)."""

    def positions(self) -> np.ndarray:
        """Mass positions [m], shape (n_masses, 2), float64."""

    def velocities(self) -> np.ndarray:
        """Mass velocities [m/s], shape (n_masses, 2), float64."""


class Engine(Protocol):
    name: str

    def build(self, scene: Scene, numerics: Numerics) -> World: ...


class EngineUnavailable(RuntimeError):
    """An engine's optional dependency is not installed."""


#: The engine used when none is named (chosen from `morpho bench`: see benchmarks/README.md).
DEFAULT_ENGINE = "box2d3"

#: Engine name -> module defining `ENGINE`.
ENGINES: dict[str, str] = {
    "box2d": "morpho.engines.box2d23",
    "reference": "morpho.engines.reference",
    "box2d3": "morpho.engines.box2d3",
    "pymunk": "morpho.engines.pymunk_engine",  # benchmark-only peer (the `bench` extra)
}


def get_engine(name: str) -> Engine:
    """The engine called `name` (see `ENGINES`)."""
    try:
        module = ENGINES[name]
    except KeyError:
        raise ValueError(f"unknown engine {name!r}; choose one of {', '.join(ENGINES)}") from None
    return importlib.import_module(module).ENGINE
