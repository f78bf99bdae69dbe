"""Morphologies that ship inside the package, and name-or-path resolution."""

from __future__ import annotations

import contextlib
import json
import os
from importlib import resources
from pathlib import Path

from . import morphology
from ._files import atomic_write, read_bytes, read_json
from .errors import MorphoError, MorphologyError, OptionError, Problem
from .morphology import Morphology

__all__ = [
    "bundled_morphologies",
    "has_folder_part",
    "load",
    "resolve",
    "run_file_kind",
    "write_copy",
]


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
    if has_folder_part(name_or_path):
        hint = f" (the bundled one is plain {stem!r})" if stem in bundled else ""
        raise MorphologyError(str(name_or_path), [Problem(path="", message="no such file" + hint)])
    if stem in bundled:
        return bundled[stem]
    hint = f"no such file, and no bundled morphology named {stem!r} (bundled: {', '.join(bundled)})"
    raise MorphologyError(str(name_or_path), [Problem(path="", message=hint)])


def has_folder_part(name_or_path: str | Path) -> bool:
    """Whether a name as typed has a folder part (`./quadruped`, `.//quadruped.json`,
    `robots/mine.json`): pathlib drops a leading `./`, the typed string keeps it."""
    text = str(name_or_path)
    return len(Path(text).parts) > 1 or any(sep in text for sep in (os.sep, os.altsep) if sep)


def load(name_or_path: str | Path) -> Morphology:
    """Load and validate a morphology file or a bundled morphology by name; a run's own file
    given instead (best.json, run.json, checkpoint.json, history.csv) is named as such."""
    path = resolve(name_or_path)
    try:
        return morphology.load(path)
    except MorphologyError:
        kind = run_file_kind(path)
        if kind is None:
            raise
        hint = RUN_FILE_HINTS[kind].format(path=path)
        raise MorphologyError(str(path), [Problem(path="", message=hint)]) from None


#: What to do with a run's file given where a morphology is expected, by kind.
RUN_FILE_HINTS = {
    "best.json": "this is a best.json (a run's champion), not a morphology: use "
    "`morpho simulate ROBOT --genome {path}`",
    "run.json": "this is a run.json (a run's record), not a morphology: give the run folder "
    "(`morpho render RUN`), or its champion as `--genome RUN/best.json`",
    "checkpoint.json": "this is a checkpoint.json (a run's state), not a morphology: continue "
    "the run with `morpho evolve --resume RUN`",
    "history.csv": "this is a history.csv (a run's fitness per generation), not a morphology: "
    "compare runs with `morpho compare RUN ...`",
}


def run_file_kind(path: Path) -> str | None:
    """Which of a run's files `path` holds (a key of `RUN_FILE_HINTS`), None for anything else
    (read through the bounded reader; unreadable is None)."""
    if path.suffix.lower() == ".csv":
        try:
            header = read_bytes(path)[:4096]
        except MorphoError:
            return None
        return "history.csv" if header.startswith(b"generation,") else None
    try:
        data = read_json(path)
    except MorphoError:
        return None
    if not isinstance(data, dict):
        return None
    if "parameters" in data and "genome" in data:
        return "best.json"
    if "versions" in data and "ga" in data:
        return "run.json"
    if str(data.get("format", "")).startswith("morpho-checkpoint"):
        return "checkpoint.json"
    return None


def write_copy(robot: str, file: Path, force: bool = False) -> None:
    """Write an editable copy of the bundled `robot` to `file` (a .json; its missing folders
    are made, and removed again if it cannot be written), named after the file's stem when
    that is a valid name, in the compact layout with a "$schema" for editors. OptionError (one
    line naming the file) for another robot, suffix, a folder, an existing file without
    `force`, or a file that cannot be written."""
    bundled_files = bundled_morphologies()
    if robot not in bundled_files:
        raise OptionError(
            f"{robot!r} is not a bundled robot; choose one of {', '.join(bundled_files)}"
        )
    if file.suffix.lower() != ".json":
        raise OptionError(f"{file}: expected a file ending in .json")
    if file.is_dir() or (file.exists() and not force):
        raise OptionError(
            f"{file}: {'is a folder' if file.is_dir() else 'exists; add --force to replace it'}"
        )
    data = json.loads(bundled_files[robot].read_text())
    data.pop("$schema", None)
    name = robot if morphology.name_problem(file.stem) else file.stem
    copy = {"$schema": morphology.SCHEMA_ID, **data, "name": name}
    morphology.from_data(copy, str(file))  # a valid file (a name from FILE could be too long)
    missing = [folder for folder in (file.parent, *file.parent.parents) if not folder.exists()]
    try:
        file.parent.mkdir(parents=True, exist_ok=True)  # `robots/mine.json` makes robots/
        atomic_write(file, morphology.compact_json(copy))
    except OSError as e:
        for folder in missing:  # innermost first: no empty folder left behind
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise OptionError(f"{file}: cannot write there ({e.strerror})") from None
