"""`morpho compare`: several runs side by side."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Annotated

import typer

from ..apps.compare import FILES, read_runs
from ..apps.compare import compare as compare_runs
from ..runfolder import check_kind, check_output, prepare_out_folder
from ._common import UserError, guard

__all__ = ["register"]


def compare(
    runs: Annotated[list[Path], typer.Argument(help="Run folders (one or more).")],
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Folder for the pictures (default: runs/compare-DATE)."),
    ] = None,
    force: Annotated[
        bool,
        typer.Option(help="Replace the comparison in --out, or write it inside a run folder."),
    ] = False,
) -> None:
    """Compare runs: fitness curves overlaid, the champion's behaviour class per generation,
    and the final figures side by side (printed, and in OUT/compare.md).

    Example: morpho compare runs/try runs/try-dt60 -o runs/cmp
    """
    missing = [str(r) for r in runs if not r.is_dir()]
    if missing:
        raise UserError(f"not a folder: {', '.join(missing)}")
    for run in runs:
        check_kind(run, "evolve", "morpho compare")
    summaries = read_runs(runs)  # before the output folder: bad input writes nothing
    out = out or Path("runs") / f"compare-{datetime.now():%Y%m%d-%H%M%S}"
    for name in FILES:
        check_output(out / name, force)
    prepare_out_folder(out)
    rows = compare_runs(summaries, out)
    widths = [max(len(row[k]) for row in rows) for k in range(len(rows[0]))]
    for row in rows:
        typer.echo("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
    typer.echo(f"wrote {out}/compare.md, compare_fitness.png, compare_classes.png")


def register(app: typer.Typer) -> None:
    """Add the command to the `morpho` app."""
    app.command()(guard(compare))
