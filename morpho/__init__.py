"""morpho: evolve the behaviour of 2-D spring-mass robots (Uehara, Yokoi & Kakazu) in Box2D.

Library API (the CLI is a thin layer over it)::

    import morpho
    robot = morpho.load("quadruped.json")             # a path or a bundled name
    trial = morpho.run_trial(robot)                   # one trial with the file's parameters
    run = morpho.evolve(morpho.apply_experiment(robot, 3), morpho.EvolutionSettings(generations=5))
    print(run.best.fitness, run.best.terms)
    # A run's champion replayed with the physics it was evolved with (engine, step, trial time):
    robot3 = morpho.apply_experiment(robot, 3)
    params = morpho.genome.load_parameters("runs/try/best.json", robot3)
    trial = morpho.run_trial(robot3, params, morpho.run_physics("runs/try/best.json").trial)

The names below are imported on first use, so `import morpho.render` (or any one module) loads
only what that module needs; submodules are reachable as attributes too (`morpho.fitness`).
"""

from __future__ import annotations

import _signal  # type: ignore[import-not-found]  # built in: `signal` imports enum
import sys

#: SIGINTs received while the command line (`python -m morpho`, `morpho`) starts, before
#: `__main__.main` takes over: recorded, not raised mid-import (main exits 130 for them).
_STARTUP_SIGNALS: list[int] = []


def _record_startup_signal(signum: int, frame: object) -> None:
    _STARTUP_SIGNALS.append(signum)


def _starts_the_command() -> bool:
    """This import is `python -m morpho`'s or the `morpho` script's, not a program's that uses
    the library (`python -m other` importing morpho also has sys.argv[0] == "-m" meanwhile)."""
    if sys.argv[:1] == ["-m"]:
        argv = sys.orig_argv
        return "-m" in argv[1:] and argv[argv.index("-m", 1) + 1 :][:1] == ["morpho"]
    # (a worker process spawned by the command has the command's argv too, but not its orig_argv)
    return (
        sys.argv[0].rsplit("/", 1)[-1] == "morpho" and "--multiprocessing-fork" not in sys.orig_argv
    )


if _starts_the_command():
    _signal.signal(_signal.SIGINT, _record_startup_signal)

import contextlib  # noqa: E402
import functools  # noqa: E402
import importlib  # noqa: E402
import os  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Iterator  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import TYPE_CHECKING, Any, TextIO  # noqa: E402

#: The release (PEP 440; the same as pyproject.toml's). `version_label()` adds the commit.
__version__ = "0.2.0.dev0"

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
    "run_physics": "report",
    "run_trial": "trial",
}

__all__ = sorted([*_API, "version_label"])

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
    from .report import run_physics as run_physics
    from .trial import TrialResult as TrialResult
    from .trial import TrialSettings as TrialSettings
    from .trial import run_trial as run_trial


#: The environment variable that asks a process for one-line warnings (`one_line_warnings`
#: sets it for the worker processes a command spawns; their `import morpho` reads it).
WARNING_LINES_ENV = "MORPHO_WARNING_LINES"


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    """`warnings.showwarning` as one line, `warning: MESSAGE`, on `file` (default stderr);
    Python's own display adds the file, the line number and the source line."""
    text = " ".join(str(message).split())
    stream: Any = file or sys.stderr
    try:
        stream.write(f"warning: {text}\n")
        stream.flush()
    except (OSError, ValueError):
        pass  # stderr closed: a warning is never worth a crash


@contextlib.contextmanager
def one_line_warnings() -> Iterator[None]:
    """Inside: every warning of this process and of the processes it spawns is one line
    `warning: MESSAGE` (the command line runs every command inside); Python's own display and
    the environment are back afterwards."""
    previous, env = warnings.showwarning, os.environ.get(WARNING_LINES_ENV)
    warnings.showwarning = _show_warning
    os.environ[WARNING_LINES_ENV] = "1"
    try:
        yield
    finally:
        warnings.showwarning = previous
        if env is None:
            os.environ.pop(WARNING_LINES_ENV, None)
        else:
            os.environ[WARNING_LINES_ENV] = env


if os.environ.get(WARNING_LINES_ENV) == "1":  # a worker process of a command
    warnings.showwarning = _show_warning


@functools.cache
def version_label() -> str:
    """The version as `morpho -V` and run.json state it: `0.2.0.dev0 (git 1802e8c)` when this
    package runs from a git checkout (the commit checked out), else just `__version__`."""
    import subprocess

    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists() or not (root / "pyproject.toml").is_file():
        return __version__  # an installed package, not a checkout
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return __version__  # no git, or not a repository after all
    return f"{__version__} (git {commit})" if commit else __version__


def __dir__() -> list[str]:
    """The public names (imported on first use) with the module's own."""
    return sorted({*globals(), *_API})


def __getattr__(name: str) -> Any:
    if name in _API:
        return getattr(importlib.import_module(f".{_API[name]}", __name__), name)
    try:
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError as e:
        if e.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
