"""Run comparison (`morpho compare RUN RUN...`): fitness curves overlaid, the behaviour class
of each run's champion per generation, and the final figures side by side.

Reads only the run folders' files: history.csv (per generation: best, mean, best_class),
best.json (the champion: generation, class, goal time) and run.json (settings, wall time), so
an unfinished run compares as far as it got (its history.csv is the last one written). Each is
read through the bounded reader (`_files.read_text` / `read_json`: a regular file of at most
16 MiB, JSON at most 64 levels deep; a FIFO or a device is refused without blocking). Writes
OUT/compare_fitness.png, OUT/compare_classes.png and OUT/compare.md.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._files import atomic_write, pyplot, read_json, read_text, save_figure
from ..behaviour import CLASS_COLOURS
from ..errors import InputError, OptionError
from ..runfolder import check_kind, check_output, default_folder, prepare_out_folder

__all__ = [
    "FILES",
    "ROWS",
    "RunSummary",
    "class_figure",
    "compare",
    "fitness_figure",
    "markdown",
    "plain",
    "prepare",
    "read_run",
    "read_runs",
    "table",
]

#: What `compare` writes into its folder (the rule of `runfolder.check_output` applies to each).
FILES = ("compare.md", "compare_fitness.png", "compare_classes.png")
#: Classes in the class picture, in its legend's order ("blowup": no finite samples).
CLASS_ORDER = tuple(CLASS_COLOURS)


@dataclass(frozen=True)
class RunSummary:
    """What a comparison shows of one run folder."""

    name: str
    generation: np.ndarray  # (g,)
    best: np.ndarray  # (g,) fitness
    mean: np.ndarray  # (g,) fitness
    best_class: tuple[str, ...]  # (g,) the champion's class per generation
    run: dict[str, Any]  # run.json
    champion: dict[str, Any]  # best.json


def _read_json(path: Path) -> dict[str, Any]:
    if not path.exists() and not path.is_symlink():
        raise InputError(f"{path}: no such file (not a finished morpho run folder)")
    data = read_json(path)
    if not isinstance(data, dict):
        raise InputError(f"{path}: $: expected an object")
    return data


def _read_history(path: Path) -> list[dict[str, str]]:
    """The rows of a history.csv, read through the bounded reader."""
    if not path.exists() and not path.is_symlink():
        raise InputError(f"{path}: no such file (not a morpho run folder)")
    try:
        return list(csv.DictReader(io.StringIO(read_text(path), newline="")))
    except csv.Error as e:
        raise InputError(f"{path}: not a morpho history ({e})") from None


def read_run(run_dir: Path) -> RunSummary:
    """A run folder's history, champion and settings; InputError naming the file otherwise."""
    run_dir = Path(run_dir)
    path = run_dir / "history.csv"
    rows = _read_history(path)
    try:
        columns = {k: np.array([float(r[k]) for r in rows]) for k in ("generation", "best", "mean")}
        classes = tuple(r.get("best_class") or "" for r in rows)
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"{path}: not a morpho history ({type(e).__name__}: {e})") from None
    if not rows:
        raise InputError(f"{path}: no generation yet")
    return RunSummary(
        name=run_dir.name or str(run_dir),
        generation=columns["generation"],
        best=columns["best"],
        mean=columns["mean"],
        best_class=classes,
        run=_read_json(run_dir / "run.json"),
        champion=_read_json(run_dir / "best.json"),
    )


def _get(data: dict[str, Any], *keys: str) -> Any:
    for key in keys:
        if not isinstance(data, dict):
            return None
        data = data.get(key)  # type: ignore[assignment]
    return data


def _number(value: Any, fmt: str) -> str:
    return format(value, fmt) if isinstance(value, int | float) and math.isfinite(value) else "-"


#: The rows of the side-by-side table: label, and how a run shows in it.
ROWS: tuple[tuple[str, Any], ...] = (
    ("robot", lambda r: str(_get(r.run, "morphology", "name") or "-")),
    ("experiment", lambda r: str(r.run.get("experiment") or "file's")),
    ("engine", lambda r: str(_get(r.run, "trial", "engine") or "-")),
    ("dt [s]", lambda r: _number(_get(r.run, "trial", "numerics", "dt"), ".6g")),
    ("trial time [s]", lambda r: _number(_get(r.run, "trial", "trial_time"), "g")),
    ("seed", lambda r: str(r.run.get("seed", "-"))),
    ("population", lambda r: str(_get(r.run, "ga", "population") or "-")),
    ("generations", lambda r: f"{len(r.generation)} of {r.run.get('generations', '?')}"),
    ("final best", lambda r: f"{r.best[-1]:.4f}"),
    ("final mean", lambda r: f"{r.mean[-1]:.4f}"),
    ("champion from generation", lambda r: str(r.champion.get("generation", "-"))),
    ("champion's class", lambda r: str(_get(r.champion, "behaviour", "class") or "-")),
    ("champion at the goal [s]", lambda r: _number(_get(r.champion, "trial", "goal_time"), ".1f")),
    ("wall time [s]", lambda r: _number(r.run.get("wall_time_s"), ".1f")),
)


