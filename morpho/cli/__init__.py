"""The `morpho` command line: thin typer commands over the library API (`app.py` lists them,
`_common.py` holds what they share)."""

from .app import app, main

__all__ = ["app", "main"]
