"""Helpers shared by the benchmarks: timing, machine load, CSV output, progress."""

from __future__ import annotations

import os
import statistics
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from .._files import atomic_write, csv_text, pyplot
from .._files import save_figure as write_png

__all__ = [
    "BENCHMARKS",
    "RESULTS",
    "source_at",
    "Progress",
    "load_average",
    "median_spread",
    "pyplot",
    "save_figure",
    "simd_level",
    "timed",
    "write_csv",
]

T = TypeVar("T")

#: The checkout's benchmarks/ folder (morpho/bench/common.py is two levels below the checkout),
#: whatever the working folder: the committed genome sets (data/) and results (results/).
BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
#: The committed results (CSV, PNG, text): the default output of the benchmark programs run as
#: `python -m morpho.bench.NAME` (the `morpho bench` commands write to a new run folder unless
#: `--out benchmarks/results`).
RESULTS = BENCHMARKS / "results"

#: progress(done, total, what): called by a benchmark as it goes (None: silent).
Progress = Callable[[int, int, str], None] | None


def timed(fn: Callable[[], T], repeats: int) -> tuple[list[float], T]:
    """Wall times [s] of `repeats` (>= 1) calls of `fn`, and the last call's return value."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    times = []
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


def simd_level() -> str:
    """The widest SIMD instruction set of this CPU that numba's compiler targets, detected at
    run time: "AVX-512" (8 float64 lanes), "AVX2" (4), "AVX" (4) or "SSE2" (2)."""
    try:
        from llvmlite import binding  # type: ignore[import-untyped]

        features = set(binding.get_host_cpu_features().flatten().split(","))
    except (ImportError, RuntimeError):
        features = set()
    if not features:
        try:
            flags = Path("/proc/cpuinfo").read_text().split()
        except OSError:
            flags = []
        features = {"+" + f for f in flags}
    for name, flag in (("AVX-512", "+avx512f"), ("AVX2", "+avx2"), ("AVX", "+avx")):
        if flag in features:
            return name
    return "SSE2"


def write_csv(path: Path, rows: list[dict]) -> Path:
    """Write `rows` (dicts with the same keys) to `path` atomically; returns the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, csv_text(rows))
    return path


def save_figure(fig, path: Path) -> Path:
    """Save a matplotlib figure as PNG atomically, creating the folder; returns the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_png(fig, path)


def source_at(commit: str, path: str) -> str:
    """The text of file `path` (from the repository's root) at `commit` (`git show`; run from
    the checkout); CalledProcessError if git has no such file there."""
    return subprocess.run(
        ["git", "show", f"{commit}:{path}"], check=True, capture_output=True, text=True
    ).stdout
