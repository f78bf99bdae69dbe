"""Helpers shared by the benchmarks: timing, machine load, CSV output, progress."""

from __future__ import annotations

import csv
import io
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

from ..report import atomic_write, pyplot
from ..report import save_figure as report_save_figure

__all__ = [
    "Progress",
    "load_average",
    "median_spread",
    "pyplot",
    "save_figure",
    "timed",
    "write_csv",
]

#: progress(done, total, what): called by a benchmark as it goes (None: silent).
Progress = Callable[[int, int, str], None] | None


def timed(fn: Callable[[], object], repeats: int) -> tuple[list[float], object]:
    """Wall times [s] of `repeats` calls of `fn`, and the last call's return value."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return times, out


def median_spread(values: list[float]) -> tuple[float, float, float]:
    """(median, min, max) of `values`."""
    return statistics.median(values), min(values), max(values)


def load_average() -> float:
    """The 1-minute load average of the machine (NaN where unknown)."""
    try:
        return os.getloadavg()[0]
    except OSError:  # pragma: no cover - not Unix
        return float("nan")


def write_csv(path: Path, rows: list[dict]) -> Path:
    """Write `rows` (dicts with the same keys) to `path` atomically; returns the path."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, buf.getvalue())
    return path


def save_figure(fig, path: Path) -> Path:
    """Save a matplotlib figure as PNG atomically (`morpho.report.save_figure`), creating the
    folder; returns the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    report_save_figure(fig, path)
    return path
