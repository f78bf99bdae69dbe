"""First use of a compiled (numba) kernel: where its cache lives, and one line on stderr while
it compiles.

numba caches each compiled function (`cache=True`) beside its source (`__pycache__`), else in
the user's cache directory (~/.cache/numba); when neither is writable a kernel could not be
defined at all, so `choose_cache_dir` (called before numba is imported) points NUMBA_CACHE_DIR
at a temporary directory then. `compiled` compiles a kernel function for its arguments' types
before its first call in a process and says so on stderr when that compiles rather than loads
from the cache (docs/reference.md, "Start-up").
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

__all__ = ["JIT_OPTIONS", "choose_cache_dir", "compiled"]

#: Options of every compiled kernel function: cached; error_model="numpy": x / 0 is inf as in
#: numpy (not ZeroDivisionError); nogil: batches on different Python threads (a threaded Dask
#: worker) run at the same time.
JIT_OPTIONS: dict[str, Any] = {"cache": True, "error_model": "numpy", "nogil": True}

_ready: set[int] = set()


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def choose_cache_dir() -> None:
    """Set NUMBA_CACHE_DIR to a temporary directory when numba could cache neither beside the
    package nor in the user's cache directory (an explicit setting wins)."""
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    here = Path(__file__).parent / "__pycache__"
    user = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "numba"
    if _writable(here) or _writable(user):
        return
    os.environ["NUMBA_CACHE_DIR"] = str(Path(tempfile.gettempdir()) / "morpho-numba-cache")


def compiled(label: str, function: Any, args: tuple) -> None:
    """Make sure numba's `function` is compiled (or loaded from its cache) for `args`' types;
    the first time in a process that it compiles, print one line on stderr with how long it
    took (`label` names the kernel)."""
    key = id(function)
    if key in _ready or not hasattr(function, "overloads"):  # NUMBA_DISABLE_JIT: plain Python
        return
    import numba

    signature = tuple(numba.typeof(a) for a in args)
    if signature in function.overloads:
        _ready.add(key)
        return
    misses = sum(function.stats.cache_misses.values())
    t0 = time.perf_counter()
    function.compile(signature)
    if sum(function.stats.cache_misses.values()) > misses:
        name = function.py_func.__name__
        print(
            f"compiling the {label} kernel ({name}, first use; cached for the next run) ... "
            f"{time.perf_counter() - t0:.1f} s",
            file=sys.stderr,
            flush=True,
        )
    _ready.add(key)