def table(runs: list[RunSummary]) -> list[list[str]]:
    """The side-by-side table: a header row of run names, then one row per `ROWS` entry."""
    return [["", *(r.name for r in runs)]] + [
        [label, *(show(r) for r in runs)] for label, show in ROWS
    ]


def fitness_figure(runs: list[RunSummary]) -> Any:
    """Best (solid) and mean (dashed) fitness per generation, one colour per run."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110, layout="constrained")
    for k, r in enumerate(runs):
        ax.plot(r.generation, r.best, color=f"C{k}", lw=2, label=f"{r.name} best")
        ax.plot(r.generation, r.mean, color=f"C{k}", lw=1, ls="--", label=f"{r.name} mean")
    ax.set_xlabel("generation")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel("fitness")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right", ncol=max(1, len(runs) // 4))
    return fig


def class_figure(runs: list[RunSummary]) -> Any:
    """The champion's behaviour class per generation: a row of coloured cells per run."""
    plt = pyplot()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    colours = [CLASS_COLOURS[name] for name in CLASS_ORDER]
    width = max(len(r.generation) for r in runs)
    grid = np.full((len(runs), width), np.nan)
    for i, r in enumerate(runs):
        for j, name in enumerate(r.best_class):
            if name in CLASS_ORDER:
                grid[i, j] = CLASS_ORDER.index(name)
    fig, ax = plt.subplots(figsize=(7, 0.9 + 0.45 * len(runs)), dpi=110, layout="constrained")
    ax.imshow(
        np.ma.masked_invalid(grid),
        cmap=ListedColormap(colours),
        vmin=-0.5,
        vmax=len(CLASS_ORDER) - 0.5,
        aspect="auto",
        interpolation="nearest",
    )
    ax.set_yticks(range(len(runs)), [r.name for r in runs])
    ax.set_xlabel("generation")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_title("the champion's behaviour class per generation", fontsize=9)
    used = sorted({int(v) for v in grid[np.isfinite(grid)]})
    ax.legend(
        handles=[Patch(color=colours[k], label=CLASS_ORDER[k]) for k in used],
        loc="upper left",
        bbox_to_anchor=(1.01, 1),
        fontsize=7,
    )
    return fig


def plain(rows: list[list[str]]) -> str:
    """The table as plain text, each column as wide as its widest cell (for a terminal)."""
    widths = [max(len(row[k]) for row in rows) for k in range(len(rows[0]))]
    return "\n".join(
        "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
        for row in rows
    )


def markdown(rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    lines += ["| " + " | ".join(row) + " |" for row in rows[1:]]
    return "\n".join(lines)


def read_runs(run_dirs: list[Path]) -> list[RunSummary]:
    """`read_run` of each folder; runs named by their path when two folders share a name."""
    runs = [read_run(Path(d)) for d in run_dirs]
    names = [r.name for r in runs]
    if len(set(names)) < len(names):  # two folders of one name: tell them apart by path
        runs = [
            RunSummary(str(d), r.generation, r.best, r.mean, r.best_class, r.run, r.champion)
            for d, r in zip(run_dirs, runs, strict=True)
        ]
    return runs


def compare(runs: list[RunSummary], out: Path) -> list[list[str]]:
    """Write OUT/compare_fitness.png, compare_classes.png and compare.md (OUT must exist);
    return the side-by-side table."""
    rows = table(runs)
    save_figure(fitness_figure(runs), out / "compare_fitness.png")
    save_figure(class_figure(runs), out / "compare_classes.png")
    text = "\n".join(
        [
            "# morpho compare",
            "",
            "Runs: " + ", ".join(f"`{r.name}`" for r in runs),
            "",
            "![fitness](compare_fitness.png)",
            "",
            "![classes](compare_classes.png)",
            "",
            markdown(rows),
            "",
        ]
    )
    atomic_write(out / "compare.md", text)
    return rows


def prepare(run_dirs: list[Path], out: Path | None, force: bool) -> tuple[list[RunSummary], Path]:
    """The runs' summaries and the comparison's folder `out` (default: runs/compare-DATE), made
    only once every run is read and every output may be written: bad input writes nothing
    (one line: OptionError, RunFolderError, InputError)."""
    missing = [str(r) for r in run_dirs if not r.is_dir()]
    if missing:
        raise OptionError(f"not a folder: {', '.join(missing)}")
    for run in run_dirs:
        check_kind(run, "evolve", "morpho compare")
    summaries = read_runs(run_dirs)
    out = out or default_folder("compare")
    for name in FILES:
        check_output(out / name, force)
    prepare_out_folder(out)
    return summaries, out
