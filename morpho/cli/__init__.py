"""The `morpho` command line: thin typer commands over the library API.

`app` (`cli.app`) registers the commands of one module per group: `evolve`, `files` (simulate,
validate, schema, list), `render` (show, render), `reproduce`, `crosscheck` and `bench`;
`_common` holds the error guard, the shared options and their parsing; what a run does in its
folder is the library's (`evolve_run`, `runfolder`, `report.replay_settings`).
"""

from .app import app, main

__all__ = ["app", "main"]
