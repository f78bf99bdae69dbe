"""`morpho compare`: several runs side by side."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..apps.compare import compare as compare_runs
from ..apps.compare import plain, prepare
from . import options as opt
from ._common import guard

__all__ = ["compare"]


@guard
def compare(
    runs: Annotated[list[Path], typer.Argument(help="Run folders (one or more).")],
    out: Annotated[
        Path | None, opt.out_option("Folder for the pictures.", "runs/compare-DATE")
    ] = None,
    force: Annotated[
        bool, typer.Option(help="Replace the comparison in --out, or write it inside a run folder.")
    ] = False,
) -> None:
    """Compare runs: fitness curves overlaid, the champion's behaviour class per generation,
    and the final figures side by side (printed, and in OUT/compare.md).

    Example: morpho compare runs/try runs/try-dt60 -o runs/cmp
    """
    summaries, out = prepare(runs, out, force)
    rows = compare_runs(summaries, out)
    typer.echo(plain(rows))
    typer.echo(f"wrote {out}/compare.md, compare_fitness.png, compare_classes.png")
