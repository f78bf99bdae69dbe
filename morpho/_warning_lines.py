"""Warnings as one line: the command line shows every warning as `warning: MESSAGE` on stderr
(Python's own display adds the file, the line number and the source line). A leaf module.

The command line's runner installs the display for its process and sets `ENV` = "1" so that
the worker processes it spawns install it too (`morpho/__init__.py` reads it at import).
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from collections.abc import Iterator
from typing import Any, TextIO

__all__ = ["ENV", "install", "one_line", "show_warning"]

#: The environment variable that asks a (worker) process for one-line warnings.
ENV = "MORPHO_WARNING_LINES"


def show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    """`warnings.showwarning` as one line, `warning: MESSAGE`, on `file` (default stderr)."""
    text = " ".join(str(message).split())
    stream: Any = file or sys.stderr
    try:
        stream.write(f"warning: {text}\n")
        stream.flush()
    except (OSError, ValueError):
        pass  # stderr closed: a warning is never worth a crash


def install() -> None:
    """Show every warning of this process as one line from now on."""
    warnings.showwarning = show_warning


@contextlib.contextmanager
def one_line() -> Iterator[None]:
    """Inside: every warning of this process and of the processes it spawns is one line
    (`show_warning`); Python's own display and the environment are back afterwards."""
    previous, env = warnings.showwarning, os.environ.get(ENV)
    warnings.showwarning = show_warning
    os.environ[ENV] = "1"
    try:
        yield
    finally:
        warnings.showwarning = previous
        if env is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = env
