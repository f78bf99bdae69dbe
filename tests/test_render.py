"""Animations, the HTML player file and `morpho render` on a real (tiny) run folder."""

from __future__ import annotations

import json
import re

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

import morpho
from morpho import render
from morpho.cli import app
from morpho.engines import Numerics
from morpho.evolution import EvolutionSettings, evolve
from morpho.ga import GASettings
from morpho.render import pictures, player, video
from morpho.report import write_run
from morpho.trial import TrialSettings

runner = CliRunner()
#: The tiny run's time step: not the default, so that a replay with the defaults would differ.
RUN_DT = 1 / 90


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, quadruped):
    robot = morpho.apply_experiment(quadruped, 3)
    trial = TrialSettings(trial_time=2.0, numerics=Numerics(dt=RUN_DT))
    settings = EvolutionSettings(generations=2, ga=GASettings(population=4), trial=trial, seed=3)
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
    video.gif(replay, out, fps=10, speed=1)
    with Image.open(out) as img:
        assert img.n_frames == 11  # t = 0, 0.1, ..., 1.0 s


def test_a_long_trial_plays_as_a_time_lapse_of_about_15_s(quadruped, tmp_path):
    replay = render.Replay.run(quadruped, trial_time=40.0)
    out = tmp_path / "a.gif"
    done = []
    video.gif(replay, out, progress=lambda k, total: done.append((k, total)))
    assert video.playback_speed(40.0) == 3  # 40 s / 3 = 13.3 s <= 15 s < 40 s / 2
    with Image.open(out) as img:
        frames, delay = img.n_frames, img.info["duration"]
        img.seek(frames - 1)
        last = np.asarray(img.convert("RGB")).astype(int)
    assert delay == 80  # 12.5 frames/s, exact in GIF's 1/100 s
    assert 10 <= frames * delay / 1000 <= video.TARGET_DURATION
    assert done[-1] == (frames, frames) and len(done) == frames
    # The legend: the muscle-colour bar in the top-right corner runs from "shorter" to "longer".
    lo, hi = (np.array(c) for c in (pictures.MUSCLE_COLOURS[0], pictures.MUSCLE_COLOURS[2]))
    bar = last[12, 640 - 100 : 640 - 10]
    assert np.abs(bar[0] - lo).max() <= 12 and np.abs(bar[-1] - hi).max() <= 12
    # ... and a black metre scale under it.
    assert (last[42, 640 - 10 - round(replay_scale(replay)) : 630] == 0).all()


def replay_scale(replay) -> float:
    """Pixels of the GIF's metre scale (1 m at this view's scale, as the robot fits)."""
    view = render.View.fit(replay.scene, replay.trial.recording(finite=True)[1], 640, 320)
    return video.scale_bar_length(view.scale, 0.25 * 640) * view.scale


def test_playback_speed_and_frame_times():
    assert video.playback_speed(2.0) == 1 and video.playback_speed(15.0) == 1
    assert video.playback_speed(15.1) == 2 and video.playback_speed(100.0) == 7
    t = video.frame_times(2.0, 12.5, 1.0)
    assert t[0] == 0 and t[-1] == 2.0 and np.allclose(np.diff(t)[:-1], 0.08)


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
    for name in ("champion.gif", "champion_strip.png", "champion.html", "champion.mp4"):
        assert (run_dir / name).stat().st_size > 0


def _player_fitness(path) -> float:
    text = path.read_text()
    return json.loads(re.search(r'type="application/json">(.*?)</script>', text, re.S).group(1))[
        "fitness"
    ]


def test_a_genome_from_a_run_is_replayed_with_the_runs_settings(run_dir, tmp_path):
    best = json.loads((run_dir / "best.json").read_text())
    out = tmp_path / "p.html"
    args = ["render", "quadruped", "--genome", str(run_dir / "best.json"), "-o", str(out), "-q"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "warning" not in result.output
    assert _player_fitness(out) == pytest.approx(best["fitness"], abs=1e-12)
    # Asked for another step: a warning naming both, and the trial really uses the new step.
    result = runner.invoke(app, [*args, "--dt", str(1 / 60), "--engine", "box2d", "--force"])
    assert result.exit_code == 0, result.output
    assert re.search(r"warning: --dt 0.0166667 overrides the run's 0.0111111 s", result.output)
    assert "warning: --engine box2d overrides the run's box2d3" in result.output
    assert _player_fitness(out) != pytest.approx(best["fitness"], abs=1e-6)


def test_a_run_folder_rendered_with_another_trial_time_warns(run_dir, tmp_path):
    out = tmp_path / "s.png"
    result = runner.invoke(app, ["render", str(run_dir), "--trial-time", "1", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "warning: --trial-time 1 overrides the run's 2 s" in result.output
    assert out.stat().st_size > 0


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
        (["render", "quadruped", "--format", "avi"], "is not one of"),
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


def test_mp4_needs_no_system_ffmpeg(quadruped, tmp_path):
    """imageio-ffmpeg's own ffmpeg writes it and reads it back: 30 frames/s, 960x480."""
    out = tmp_path / "a.mp4"
    video.mp4(render.Replay.run(quadruped, trial_time=0.5), out)
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    frames = sum(1 for _ in reader)
    assert tuple(meta["size"]) == (960, 480) and meta["fps"] == pytest.approx(30)
    assert frames == len(video.frame_times(0.5, 30.0, 1.0)) == 16
