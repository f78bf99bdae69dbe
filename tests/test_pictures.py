"""`morpho show` and the film strip: real files, real matplotlib, real Box2D."""

from __future__ import annotations

import collections
import json

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

import morpho
from morpho import behaviour, bundled
from morpho._files import pyplot, save_figure
from morpho.apps import compare, reproduce
from morpho.apps.compare import RunSummary
from morpho.cli import app
from morpho.genome import Parameters
from morpho.morphology import Morphology, dumps, loads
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


def _twelve_muscles() -> Morphology:
    """The quadruped with four of its springs made muscles (12), the second four in phase."""
    data = json.loads(dumps(bundled.load("quadruped")))
    moved, data["springs"] = data["springs"][:4], data["springs"][4:]
    data["muscles"] += [{"a": s["a"], "b": s["b"], "phase": 1.0, "amplitude": 0.5} for s in moved]
    return loads(json.dumps(data))


def _label_boxes(fig) -> list:
    """(text, display box) of every muscle label ("m..." texts) in the figure."""
    renderer = fig.canvas.get_renderer()
    texts = [t for ax in fig.axes for t in ax.texts if t.get_text().startswith("m")]
    return [(t.get_text(), t.get_window_extent(renderer)) for t in texts]


@pytest.mark.parametrize("kind", ["genome", "morphology"])
def test_no_two_labels_overlap_on_a_twelve_muscle_robot(kind):
    """The φ/R labels of a 12-muscle `show --genome` overlapped (crossing muscles share their
    third points; muscles in phase share a point of the polar chart)."""
    robot = _twelve_muscles()
    if kind == "genome":
        fig = pictures.genome_figure(robot, Parameters.of(robot))
    else:
        fig = pictures.morphology_figure(robot)
    fig.canvas.draw()
    boxes = _label_boxes(fig)
    on_robot = [text for text, _ in boxes if "\n" not in text or "φ" in text]
    assert len(on_robot) >= 12  # every muscle labelled on the robot
    for i, (text_a, a) in enumerate(boxes):
        for text_b, b in boxes[i + 1 :]:
            w = min(a.x1, b.x1) - max(a.x0, b.x0)
            h = min(a.y1, b.y1) - max(a.y0, b.y0)
            assert w <= 0 or h <= 0, (text_a, text_b)  # boxes in display pixels
    pyplot().close(fig)


def test_show_draws_a_field_near_dbl_max(tmp_path):
    """A valid file with a field near DBL_MAX gave "Axis limits cannot be NaN or Inf"."""
    data = json.loads(dumps(bundled.load("quadruped")))
    data["environment"]["field"].update(x_min=-1.7e308, x_max=1.7e308)
    path = tmp_path / "wide.json"
    path.write_text(json.dumps(data))
    robot = loads(path.read_bytes())
    fig = pictures.morphology_figure(robot)
    field_axes, robot_axes = fig.axes[:2]
    assert field_axes.get_xlabel() == "x [1e+308 m]"  # the field in units of 1e308 m
    assert field_axes.get_xlim() == pytest.approx((-1.7, 1.7))
    assert robot_axes.get_xlabel() == "x [m]"  # the robot itself in metres
    pyplot().close(fig)
    result = runner.invoke(app, ["show", str(path), "-o", str(tmp_path / "w.png")])
    assert result.exit_code == 0, result.output
    with Image.open(tmp_path / "w.png") as img:
        assert img.format == "PNG"


# --- one colour per behaviour class (behaviour.CLASS_COLOURS) in every picture ---------------
def _pixels_of(path, colour: str) -> int:
    """How many pixels of the PNG at `path` have the colour "#rrggbb" (within 2 per channel:
    antialiasing leaves the inside of a cell or bar exact)."""
    rgb = np.array([int(colour[k : k + 2], 16) for k in (1, 3, 5)])
    with Image.open(path) as img:
        pixels = np.asarray(img.convert("RGB")).astype(int)
    return int((np.abs(pixels - rgb).max(axis=2) <= 2).sum())


def test_compare_draws_each_class_in_the_tables_colour(tmp_path):
    """compare's class picture took matplotlib's colour cycle (walk was brown, crawl's colour
    in archive.png)."""
    drawn = ["walk", "crawl", "tumble", "walk"]
    run = RunSummary(
        "r", np.arange(4.0), np.zeros(4), np.zeros(4), tuple(drawn), run={}, champion={}
    )
    path = save_figure(compare.class_figure([run]), tmp_path / "classes.png")
    for name, colour in behaviour.CLASS_COLOURS.items():
        if name in drawn:
            assert _pixels_of(path, colour) > 1000, name  # its cells and its legend patch
        elif name != "blowup":  # black: also the text's and the frame's colour
            # no other class wears its colour (a few grey pixels of antialiased text)
            assert _pixels_of(path, colour) < 100, name


def test_reproduce_draws_each_class_in_the_tables_colour(tmp_path):
    dist = {("box2d3", 3): collections.Counter(walk=3, jump=2, stand=1)}
    path = tmp_path / "behaviours.png"
    reproduce.behaviour_figure(dist, path)
    for name in ("walk", "jump", "stand"):
        assert _pixels_of(path, behaviour.CLASS_COLOURS[name]) > 1000, name


def test_archive_draws_each_class_in_the_tables_colour(tmp_path, quadruped):
    pytest.importorskip("ribs")
    from morpho.apps.explore import ExploreSettings, archive, explore
    from morpho.trial import TrialSettings

    robot = morpho.apply_experiment(quadruped, 3)
    settings = ExploreSettings(
        iterations=1, batch=8, cells=5, trial=TrialSettings(trial_time=2.0), seed=1
    )
    result = explore(robot, settings)
    path = archive.heatmap(result, tmp_path / "archive.png")
    elites = result.state.keys()  # the archive's genome keys (a list, not a dict's view)
    drawn = {result.state.info[k]["class"] for k in elites}
    assert drawn
    for name in drawn:
        assert _pixels_of(path, behaviour.CLASS_COLOURS[name]) > 100, name
