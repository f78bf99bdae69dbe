"""Animations, the HTML player file and `morpho render` on a real (tiny) run folder."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

import morpho
from morpho import render
from morpho.cli import app
from morpho.evolution import EvolutionSettings, evolve
from morpho.ga import GASettings
from morpho.render import player, video
from morpho.report import write_run
from morpho.trial import TrialSettings

runner = CliRunner()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, quadruped):
    robot = morpho.apply_experiment(quadruped, 3)
    settings = EvolutionSettings(
        generations=2, ga=GASettings(population=4), trial=TrialSettings(trial_time=2.0), seed=3
    )
    out = tmp_path_factory.mktemp("run")
    write_run(evolve(robot, settings), out, {"experiment": 3})
    return out


def test_replay_of_a_run_matches_its_best_json(run_dir):
    replay = render.load_run(run_dir)
    best = json.loads((run_dir / "best.json").read_text())
    assert replay.fitness == pytest.approx(best["fitness"], abs=1e-12)
    assert replay.trial.times[-1] == pytest.approx(2.0)


def test_gif_has_one_frame_per_fps_step(quadruped, tmp_path):
    replay = render.Replay.run(quadruped, trial_time=1.0)
    out = tmp_path / "a.gif"
    video.gif(replay, out, fps=10)
    with Image.open(out) as img:
        assert img.n_frames == 11  # t = 0, 0.1, ..., 1.0 s


def test_view_maps_floor_to_the_bottom_and_keeps_the_aspect(quadruped):
    replay = render.Replay.run(quadruped, trial_time=0.5)
    view = render.View.fit(replay.scene, replay.trial.trajectory, 960, 480)
    px = view.px(np.array([[view.x0, view.y0], [view.x0 + 1.0, view.y0 + 1.0]]))
    assert px[0].tolist() == [0.0, 480.0]
    assert px[1, 0] - px[0, 0] == pytest.approx(px[0, 1] - px[1, 1])  # 1 m is 1 m both ways
    inside = view.px(replay.trial.trajectory.reshape(-1, 2))
    assert (inside >= 0).all() and (inside[:, 0] <= 960).all() and (inside[:, 1] <= 480).all()


def test_player_is_one_self_contained_file(quadruped, tmp_path):
    replay = render.Replay.run(quadruped, trial_time=0.5)
    out = tmp_path / "p.html"
    player.write(replay, out)
    text = out.read_text()
    assert "__MORPHO_DATA__" not in text
    assert not re.search(r"(src|href)\s*=\s*[\"']?(https?:)?//", text)  # nothing to fetch
    data = json.loads(re.search(r'type="application/json">(.*?)</script>', text, re.S).group(1))
    assert len(data["frames"]) == len(data["times"]) == 16  # 0.5 s at 30 samples/s, plus t=0
    assert data["reference"]["available"] == (player.REFERENCE_ENGINE in morpho.engines.ENGINES)


def test_render_command_on_a_run_folder_writes_every_format(run_dir):
    result = runner.invoke(app, ["render", str(run_dir)])
    assert result.exit_code == 0, result.output
    for name in ("champion.gif", "champion_strip.png", "champion.html"):
        assert (run_dir / name).stat().st_size > 0
    assert (run_dir / "champion.mp4").exists() == (shutil.which("ffmpeg") is not None)


def test_render_command_on_a_morphology_with_a_genome(run_dir, tmp_path):
    out = tmp_path / "s.png"
    result = runner.invoke(
        app,
        [
            "render",
            "quadruped",
            "--genome",
            str(run_dir / "best.json"),
            "--trial-time",
            "1",
            "-o",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    with Image.open(out) as img:
        assert img.format == "PNG"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["render", "nowhere"], "no such file"),
        (["render", "quadruped", "-o", "x.txt"], "cannot tell the format"),
        (["render", "quadruped", "--format", "avi"], "unknown format"),
        (["render", "quadruped", "--genome", "missing.json"], "missing.json: no such file"),
    ],
)
def test_render_bad_input_is_one_line_and_exit_2(args, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, args)
    assert result.exit_code == 2
    assert message in result.output and "Traceback" not in result.output
    assert list(tmp_path.iterdir()) == []


def test_render_folder_without_run_is_refused(tmp_path):
    result = runner.invoke(app, ["render", str(tmp_path)])
    assert result.exit_code == 2 and "not a morpho run folder" in result.output


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not installed")
def test_mp4(quadruped, tmp_path):
    out = tmp_path / "a.mp4"
    video.mp4(render.Replay.run(quadruped, trial_time=0.5), out)
    assert out.stat().st_size > 0
