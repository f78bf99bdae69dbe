"""`morpho watch`: a live web page of a run folder while `morpho evolve` writes it."""

from __future__ import annotations

import webbrowser
from pathlib import Path
from typing import Annotated

import typer

from ..apps.watch import watch_run
from ._common import guard

__all__ = ["watch"]


@guard
def watch(
    run: Annotated[Path, typer.Argument(help="The run folder (`morpho evolve --out RUN`).")],
    port: Annotated[
        int, typer.Option(min=0, max=65535, help="Port on 127.0.0.1 (0: a free one).")
    ] = 0,
    open_browser: Annotated[
        bool, typer.Option("--open", help="Open the page in the default web browser.")
    ] = False,
) -> None:
    """Serve a page that follows a run as its generations finish: fitness curves, the
    current champion playing, the behaviour classes of the champions.

    Start it beside (before or after) `morpho evolve ... --out RUN`; it only reads RUN's
    checkpoint.json (and simulates the champion once when the page first shows it). The page
    is served on 127.0.0.1 only, to requests addressed to 127.0.0.1 or localhost; Ctrl-C stops
    it (exit status 130).

    Example: morpho evolve quadruped.json --experiment 3 --out runs/try & morpho watch runs/try
    """
    server = watch_run(run, port)
    typer.echo(f"watching {run} at {server.url} (Ctrl-C to stop)", err=False)
    if open_browser:
        webbrowser.open(server.url)
    try:  # Ctrl-C: the guard's one line, exit status 130
        server.serve_forever(poll_interval=0.2)
    finally:
        server.stopped.set()
        server.server_close()
