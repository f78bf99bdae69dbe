"""The errors morpho raises about what it was given. A leaf: it imports nothing from morpho.

Every one derives from `MorphoError`, whose message is meant for the user as it stands (one line
per problem, naming the file, the field or the option). The command line prints a `MorphoError`
as `error: ...` lines with exit status 2; any other exception is a bug and keeps its traceback.
A trial never raises for what the physics does (a blow-up is a flag on the result); it raises
only for what it was asked (bad settings, parameters of the wrong shape, a missing engine).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = [
    "CheckpointError",
    "DependencyMissing",
    "EngineUnavailable",
    "InputError",
    "MorphoError",
    "MorphologyError",
    "NumericalDampingWarning",
    "OptionError",
    "Problem",
    "SettingsError",
    "UnreadableFile",
]


@dataclass(frozen=True, kw_only=True)
class Problem:
    """One thing wrong with an input file: where (a JSON path, or an XML element for a
    sodaconstructor file) and what; line and column (1-based) of the offending value if known."""

    path: str
    message: str
    line: int | None = None
    column: int | None = None

    def __str__(self) -> str:
        text = f"{self.path}: {self.message}" if self.path else self.message
        return text if self.line is None else f"{text} (line {self.line}, column {self.column})"


class MorphoError(Exception):
    """Base of every error about morpho's input; the message is for the user."""


class MorphologyError(MorphoError, ValueError):
    """A morphology could not be read; `problems` lists every problem found (JSON paths)."""

    def __init__(self, source: str, problems: Sequence[Problem]):
        self.source = source
        self.problems = list(problems)
        super().__init__("\n".join(f"{source}: {p}" for p in self.problems))


class SettingsError(MorphoError, ValueError):
    """A setting or parameter out of its domain or of the wrong shape; the message names the
    field and what it expects."""


class CheckpointError(MorphoError, ValueError):
    """A checkpoint that cannot be used: missing, corrupt, or of another morphology/settings."""


class OptionError(MorphoError):
    """What was asked for cannot be done as given (a resume that disagrees with its
    checkpoint, a run too large for the memory): the message names the option as typed. The
    command line's `UserError` is this class."""


class InputError(MorphoError, ValueError):
    """A file or folder that is not what it should be (a run's best.json, a run folder)."""


class DependencyMissing(MorphoError, RuntimeError):
    """An optional package or program is not installed; the message says how to install it."""


class EngineUnavailable(DependencyMissing):
    """An engine's optional binding is not installed; the message gives the install command."""


class UnreadableFile(InputError):
    """A file morpho cannot read as it must (missing, not a regular file, too large, nested too
    deeply, not UTF-8, not JSON): `source` names it, `reason` says why (one line)."""

    def __init__(self, source: str, reason: str):
        self.source = source
        self.reason = reason
        super().__init__(f"{source}: {reason}")


class NumericalDampingWarning(UserWarning):
    """An engine cannot represent a joint's damping at its step: its integrator's own numerical
    damping (about omega h) exceeds what it can compensate (docs/engines.md). The trial runs,
    over-damped; a smaller step removes the warning."""
