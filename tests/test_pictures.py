"""`morpho show` and the film strip: real files, real matplotlib, real Box2D."""

from __future__ import annotations

import json

import numpy as np
from PIL import Image
from typer.testing import CliRunner

from morpho.cli import app
from morpho.morphology import dumps
from morpho.render import pictures

runner = CliRunner()


def test_show_writes_a_png(quadruped, tmp_path):
    out = tmp_path / "q.png"
    pictures.show(quadruped, out)
    with Image.open(out) as img:
        assert img.format == "PNG" and img.width > 600


def test_show_command_default_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["show", "quadruped"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "quadruped.png").stat().st_size > 0


def test_show_invalid_file_prints_validator_errors_and_writes_nothing(quadruped, tmp_path):
    data = json.loads(dumps(quadruped))
    data["springs"].append({"a": 5, "b": 99})
    data["masses"][0]["mass"] = -1
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    out = tmp_path / "bad.png"
    result = runner.invoke(app, ["show", str(bad), "-o", str(out)])
    assert result.exit_code == 2
    assert "$.masses[0].mass" in result.output and "no mass with id 99" in result.output
    assert "Traceback" not in result.output
    assert not out.exists()


def test_show_rejects_a_non_png_output(tmp_path):
    result = runner.invoke(app, ["show", "quadruped", "-o", str(tmp_path / "q.gif")])
    assert result.exit_code == 2 and ".png" in result.output


def test_film_strip_has_one_panel_per_frame(quadruped, tmp_path):
    out = tmp_path / "strip.png"
    trial = pictures.film_strip(quadruped, None, out, frames=5, trial_time=1.0)
    assert len(pictures.strip_times(trial, 5)) == 5
    with Image.open(out) as img:
        assert img.width > 3 * img.height  # panels side by side


def test_muscle_colours_follow_strain():
    lo, mid, hi = (tuple(c) for c in pictures.MUSCLE_COLOURS)
    c = pictures.muscle_colours([-1.0, 0.0, 1.0]).round().astype(int)
    assert [tuple(r) for r in c] == [lo, mid, hi]


def test_film_strip_has_a_muscle_colour_legend(quadruped, tmp_path):
    out = tmp_path / "strip.png"
    pictures.film_strip(quadruped, None, out, frames=4, trial_time=0.5)
    with Image.open(out) as img:
        pixels = np.asarray(img.convert("RGB")).astype(int)
    legend = pixels[-int(0.12 * len(pixels)) :]  # the band under the panels
    for colour in (pictures.MUSCLE_COLOURS[0], pictures.MUSCLE_COLOURS[2]):
        assert (np.abs(legend - np.array(colour)).max(axis=-1) <= 10).sum() > 20, colour
