"""Reading and writing files: the input boundary (`read_bytes`, `read_text`, `read_json`,
`model_lines`), atomic writes, folder locks, and matplotlib figures as PNG. A leaf: it imports
only `morpho.errors`.

Every file morpho reads goes through `read_bytes`: only a regular file is read (a FIFO or a
device is refused without blocking: opened non-blocking, checked with fstat before any read),
at most `MAX_FILE_BYTES`; `read_json` also bounds the nesting depth before parsing (so no
recursion limit is ever reached) and refuses duplicate keys. Errors are `UnreadableFile`, one
line naming the file.

Every file morpho writes goes through `atomic_write` (a temporary file created with O_EXCL and
O_NOFOLLOW in the same folder, then renamed over the target, never through a symlink), so a
reader never sees half a file; `remove_stale_temps` deletes what a killed writer left.
matplotlib is imported only when a figure is drawn, with the file-only Agg backend.
"""

from __future__ import annotations

import csv
import errno
import fcntl
import io
import json
import os
import re
import stat
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .errors import UnreadableFile

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_JSON_DEPTH",
    "atomic_write",
    "csv_text",
    "json_depth",
    "json_path",
    "lock_folder",
    "model_lines",
    "no_duplicate_keys",
    "parse_json",
    "pyplot",
    "read_bytes",
    "read_json",
    "read_text",
    "refuse_constant",
    "remove_stale_temps",
    "save_figure",
]

#: Largest file morpho reads [bytes] (a checkpoint of a 2000-mass robot is far smaller).
MAX_FILE_BYTES = 16 * 1024 * 1024
#: Deepest JSON nesting morpho reads (its own files nest at most 6 levels).
MAX_JSON_DEPTH = 64

_TEMP = re.compile(r"^\..+\.[A-Za-z0-9_]{8}\.tmp$")  # what atomic_write's mkstemp names
_JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.S)


