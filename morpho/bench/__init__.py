"""morpho benchmarks: run time against error (`accuracy`), speed (`speed`) and numerical
stability (`stability`), behind `morpho bench`. Results are CSV files and PNG plots, written
into `out_folder`."""

from __future__ import annotations

from pathlib import Path

from ..runfolder import default_folder, prepare_out_folder

__all__ = ["out_folder"]


def out_folder(name: str, out: Path | None = None) -> Path:
    """Benchmark `name`'s output folder: `out`, or a new runs/bench-NAME-DATE (so that a run
    never overwrites the committed results in benchmarks/results unless told to), made and
    checked writable (`runfolder.prepare_out_folder`)."""
    out = out or default_folder(f"bench-{name}")
    prepare_out_folder(out)
    return out
