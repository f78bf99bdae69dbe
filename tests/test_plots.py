"""Figure defects that a user saw: labels that run off the figure, fractional generations, a
small reproduction reported like the paper's."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from morpho._files import pyplot
from morpho.apps.reproduce import ReproduceSettings, fitness_figure, size_warning
from morpho.bench import speed

ROOT = Path(__file__).resolve().parents[1]


def _inside(fig, artist) -> bool:
    fig.canvas.draw()
    box = artist.get_window_extent(fig.canvas.get_renderer())
    page = fig.bbox
    return box.x0 >= page.x0 and box.y0 >= page.y0 and box.x1 <= page.x1 and box.y1 <= page.y1


def test_speed_figure_keeps_its_y_label_on_the_figure():
    with (ROOT / "benchmarks/results/speed_steps.csv").open() as f:
        rows = [
            {k: float(v) if "_us" in k else v for k, v in row.items()} for row in csv.DictReader(f)
        ]
    fig = speed.figure(rows)
    ax = fig.axes[0]
    assert _inside(fig, ax.yaxis.label) and _inside(fig, ax.title)
    pyplot().close(fig)


def test_reproduce_figure_has_whole_generations_only():
    runs = [{"mean": [0.1, 0.2, 0.3], "best": [0.2, 0.3, 0.4]} for _ in range(2)]
    fig = fitness_figure(3, {"box2d3": runs, "reference": runs})
    fig.canvas.draw()
    ax = fig.axes[0]
    lo, hi = ax.get_xlim()
    ticks = [t for t in ax.get_xticks() if lo <= t <= hi]
    assert len(ticks) >= 2 and np.allclose(ticks, np.round(ticks))
    pyplot().close(fig)


def test_a_small_reproduction_is_flagged_and_the_papers_size_is_not():
    small = size_warning(ReproduceSettings(seeds=1, generations=3, population=4, trial_time=2))
    assert small is not None
    for part in ("generations 3 (paper 100)", "population 4", "trial time 2", "1 seed"):
        assert part in small
    assert size_warning(ReproduceSettings(seeds=2)) is None
