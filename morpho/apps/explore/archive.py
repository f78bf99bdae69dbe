"""Pictures and a page of a MAP-Elites archive (`morpho.apps.explore`): the heatmap (fitness and
behaviour class per cell), coverage and QD-score per iteration, and `archive.html`, where
clicking a cell plays that elite in the HTML player (`player`, one file per elite in
`elites/`).

Cell (i, j) covers descriptor 0 in [low0 + i w0, low0 + (i + 1) w0) and descriptor 1 likewise
with j, w = (high - low) / cells; row-major index = i * cells + j (ribs' GridArchive).
"""

from __future__ import annotations

import html as html_text
from pathlib import Path

import numpy as np

from ..._files import atomic_write, pyplot, save_figure
from ...behaviour import CLASS_COLOURS
from ...render import player
from ...render.replay import Replay
from .state import ExploreResult

__all__ = ["ELITES", "heatmap", "page", "player_name", "progress"]

#: Folder of the elites' players, next to archive.html.
ELITES = "elites"


def _cells(result: ExploreResult) -> list[tuple[int, int]]:
    n = result.settings.cells
    return [(int(k) // n, int(k) % n) for k in result.state.index]


def _grid(result: ExploreResult) -> np.ndarray:
    """Fitness per cell (cells, cells), NaN where empty; [i, j] as in the module docstring."""
    n = result.settings.cells
    grid = np.full((n, n), np.nan)
    for (i, j), f in zip(_cells(result), result.state.fitness, strict=True):
        grid[i, j] = f
    return grid


def heatmap(result: ExploreResult, path: Path) -> Path:
    """archive.png: left, the fitness of each cell's elite (x marks elites whose fitness gap to
    the reference exceeds the tolerance); right, each elite's behaviour class."""
    plt = pyplot()
    from matplotlib.colors import ListedColormap

    ax0, ax1 = result.settings.axes
    extent = (ax0.low, ax0.high, ax1.low, ax1.high)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True)
    image = axes[0].imshow(
        _grid(result).T, origin="lower", extent=extent, aspect="auto", vmin=0, vmax=1,
        cmap="viridis", interpolation="nearest",
    )  # fmt: skip
    fig.colorbar(image, ax=axes[0], label="fitness")
    names = list(CLASS_COLOURS)
    classes = np.full((result.settings.cells,) * 2, np.nan)
    keys = result.state.keys()
    flagged = []
    for (i, j), key in zip(_cells(result), keys, strict=True):
        classes[i, j] = names.index(result.state.info[key]["class"])
        check = result.state.checks.get(key)
        if check and check.flagged:
            flagged.append((i, j))
    axes[1].imshow(
        classes.T, origin="lower", extent=extent, aspect="auto", vmin=-0.5,
        vmax=len(names) - 0.5, cmap=ListedColormap(list(CLASS_COLOURS.values())),
        interpolation="nearest",
    )  # fmt: skip
    w0, w1 = ((m.high - m.low) / result.settings.cells for m in (ax0, ax1))
    if flagged:
        f = np.array(flagged, dtype=float)
        x, y = ax0.low + (f[:, 0] + 0.5) * w0, ax1.low + (f[:, 1] + 0.5) * w1
        axes[0].scatter(x, y, marker="x", s=18, c="red", label="fitness gap > tolerance")
        axes[0].legend(loc="upper left", fontsize=8)
    present = sorted({result.state.info[k]["class"] for k in keys}, key=names.index)
    handles = [plt.Rectangle((0, 0), 1, 1, color=CLASS_COLOURS[c]) for c in present]
    axes[1].legend(handles, present, loc="upper left", fontsize=8)
    last = result.state.history[-1]
    axes[0].set_title(
        f"{result.morphology.name}: {last.elites} elites, coverage {last.coverage:.1%}, "
        f"QD-score {last.qd_score:.1f}"
    )
    axes[1].set_title("behaviour class (morpho.behaviour.classify)")
    for ax in axes:
        ax.set_xlabel(ax0.label)
        ax.set_ylabel(ax1.label)
    return save_figure(fig, path)


def progress(result: ExploreResult, path: Path) -> Path:
    """progress.png: coverage and QD-score against the number of trials."""
    plt = pyplot()
    h = result.state.history
    trials = [r.evaluations for r in h]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    axes[0].plot(trials, [100 * r.coverage for r in h], marker=".")
    axes[0].set_ylabel("coverage [% of cells]")
    axes[1].plot(trials, [r.qd_score for r in h], marker=".", color="tab:green")
    axes[1].set_ylabel("QD-score (sum of elite fitness)")
    for ax in axes:
        ax.set_xlabel("trials")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{result.morphology.name}: MAP-Elites progress")
    return save_figure(fig, path)


def player_name(cell: tuple[int, int]) -> str:
    """The player file of a cell, relative to archive.html."""
    return f"{ELITES}/cell_{cell[0]}_{cell[1]}.html"


def _hex(rgba: tuple[float, ...]) -> str:
    return "#" + "".join(f"{round(255 * c):02x}" for c in rgba[:3])


def _title(result: ExploreResult, i: int, cell: tuple[int, int]) -> str:
    s = result.state
    key = s.keys()[i]
    ax = result.settings.axes
    values = ", ".join(f"{m.label} {v:.3f}" for m, v in zip(ax, s.measures[i], strict=True))
    text = f"cell {cell}: {s.info[key]['class']}, fitness {s.fitness[i]:.3f}; {values}"
    check = s.checks.get(key)
    if check:
        flag = " — flagged" if check.flagged else ""
        text += f"; reference fitness {check.reference_fitness:.3f}{flag}"
    return text


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
 body {{ font: 13px sans-serif; color: #222; margin: 8px; }}
 #wrap {{ display: flex; gap: 12px; align-items: flex-start; }}
 #grid {{ display: grid; grid-template-columns: repeat({n}, {px}px);
   grid-auto-rows: {px}px; gap: 1px; background: #ddd; border: 1px solid #bbb; }}
 .cell {{ background: #f4f4f4; }}
 .cell[data-player] {{ cursor: pointer; }}
 .cell.shown {{ outline: 2px solid #e00; }}
 #player {{ width: 980px; height: 540px; border: 1px solid #bbb; }}
 .axis {{ color: #555; }}
</style></head><body>
<h3>{title}</h3>
<div id="wrap"><div>
<div id="grid">{cells}</div>
<div class="axis">&rarr; {label0} [{low0:g}, {high0:g}]<br>
&uarr; {label1} [{low1:g}, {high1:g}]</div>
<p>colour: fitness 0 (dark) to 1 (yellow); click a cell to play its elite.</p>
<p id="info"></p></div>
<iframe id="player" title="elite player"></iframe></div>
<script>
"use strict";
// Clicking a cell loads its elite's player; this page's URL fragment (e.g. #frame=30) is passed
// on to the player (default: play=1). body.dataset.shown = the cell shown, .loaded = its page.
const frame = document.getElementById("player");
const info = document.getElementById("info");
const fragment = location.hash.length > 1 ? location.hash : "#play=1";
frame.addEventListener("load", () => {{
  if (frame.getAttribute("src")) document.body.dataset.loaded = frame.getAttribute("src");
}});
for (const c of document.querySelectorAll(".cell[data-player]")) {{
  c.addEventListener("click", () => {{
    for (const s of document.querySelectorAll(".cell.shown")) s.classList.remove("shown");
    c.classList.add("shown");
    document.body.dataset.shown = c.dataset.cell;
    info.textContent = c.title;
    frame.src = c.dataset.player + fragment;
  }});
}}
</script></body></html>
"""


def page(result: ExploreResult, path: Path, *, players: bool = True, cell_px: int = 22) -> Path:
    """archive.html: the archive as a grid of cells (descriptor 0 to the right, descriptor 1
    up), coloured by fitness, and a player of the clicked cell's elite; with `players`, every
    elite's player is (re)written to `elites/` beside it (without the reference overlay)."""
    from matplotlib import colormaps

    path = Path(path)
    n = result.settings.cells
    cmap = colormaps["viridis"]
    by_cell = {cell: i for i, cell in enumerate(_cells(result))}
    folder = path.parent / ELITES
    if players:
        folder.mkdir(exist_ok=True)
        wanted = {Path(player_name(c)).name for c in by_cell}
        for old in folder.glob("cell_*.html"):
            if old.name not in wanted:
                old.unlink()
    divs = []
    for j in reversed(range(n)):  # top row = highest descriptor 1
        for i in range(n):
            k = by_cell.get((i, j))
            if k is None:
                divs.append('<div class="cell"></div>')
                continue
            title = _title(result, k, (i, j))
            if players:
                _write_player(result, k, title, path.parent / player_name((i, j)))
            attrs = f'data-cell="{i}_{j}" title="{html_text.escape(title)}"'
            if players:
                attrs += f' data-player="{player_name((i, j))}"'
            colour = _hex(cmap(float(np.clip(result.state.fitness[k], 0, 1))))
            divs.append(f'<div class="cell" {attrs} style="background:{colour}"></div>')
    ax0, ax1 = result.settings.axes
    last = result.state.history[-1]
    title = (
        f"{result.morphology.name}: {last.elites} elites, coverage {last.coverage:.1%}, "
        f"QD-score {last.qd_score:.2f}, {last.evaluations} trials"
    )
    text = _PAGE.format(
        title=html_text.escape(title),
        n=n,
        px=cell_px,
        cells="".join(divs),
        label0=html_text.escape(ax0.label),
        label1=html_text.escape(ax1.label),
        low0=ax0.low,
        high0=ax0.high,
        low1=ax1.low,
        high1=ax1.high,
    )
    atomic_write(path, text)
    return path


def _write_player(result: ExploreResult, i: int, title: str, path: Path) -> None:
    params = result.layout.decode(result.genome(i))
    replay = Replay.run(result.morphology, params, scoring=result.settings.trial, title=title)
    player.write(replay, path, reference=False)