def read_bytes(path: str | Path, limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of the regular file `path`, at most `limit` of them; `UnreadableFile` (one line
    naming the file) for anything else: missing, a folder, a FIFO, a device, too large."""
    source = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise UnreadableFile(source, _os_reason(e)) from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise UnreadableFile(source, "is a directory")
        if not stat.S_ISREG(info.st_mode):
            kind = "a FIFO" if stat.S_ISFIFO(info.st_mode) else "a device or socket"
            raise UnreadableFile(source, f"not a regular file ({kind})")
        if info.st_size > limit:
            raise UnreadableFile(source, f"file is larger than {_size(limit)}")
        with os.fdopen(fd, "rb", closefd=False) as f:
            raw = f.read(limit + 1)
    except OSError as e:
        raise UnreadableFile(source, _os_reason(e)) from None
    finally:
        os.close(fd)
    if len(raw) > limit:  # grew while being read
        raise UnreadableFile(source, f"file is larger than {_size(limit)}")
    return raw


def read_text(path: str | Path, limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text (a byte-order mark tolerated) of the regular file `path`, read with
    `read_bytes`; `UnreadableFile` naming the file if it is not UTF-8."""
    raw = read_bytes(path, limit)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise UnreadableFile(str(path), f"not UTF-8 text ({e.reason} at byte {e.start})") from None


def _os_reason(e: OSError) -> str:
    if e.errno == errno.ENOENT:
        return "no such file"
    if e.errno == errno.EISDIR:
        return "is a directory"
    return f"cannot read: {e.strerror}"


def _size(limit: int) -> str:
    return f"{limit / 2**20:g} MiB" if limit >= 2**20 else f"{limit} bytes"


def json_depth(raw: bytes) -> int:
    """The deepest nesting of arrays and objects in JSON text `raw` (0 for a scalar), counted
    without parsing: brackets inside strings do not count."""
    text = np.frombuffer(_JSON_STRING.sub(b'""', raw), dtype=np.uint8)
    opens = (text == ord("[")) | (text == ord("{"))
    closes = (text == ord("]")) | (text == ord("}"))
    where = np.flatnonzero(opens | closes)
    if len(where) == 0:
        return 0
    return int(np.cumsum(np.where(opens[where], 1, -1)).max(initial=0))


def read_json(
    path: str | Path,
    limit: int = MAX_FILE_BYTES,
    max_depth: int = MAX_JSON_DEPTH,
    constants: bool = True,
) -> Any:
    """The JSON value in file `path` (UTF-8, a byte-order mark tolerated), read with
    `read_bytes`; nesting deeper than `max_depth`, duplicate keys and (unless `constants`)
    NaN/Infinity are refused. `UnreadableFile` naming the file for every problem."""
    return parse_json(read_bytes(path, limit), str(path), max_depth, constants)


def parse_json(
    raw: bytes, source: str, max_depth: int = MAX_JSON_DEPTH, constants: bool = True
) -> Any:
    """`read_json` for bytes already read; `source` names them in errors."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise UnreadableFile(source, f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    depth = json_depth(raw)
    if depth > max_depth:
        raise UnreadableFile(
            source, f"JSON nested {depth} levels deep; morpho reads at most {max_depth}"
        )
    try:
        return json.loads(
            text,
            object_pairs_hook=no_duplicate_keys,
            parse_constant=None if constants else refuse_constant,
        )
    except json.JSONDecodeError as e:
        raise UnreadableFile(
            source, f"invalid JSON: {e.msg} (line {e.lineno}, column {e.colno})"
        ) from None
    except ValueError as e:  # a duplicate key or a refused constant
        raise UnreadableFile(source, f"invalid JSON: {e}") from None
    except RecursionError:  # not reached below max_depth; a last guard
        raise UnreadableFile(source, "JSON nested too deeply") from None


def refuse_constant(token: str) -> float:
    """`json.loads`' parse_constant: NaN, Infinity and -Infinity are refused (ValueError)."""
    raise ValueError(f"{token} is not valid JSON")


def no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """`json.loads`' object_pairs_hook: an object naming a key twice is refused (ValueError)."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


def json_path(loc: tuple[int | str, ...]) -> str:
    """A pydantic error location as a JSON path: ("masses", 0, "id") -> "$.masses[0].id"."""
    path = "$"
    for part in loc:
        path += f"[{part}]" if isinstance(part, int) else f".{part}"
    return path


def model_lines(source: str, error: Any, at: tuple[int | str, ...] = ()) -> list[str]:
    """A pydantic ValidationError as `source: $.path: message` lines (one per problem, at most
    20 and a count of the others); `at`: where the validated value sits in the file."""
    lines = []
    for e in error.errors(include_url=False):
        loc = at + tuple(
            p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-"))
        )
        message = "unknown field" if e["type"] == "extra_forbidden" else e["msg"]
        lines.append(f"{source}: {json_path(loc)}: {message}")
    if len(lines) > 20:
        lines = [*lines[:20], f"{source}: ... and {len(lines) - 20} more problems"]
    return lines


def lock_folder(folder: Path) -> int:
    """An exclusive lock (flock) on `folder`, held while the returned descriptor is open (until
    it is closed or the process ends); BlockingIOError if another process holds it."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BaseException:
        os.close(fd)
        raise
    return fd


def remove_stale_temps(folder: Path) -> list[Path]:
    """Delete the temporary files `atomic_write` left in `folder` when its process was killed
    (call with the folder locked); the paths removed."""
    removed = []
    for entry in os.scandir(folder):
        if _TEMP.match(entry.name) and entry.is_file(follow_symlinks=False):
            Path(entry.path).unlink(missing_ok=True)
            removed.append(Path(entry.path))
    return removed


def atomic_write(path: Path, data: str | bytes) -> None:
    """Write `data` to `path` so that `path` is either the old file or the complete new one."""
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else data
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as e:  # named after the file meant, not the temporary one
        raise OSError(e.errno, f"cannot write: {e.strerror}", str(path)) from None
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual file mode
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError):  # a full disk, a quota: named after the file meant
            raise OSError(e.errno, f"cannot write: {e.strerror}", str(path)) from None
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def csv_text(rows: list[dict[str, Any]]) -> str:
    """CSV of `rows` (dicts with the same keys, in the first row's order), header first."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def pyplot() -> Any:
    """matplotlib.pyplot with the file-only Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path) -> Path:
    """Save a matplotlib figure as PNG atomically, close it, and return the path."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    pyplot().close(fig)
    atomic_write(Path(path), buf.getvalue())
    return Path(path)
