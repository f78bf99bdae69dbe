"""The gait picture (footfall diagram, centre-of-mass curves) and `morpho compare` on real
(tiny) run folders."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

import morpho
from morpho import behaviour, render
from morpho.apps.compare import ROWS, read_run
from morpho.cli import app
from morpho.evolution import EvolutionSettings, evolve
from morpho.ga import GASettings
from morpho.render import gait
from morpho.report import write_run
from morpho.trial import TrialSettings

runner = CliRunner()


@pytest.fixture(scope="module")
def runs(tmp_path_factory, quadruped):
    """Two tiny experiment-3 runs of different seeds and lengths."""
    robot = morpho.apply_experiment(quadruped, 3)
    out = []
    for seed, generations in ((1, 2), (2, 3)):
        settings = EvolutionSettings(
            generations=generations,
            ga=GASettings(population=4),
            trial=TrialSettings(trial_time=3.0),
            seed=seed,
            crosscheck_every=0,
        )
        folder = tmp_path_factory.mktemp(f"seed{seed}")
        write_run(evolve(robot, settings), folder, {"experiment": 3})
        out.append(folder)
    return out


def test_runs_of():
    flags = np.array([0, 1, 1, 0, 0, 1, 0, 1], dtype=bool)
    assert gait.runs_of(flags) == [(1, 2), (5, 1), (7, 1)]
    assert gait.runs_of(np.zeros(3, dtype=bool)) == []


def test_footfall_bars_cover_each_foots_duty_factor(runs):
    """The bars of each foot's row add up to its duty factor times the recorded time."""
    replay = render.load_run(runs[1])
    fig = gait.gait_figure(replay.morphology, replay.trial)
    duty = behaviour.describe(replay.morphology, replay.trial).duty_factors
    times = replay.trial.recording(finite=True)[0]
    dt = float(np.median(np.diff(times)))
    bars = fig.axes[0].collections
    assert len(bars) == len(duty) + 1  # the feet, and the body
    for collection, d in zip(bars, duty, strict=False):
        covered = sum(p.get_extents().width for p in collection.get_paths())
        assert covered == pytest.approx(d * len(times) * dt, rel=1e-9, abs=1e-9)
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert labels[0] == f"foot 1 ({duty[0]:.0%})" and labels[-1].startswith("body")
    com = np.einsum("m,nmd->nd", replay.scene.weights, replay.trial.recording(finite=True)[1])
    assert np.allclose(fig.axes[1].lines[0].get_ydata(), com[:, 0])
    assert np.allclose(fig.axes[2].lines[0].get_ydata(), com[:, 1])


def test_render_run_writes_the_gait_picture(runs, tmp_path):
    out = tmp_path / "g.png"
    result = runner.invoke(app, ["render", str(runs[0]), "-f", "gait", "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    with Image.open(out) as img:
        assert img.format == "PNG" and img.height > 400


def test_compare_command_shows_the_runs_side_by_side(runs, tmp_path):
    out = tmp_path / "cmp"
    result = runner.invoke(app, ["compare", *map(str, runs), "-o", str(out)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0].split() == [r.name for r in runs]
    finals = [read_run(r).best[-1] for r in runs]
    best_line = next(line for line in lines if line.startswith("final best"))
    assert best_line.split()[2:] == [f"{f:.4f}" for f in finals]
    assert next(line for line in lines if line.startswith("generations")).split()[1:] == [
        "2",
        "of",
        "2",
        "3",
        "of",
        "3",
    ]
    text = (out / "compare.md").read_text()
    assert text.count("\n| ") == len(ROWS) + 1  # header and one row per entry
    for name in ("compare_fitness.png", "compare_classes.png"):
        with Image.open(out / name) as img:
            assert img.format == "PNG"
    best = json.loads((runs[1] / "best.json").read_text())
    assert "| champion's class | " in text and best["behaviour"]["class"] in text


def test_compare_bad_input_is_one_line(runs, tmp_path):
    (tmp_path / "empty").mkdir()
    result = runner.invoke(
        app, ["compare", str(runs[0]), str(tmp_path / "empty"), "-o", str(tmp_path / "o")]
    )
    assert result.exit_code == 2
    assert "history.csv: no such file" in result.output and "Traceback" not in result.output
    result = runner.invoke(app, ["compare", str(tmp_path / "nowhere")])
    assert result.exit_code == 2 and "not a folder" in result.output
