"""morpho benchmarks: run time against error (`accuracy`), speed (`speed`) and numerical
stability (`stability`), fitness against the converged reference (`fitness`) and paper
experiment 3 end to end (`experiment`), behind `morpho bench`; and the measurements behind
particular figures of the docs, one program each, run as `python -m morpho.bench.NAME --help`
(benchmarks/README.md says what each measures). Results are CSV files and PNG plots, by default
in benchmarks/results/ (run from the repository's root); a `morpho bench` command writes into
`out_folder`."""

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
