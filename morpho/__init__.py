"""morpho: evolve the behaviour of 2-D spring-mass robots (Uehara, Yokoi & Kakazu) in Box2D.

Library API (the CLI is a thin layer over it)::

    import morpho
    robot = morpho.load("quadruped.json")             # a path or a bundled name
    trial = morpho.run_trial(robot)                   # one trial with the file's parameters
    run = morpho.evolve(morpho.apply_experiment(robot, 3), morpho.EvolutionSettings(generations=5))
    print(run.best.fitness, run.best.terms)

The names below are imported on first use, so `import morpho.render` (or any one module) loads
only what that module needs; submodules are reachable as attributes too (`morpho.fitness`).
"""

from __future__ import annotations

import _signal  # type: ignore[import-not-found]  # built in: `signal` imports enum
import sys as _sys

#: SIGINTs received while the command line (`python -m morpho`, `morpho`) starts, before
#: `__main__.main` takes over: recorded, not raised mid-import (main exits 130 for them).
_STARTUP_SIGNALS: list[int] = []


def _record_startup_signal(signum: int, frame: object) -> None:
    _STARTUP_SIGNALS.append(signum)


if _sys.argv[:1] == ["-m"] or _sys.argv[0].rsplit("/", 1)[-1] == "morpho":
    _signal.signal(_signal.SIGINT, _record_startup_signal)

import importlib  # noqa: E402
from typing import TYPE_CHECKING, Any  # noqa: E402

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_API = {
    "EXPERIMENTS": "experiments",
    "EngineUnavailable": "errors",
    "EvolutionResult": "evolution",
    "EvolutionSettings": "evolution",
    "GASettings": "ga",
    "GenomeLayout": "genome",
    "MorphoError": "errors",
    "Morphology": "morphology",
    "MorphologyError": "errors",
    "Numerics": "engines",
    "Parameters": "genome",
    "SettingsError": "errors",
    "TrialResult": "trial",
    "TrialSettings": "trial",
    "apply_experiment": "experiments",
    "bundled_morphologies": "bundled",
    "evolve": "evolution",
    "load": "bundled",
    "run_trial": "trial",
}

__all__ = sorted(_API)

if TYPE_CHECKING:
    from .bundled import bundled_morphologies as bundled_morphologies
    from .bundled import load as load
    from .engines import Numerics as Numerics
    from .errors import EngineUnavailable as EngineUnavailable
    from .errors import MorphoError as MorphoError
    from .errors import MorphologyError as MorphologyError
    from .errors import SettingsError as SettingsError
    from .evolution import EvolutionResult as EvolutionResult
    from .evolution import EvolutionSettings as EvolutionSettings
    from .evolution import evolve as evolve
    from .experiments import EXPERIMENTS as EXPERIMENTS
    from .experiments import apply_experiment as apply_experiment
    from .ga import GASettings as GASettings
    from .genome import GenomeLayout as GenomeLayout
    from .genome import Parameters as Parameters
    from .morphology import Morphology as Morphology
    from .trial import TrialResult as TrialResult
    from .trial import TrialSettings as TrialSettings
    from .trial import run_trial as run_trial


def __getattr__(name: str) -> Any:
    if name in _API:
        return getattr(importlib.import_module(f".{_API[name]}", __name__), name)
    try:
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError as e:
        if e.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
