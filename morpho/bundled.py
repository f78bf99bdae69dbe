"""Morphologies that ship inside the package, and name-or-path resolution."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from . import morphology
from .morphology import Morphology, MorphologyError, Problem

__all__ = ["bundled_morphologies", "load", "resolve"]


def _bundled_dir() -> Path:
    return Path(str(resources.files("morpho") / "morphologies"))


def bundled_morphologies() -> dict[str, Path]:
    """Name -> path of every bundled morphology file."""
    return {p.stem: p for p in sorted(_bundled_dir().glob("*.json"))}


def resolve(name_or_path: str | Path) -> Path:
    """An existing file as given (even a broken symlink or a loop, for the reader to name),
    else the bundled morphology of that name (with or without `.json`). A path with a folder
    part (`robot/quadruped.json`) is only ever that file: a typo in the folder is "no such
    file", never silently the bundled robot."""
    path = Path(name_or_path)
    if os.path.lexists(path):  # False, never an error, for a name too long or with a NUL
        return path
    bundled = bundled_morphologies()
    stem = path.name.removesuffix(".json")
    if len(path.parts) > 1:
        hint = f" (the bundled one is plain {stem!r})" if stem in bundled else ""
        raise MorphologyError(str(name_or_path), [Problem(path="", message="no such file" + hint)])
    if stem in bundled:
        return bundled[stem]
    hint = f"no such file, and no bundled morphology named {stem!r} (bundled: {', '.join(bundled)})"
    raise MorphologyError(str(name_or_path), [Problem(path="", message=hint)])


def load(name_or_path: str | Path) -> Morphology:
    """Load and validate a morphology file or a bundled morphology by name."""
    return morphology.load(resolve(name_or_path))
