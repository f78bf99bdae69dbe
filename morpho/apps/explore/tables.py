"""An exploration's tables: archive.csv (one row per elite) and progress.csv (one row per
iteration)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..._files import atomic_write, csv_text
from .state import ExploreResult

__all__ = ["archive_rows", "write_tables"]


def archive_rows(result: ExploreResult) -> list[dict[str, Any]]:
    """archive.csv: one row per elite (cell, descriptors, fitness, terms, class,
    cross-check, genes by name)."""
    s, ax = result.state, result.settings.axes
    rows = []
    for i, key in enumerate(s.keys()):
        cell = np.unravel_index(int(s.index[i]), (result.settings.cells,) * 2)
        info, check = s.info[key], s.checks.get(key)
        row: dict[str, Any] = {"cell_0": int(cell[0]), "cell_1": int(cell[1])}
        row.update({ax[j].key: float(s.measures[i, j]) for j in range(2)})
        row["fitness"] = float(s.fitness[i])
        row.update(info["terms"])
        row["class"] = info["class"]
        row["reference_fitness"] = _or_nan(check.reference_fitness if check else None)
        row["fitness_gap"] = _or_nan(check.fitness_gap if check else None)
        row["gap_flagged"] = int(check.flagged) if check else 0
        row.update(zip(result.layout.names, result.genome(i).tolist(), strict=True))
        rows.append(row)
    return rows


def _or_nan(value: float | None) -> float:
    return math.nan if value is None else value


def write_tables(result: ExploreResult, out: Path) -> None:
    """archive.csv (one row per elite) and progress.csv (one row per iteration) in `out`."""
    out = Path(out)
    rows = archive_rows(result)
    if rows:
        atomic_write(out / "archive.csv", csv_text(rows))
    else:
        atomic_write(out / "archive.csv", "")
    atomic_write(out / "progress.csv", csv_text([r.row() for r in result.state.history]))
