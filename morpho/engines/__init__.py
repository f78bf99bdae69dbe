"""Physics engines behind one contract (`base.Engine`, `base.World`), looked up by name.

`ENGINES` is the registry: a name, the module that defines `ENGINE`, the command that
installs the engine's binding, and the class of the engine's own settings (declared in
`numerics`, so that a setting is read and checked without the binding). Modules are imported
on first use, so an optional engine's binding is needed only when it is used; when it is
missing, `get_engine` raises `EngineUnavailable` with the install command. A new engine is one
module (defining `ENGINE`, an object following `base.Engine`), its settings class in `numerics`
and one line here; the contract test (tests/test_contract.py) and the benchmarks pick it up
from the registry.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from ..errors import EngineUnavailable, SettingsError
from ..runfolder import interrupts_deferred
from .base import Engine, World
from .numerics import (
    Box2D3Numerics,
    Box2DNumerics,
    EulerNumerics,
    Numerics,
    PymunkNumerics,
    ReferenceNumerics,
)

__all__ = [
    "Box2D3Numerics",
    "Box2DNumerics",
    "DEFAULT_ENGINE",
    "ENGINES",
    "Engine",
    "EngineUnavailable",
    "EulerNumerics",
    "Numerics",
    "PymunkNumerics",
    "ReferenceNumerics",
    "Registration",
    "World",
    "available",
    "available_engines",
    "check_engine",
    "check_engine_name",
    "get_engine",
    "numerics_class",
]


@dataclass(frozen=True)
class Registration:
    """Where an engine lives: its module, the command that installs its binding, the class of
    its settings (`numerics`, a `Numerics` subclass), its role:
    "evolve" (an engine to evolve with), "check" (the yardstick of cross-checks) or "peer" (a
    benchmark-only comparison), and whether it is `compiled` (a numba kernel: compiled on
    first use in a process, a whole batch per call, so benchmarks warm it and time batches),
    and whether the periodic shortcut is on by default for it (`periodic`: only where its p90
    fitness error is <= 0.001, docs/speed.md, "The periodic shortcut")."""

    module: str
    install: str
    numerics: type[Numerics]
    role: str = "evolve"
    compiled: bool = False
    periodic: bool = False


#: The engine used when none is named (chosen from `morpho bench`: see benchmarks/README.md).
DEFAULT_ENGINE = "box2d3"

#: Engine name -> registration.
ENGINES: dict[str, Registration] = {
    "box2d": Registration(
        "morpho.engines.box2d", "pip install Box2D==2.3.10", Box2DNumerics, periodic=True
    ),
    "reference": Registration(
        "morpho.engines.reference", "pip install numba", ReferenceNumerics, "check", True
    ),
    "box2d3": Registration(
        "morpho.engines.box2d3", "pip install pyb2d3==0.11.1", Box2D3Numerics, periodic=True
    ),
    "euler": Registration(
        "morpho.engines.euler", "pip install numba", EulerNumerics, compiled=True, periodic=True
    ),
    "pymunk": Registration(
        "morpho.engines.pymunk", "pip install 'morpho[bench]'", PymunkNumerics, "peer"
    ),
}


def check_engine() -> str:
    """The name of the engine whose role is "check" (the cross-checks' yardstick)."""
    return next(n for n, r in ENGINES.items() if r.role == "check")


def check_engine_name(name: str, field: str = "engine") -> str:
    """`name` if it is registered; SettingsError naming `field` and the choices otherwise."""
    if name not in ENGINES:
        raise SettingsError(f"{field}: unknown engine {name!r}; choose one of {', '.join(ENGINES)}")
    return name


def numerics_class(name: str) -> type[Numerics]:
    """The class of engine `name`'s settings; SettingsError if there is no such engine."""
    return ENGINES[check_engine_name(name)].numerics


def get_engine(name: str) -> Engine:
    """The engine called `name`; SettingsError if there is none, EngineUnavailable (with the
    install command) if its binding is not installed."""
    registration = ENGINES[check_engine_name(name)]
    try:
        # A binding's native initialisation calls back into Python (pyb2d3's nanobind builds
        # enums); a signal handler raising there aborts the process (std::terminate).
        with interrupts_deferred():
            module = importlib.import_module(registration.module)
    except ImportError as e:
        if (e.name or "").startswith("morpho"):
            raise  # a bug in morpho, not a missing binding
        raise EngineUnavailable(
            f"the {name!r} engine needs {e.name or 'a package that is not installed'}: "
            f"{registration.install}"
        ) from None
    engine: Engine = module.ENGINE
    return engine


def available(name: str) -> bool:
    """Whether engine `name` is registered and its binding importable."""
    try:
        get_engine(name)
    except EngineUnavailable:
        return False
    return True


def available_engines(role: str | None = None) -> list[str]:
    """The registered engines (of `role`, if given) whose bindings are installed, in registry
    order."""
    return [n for n, r in ENGINES.items() if role in (None, r.role) and available(n)]
