"""sodaconstructor XML in and out (morpho.apps.soda, `morpho import` / `morpho export`): the unit
mapping, round trips, hostile files, and the three hand-made models in a real trial and a real
evolve run."""

from __future__ import annotations

import csv
import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from defusedxml.ElementTree import fromstring
from typer.testing import CliRunner

from morpho import bundled
from morpho._files import read_bytes
from morpho.apps.soda import (
    EXPORT_DIGITS,
    FIELD_MARGIN,
    Units,
    export_warnings,
    parse_xml,
    to_xml,
)
from morpho.cli import app
from morpho.genome import Parameters
from morpho.morphology import loads
from morpho.trial import TrialSettings, run_trial

DATA = Path(__file__).parent / "data" / "soda"
MODELS = ("walker", "roller", "worm")
runner = CliRunner()

HEAD = """<?xml version="1.0" encoding="ISO-8859-1" standalone="no"?>
<!DOCTYPE sodaconstructor>
<model>
  <container width="600" height="400"/>
  <environment gravity="0.25" friction="0.04" springyness="0.3"/>
  <collisions surface_friction="0.5" surface_reflection="-0.5"/>
  <wave amplitude="0.4" phase="0.1" speed="0.01"/>
  <settings gravitydirection="down" wavedirection="forward" autoreverse="on"/>
"""
#: A triangle of muscles whose restlengths (100, 80, 90) differ from the start distances.
TRIANGLE = (
    HEAD
    + """  <nodes>
    <mass id="m0" x="200.0" y="300.0" vx="0.5" vy="0.0"/>
    <mass id="m1" x="300.0" y="300.0" vx="0.0" vy="0.0"/>
    <mass id="m2" x="250.0" y="230.0" vx="0.0" vy="0.0"/>
  </nodes>
  <links>
    <muscle a="m0" b="m1" restlength="100.0" amplitude="0.5" phase="0.25"/>
    <muscle a="m1" b="m2" restlength="80.0" amplitude="-0.75" phase="0.5"/>
    <muscle a="m2" b="m0" restlength="90.0" amplitude="0.25" phase="0.0"/>
  </links>
</model>
"""
)


def _model(body: str) -> str:
    return HEAD + body + "</model>\n"


TWO = """  <nodes><mass id="m0" x="100" y="400"/><mass id="m1" x="200" y="400"/></nodes>
  <links><spring a="m0" b="m1" restlength="100"/></links>
"""


def invoke(*args):
    result = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return result


# --- the mapping -----------------------------------------------------------------------------
def test_units_follow_the_documented_formulas():
    units = Units()
    result = parse_xml(TRIANGLE, "t.xml", units)
    robot = result.morphology
    h = 1 / 60
    assert robot.environment.gravity == pytest.approx((0.0, -0.25 / 120 / h**2), rel=1e-12)
    assert robot.spring_constant == pytest.approx(0.3 * 0.1 / h**2, rel=1e-12)
    assert robot.environment.drag == pytest.approx(-0.1 * math.log(1 - 0.04) / h, rel=1e-12)
    assert robot.oscillator.period == pytest.approx(h / 0.01, rel=1e-12)
    assert robot.oscillator.amplitude == 0.4
    assert robot.environment.floor.friction == 0.5
    assert robot.environment.floor.restitution == 0.5
    assert robot.damping_ratio == 0.0
    # eq. 3 reproduces the file's muscle law L0 (1 - a A sin(2 pi (p_w + t/T + p))) at all t
    t = np.linspace(0.0, 3.0, 61)
    for muscle, (a, p) in zip(robot.muscles, [(0.5, 0.25), (-0.75, 0.5), (0.25, 0.0)], strict=True):
        ours = (
            muscle.amplitude * 0.4 * np.sin(2 * np.pi * t / robot.oscillator.period - muscle.phase)
        )
        theirs = -a * 0.4 * np.sin(2 * np.pi * (0.1 + t / robot.oscillator.period + p))
        np.testing.assert_allclose(ours, theirs, atol=1e-12)


def test_backward_wave_folds_into_the_phase():
    text = TRIANGLE.replace('wavedirection="forward"', 'wavedirection="backward"')
    robot = parse_xml(text, "t.xml").morphology
    T = robot.oscillator.period
    t = np.linspace(0.0, 3.0, 61)
    for muscle, (a, p) in zip(robot.muscles, [(0.5, 0.25), (-0.75, 0.5), (0.25, 0.0)], strict=True):
        ours = muscle.amplitude * np.sin(2 * np.pi * t / T - muscle.phase)
        theirs = -a * np.sin(2 * np.pi * (0.1 - t / T + p))
        np.testing.assert_allclose(ours, theirs, atol=1e-12)


def test_relax_gives_every_link_its_restlength_and_keeps_the_centroid():
    result = parse_xml(TRIANGLE, "t.xml")
    robot = result.morphology
    pos = {m.id: np.array(m.position) for m in robot.masses}
    for muscle, rest in zip(robot.muscles, (100.0, 80.0, 90.0), strict=True):
        distance = np.linalg.norm(pos[muscle.b] - pos[muscle.a]) * 120
        assert distance == pytest.approx(rest, rel=1e-6)  # the relaxation's residual bound
    centroid = np.mean(list(pos.values()), axis=0)
    file_centroid = np.array([250.0, (400 - (300 + 300 + 230) / 3)]) / 120 + (0, 0.03)
    np.testing.assert_allclose(centroid, file_centroid, atol=1e-9)
    text = "\n".join(map(str, result.warnings))
    assert "/model/links[1]/muscle[2]/@restlength (and 1 more link)" in text
    assert "/model/nodes[1]/mass[1]/@vx" in text and "at rest" in text
    assert "/model/settings/@autoreverse" in text


def test_positions_mode_keeps_the_file_positions():
    robot = parse_xml(TRIANGLE, "t.xml", rest_lengths="positions").morphology
    assert robot.masses[2].position == pytest.approx((250 / 120, 170 / 120 + 0.03))


def test_per_link_stiffness_and_unknown_things_warn():
    body = TWO.replace('restlength="100"/>', 'restlength="100" k="0.9"/><hinge/>')
    warnings = [str(w) for w in parse_xml(_model(body), "t.xml").warnings]
    assert any("spring[1]/@k: per-spring stiffness" in w and "springyness" in w for w in warnings)
    assert any(w.startswith("/model/links[1]/hinge[1]: unknown element") for w in warnings)


# --- round trips ---------------------------------------------------------------------------
def _shifted(robot):
    """`robot` moved so that the exported container's left wall is x = 0."""
    f = robot.environment.field
    x0 = f.x_min + FIELD_MARGIN * (f.x_max - f.x_min) / (1 + 2 * FIELD_MARGIN)
    return x0


#: Relative agreement of a round trip: each number is written to EXPORT_DIGITS significant
#: digits (relative error at most 5e-9), and a value read back is at most a quotient of two.
ROUND_TRIP = 2 * 0.5 * 10.0 ** (1 - EXPORT_DIGITS)


def assert_same_world(a, b, x0, tol=ROUND_TRIP):
    """Everything the XML carries agrees; b is a shifted by -x0 in x. Lengths agree to `tol`
    of the field's width (the pixel coordinates' magnitude)."""
    assert len(a.masses) == len(b.masses)
    span = tol * (a.environment.field.x_max - a.environment.field.x_min)
    for ma, mb in zip(a.masses, b.masses, strict=True):
        assert mb.id == ma.id and mb.fixed == ma.fixed
        assert mb.position == pytest.approx((ma.position[0] - x0, ma.position[1]), abs=span)
        assert (mb.mass, mb.radius) == pytest.approx((ma.mass, ma.radius), rel=tol)
    assert [(s.a, s.b) for s in a.springs] == [(s.a, s.b) for s in b.springs]
    assert [(m.a, m.b) for m in a.muscles] == [(m.a, m.b) for m in b.muscles]
    for ma, mb in zip(a.muscles, b.muscles, strict=True):
        assert mb.amplitude == pytest.approx(ma.amplitude, abs=tol)
        gap = (mb.phase - ma.phase + np.pi) % (2 * np.pi) - np.pi  # phases live on a circle
        assert abs(gap) < tol
    for value in ("spring_constant",):
        assert getattr(b, value) == pytest.approx(getattr(a, value), rel=tol)
    assert b.oscillator.amplitude == pytest.approx(a.oscillator.amplitude, rel=tol)
    assert b.oscillator.period == pytest.approx(a.oscillator.period, rel=tol)
    ea, eb = a.environment, b.environment
    assert eb.gravity == pytest.approx(ea.gravity, rel=tol, abs=1e-12)
    assert eb.drag == pytest.approx(ea.drag, rel=tol, abs=1e-12)
    assert eb.floor.friction == pytest.approx(ea.floor.friction, rel=tol)
    assert eb.floor.restitution == pytest.approx(ea.floor.restitution, rel=tol)
    fa, fb = ea.field, eb.field
    assert (fb.x_min, fb.x_max, fb.y_max) == pytest.approx(
        (fa.x_min - x0, fa.x_max - x0, fa.y_max), abs=span
    )


def _variants():
    cat = bundled.load("caterpillar")
    data = cat.model_dump()
    data["environment"]["drag"] = 0.3
    data["environment"]["gravity"] = (0.0, -3.7)
    data["environment"]["floor"] = {"enabled": True, "friction": 0.6, "restitution": 0.4}
    data["oscillator"] = {"amplitude": 0.7, "period": 1.3}
    yield "caterpillar", cat
    yield "caterpillar-variant", type(cat).model_validate(data)
    for name in MODELS:
        yield name, parse_xml(read_bytes(DATA / f"{name}.xml"), name).morphology


@pytest.mark.parametrize(
    "name,robot", list(_variants()), ids=lambda v: v if isinstance(v, str) else ""
)
def test_import_of_export_is_the_same_robot(name, robot):
    units = Units(mass=robot.masses[0].mass, radius=robot.masses[0].radius)
    back = parse_xml(to_xml(robot, units), "x.xml", units).morphology
    assert_same_world(robot, back, _shifted(robot))


def test_export_of_import_keeps_every_understood_attribute():
    for name in MODELS:
        text = (DATA / f"{name}.xml").read_bytes()
        robot = parse_xml(text, name).morphology
        original, again = fromstring(text), fromstring(to_xml(robot).encode())
        for tag in ("container", "environment", "collisions", "wave", "settings"):
            a, b = original.find(tag), again.find(tag)
            for key, value in a.attrib.items():
                if tag == "settings":
                    assert b.get(key) == value, (name, tag, key)
                else:
                    assert float(b.get(key)) == pytest.approx(float(value), rel=ROUND_TRIP), (
                        tag,
                        key,
                    )
        for path in ("nodes/mass", "links/spring", "links/muscle"):
            for a, b in zip(original.findall(path), again.findall(path), strict=True):
                assert set(a.attrib) <= set(b.attrib), (name, path)
                for key, value in a.attrib.items():
                    if key in ("id", "a", "b"):
                        assert b.get(key) == value
                    elif key == "phase":  # wave phase 0 and forward here: the same number
                        gap = (float(b.get(key)) - float(value) + 0.5) % 1 - 0.5
                        assert abs(gap) < ROUND_TRIP
                    elif key == "restlength":  # rounded in the file; export writes distances
                        assert float(b.get(key)) == pytest.approx(float(value), rel=1e-4)
                    else:
                        assert float(b.get(key)) == pytest.approx(
                            float(value), rel=ROUND_TRIP, abs=1e-9
                        )


def test_export_warns_about_what_the_format_lacks():
    quadruped = bundled.load("quadruped")
    text = "\n".join(map(str, export_warnings(quadruped)))
    assert "$.masses[*].mass" in text  # the quadruped's masses are 0.1-0.15 kg
    assert "$.damping_ratio" in text
    assert "$.environment (goal" in text


# --- the CLI -------------------------------------------------------------------------------
def test_cli_import_export_and_refusals(tmp_path):
    out = tmp_path / "worm.json"
    result = invoke("import", DATA / "worm.xml", "-o", out)
    assert result.exit_code == 0
    assert "warning:" in result.stderr and "/model/collisions/@surface_friction" in result.stderr
    assert loads(out.read_bytes()).name == "worm"
    again = invoke("import", DATA / "worm.xml", "-o", out)
    assert again.exit_code == 2 and "exists; add --force" in again.stderr
    assert invoke("import", DATA / "worm.xml", "-o", out, "--force").exit_code == 0
    xml = tmp_path / "q.xml"
    result = invoke("export", "quadruped", "-o", xml)
    assert result.exit_code == 0 and "$.damping_ratio" in result.stderr
    assert fromstring(xml.read_bytes()).tag == "model"
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporary files
    bad = invoke("import", DATA / "worm.xml", "-o", tmp_path / "x.json", "--rest-lengths", "no")
    assert bad.exit_code == 2 and "--rest-lengths" in bad.stderr


def test_fifo_is_refused_without_hanging(tmp_path, cli):
    fifo = tmp_path / "model.xml"
    os.mkfifo(fifo)
    proc = cli("import", fifo, "-o", tmp_path / "x.json", timeout=60)  # 60 s: a hang
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"{fifo}: not a regular file" in proc.stderr


BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE model [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">
<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;"><!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;">]>
<model>&d;</model>"""

HOSTILE = {
    "billion_laughs": (BILLION_LAUGHS, "no entity expansion"),
    "internal_subset": ('<!DOCTYPE model [<!ATTLIST model x CDATA "1">]><model/>', "refused"),
    "external_entity": (
        '<?xml version="1.0"?><!DOCTYPE model [<!ENTITY x SYSTEM "file:///etc/passwd">]>'
        "<model>&x;</model>",
        "refused",
    ),
    "external_dtd": (
        '<?xml version="1.0"?><!DOCTYPE model SYSTEM "http://example.invalid/x.dtd"><model/>',
        "a DTD with declarations or an external id is refused",
    ),
    # without a DTD, an undeclared entity reference is just malformed
    "undeclared_entity": ("<model>&x;</model>", "undefined entity"),
    "deep": ("<model>" + "<a>" * 100 + "</a>" * 100 + "</model>", "nested deeper than 16"),
    "not_utf8": (
        b'<?xml version="1.0" encoding="UTF-8"?><model>\xff\xfe</model>',
        "not well-formed",
    ),
    "truncated": ("<model><environment", "not well-formed XML"),
    "empty": ("", "not well-formed XML"),
    "wrong_root": ("<robot/>", "/robot: the root element must be <model>"),
    "no_wave": (
        "<model><environment gravity='0' friction='0' springyness='0'/></model>",
        "/model: missing element <wave>",
    ),
    "missing_attribute": (
        _model(TWO).replace(' springyness="0.3"', ""),
        "/model/environment[1]: missing attribute 'springyness'",
    ),
    "non_numeric": (_model(TWO).replace('gravity="0.25"', 'gravity="lots"'), "@gravity: 'lots'"),
    "nan": (_model(TWO).replace('x="100"', 'x="NaN"'), "mass[1]/@x: 'NaN' is not a number"),
    "infinite": (_model(TWO).replace('x="100"', 'x="1e999"'), "mass[1]/@x: 1e999 is not a finite"),
    "long_number": (_model(TWO).replace('x="100"', f'x="{"1" * 80}"'), "longer than 64"),
    "unknown_id": (_model(TWO).replace('b="m1"', 'b="m9"'), "spring[1]/@b: no mass with id 'm9'"),
    "duplicate_id": (_model(TWO).replace('id="m1"', 'id="m0"'), "mass[2]/@id: duplicate id"),
    "below_floor": (
        _model(TWO).replace('y="400"/><mass id="m1"', 'y="450"/><mass id="m1"'),
        "below the floor",
    ),
    "friction_one": (_model(TWO).replace('friction="0.04"', 'friction="1"'), "must be below 1"),
    "bad_choice": (_model(TWO).replace('"forward"', '"sideways"'), "@wavedirection: 'sideways'"),
    "self_link": (_model(TWO).replace('b="m1"', 'b="m0"'), "/model/links[1]/spring[1]: connects"),
    "twice": (_model(TWO + "<wave amplitude='0' phase='0' speed='0'/>"), "appears more than once"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_or_broken_xml_is_refused_in_one_line(case, tmp_path):
    text, needle = HOSTILE[case]
    path = tmp_path / f"{case}.xml"
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    result = invoke("import", path, "-o", tmp_path / "out.json")
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: "), lines
    assert needle in lines[0], lines[0]
    assert not (tmp_path / "out.json").exists()


def test_many_unknown_things_give_a_bounded_number_of_warnings():
    text = _model(TWO.replace("<nodes>", "<nodes>" + "<x/>" * 500)).replace(
        "<environment ", "<environment " + " ".join(f'q{i}="1"' for i in range(300)) + " "
    )
    warnings = [str(w) for w in parse_xml(text, "t.xml").warnings]
    assert len(warnings) == 51 and warnings[-1].startswith("and ")
    assert any("300 unknown attributes (q0, q1, q2, q3, q4, ...)" in w for w in warnings)


def test_huge_and_many_element_files_are_refused(tmp_path):
    huge = tmp_path / "huge.xml"
    with huge.open("wb") as f:
        f.write(b"<model>")
        f.write(b" " * (16 * 2**20))
        f.write(b"</model>")
    result = invoke("import", huge, "-o", tmp_path / "o.json")
    assert result.exit_code == 2 and "larger than 16 MiB" in result.stderr
    many = tmp_path / "many.xml"
    many.write_text("<model>" + "<x/>" * 30000 + "</model>")
    result = invoke("import", many, "-o", tmp_path / "o.json")
    assert result.exit_code == 2 and result.stderr.count(str(many)) == 1
    assert "more than 22064 elements" in result.stderr
    for path, message in ((tmp_path, "is a directory"), (tmp_path / "none.xml", "no such file")):
        result = invoke("import", path, "-o", tmp_path / "o.json")
        assert result.exit_code == 2 and message in result.stderr


# --- the hand-made models in real trials and a real evolve run -----------------------------
@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("soda")
    out = {}
    for name in MODELS:
        path = folder / f"{name}.json"
        result = invoke("import", DATA / f"{name}.xml", "-o", path)
        assert result.exit_code == 0, result.output
        # hand-made with every link at rest: no rest-length warning
        assert "@restlength" not in result.stderr
        assert invoke("validate", path).exit_code == 0
        out[name] = path
    return out


def _trial(path, **params):
    robot = loads(Path(path).read_bytes())
    p = replace(Parameters.of(robot), **params)
    return run_trial(robot, p, TrialSettings(trial_time=20.0, record=True))


def test_walker_stands_with_its_muscles_off(imported):
    result = _trial(imported["walker"], A=0.0)
    assert result.blowup is None
    com_y = result.trajectory.mean(axis=1)[:, 1]
    # measured: 0.447 m -> 0.445 m (the truss settles ~2 mm); collapsing would lose tens of cm
    assert com_y.min() > 0.95 * result.start_com[1]
    assert abs(result.final_com[0] - result.start_com[0]) < 0.01


@pytest.mark.parametrize("name", ["roller", "worm"])
def test_roller_and_worm_move_towards_the_goal(imported, name):
    result = _trial(imported[name])
    assert result.blowup is None
    # measured on box2d3 at the default step: roller +1.69 m (goal at 9.7 s), worm +1.67 m (goal
    # at 4.0 s); the reference engine agrees within 0.04 m. 1 m leaves room for engine changes.
    assert result.final_com[0] - result.start_com[0] > 1.0
    assert result.reached_goal


@pytest.mark.parametrize("name", MODELS)
def test_imported_models_evolve(imported, name, tmp_path):
    out = tmp_path / "run"
    result = invoke(
        "evolve", imported[name], "--generations", "2", "--population", "6",
        "--trial-time", "5", "--workers", "1", "--crosscheck-every", "0", "--seed", "1",
        "--quiet", "--out", out,
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    with (out / "history.csv").open() as f:
        rows = list(csv.DictReader(f))
    best = [float(r["best"]) for r in rows]
    assert len(best) == 2 and all(math.isfinite(b) and 0 <= b <= 1 for b in best)
    assert best[1] >= best[0]  # elitism: the best never gets worse


# --- one parser per element ------------------------------------------------------------------
def _read(snippet: str):
    """The root of a small real XML snippet and a reader whose errors name `snippet.xml`."""
    from morpho.apps.soda import _parse_tree, _Reader

    root, paths = _parse_tree(snippet, "snippet.xml")
    return root, _Reader("snippet.xml", paths)


def _error(call) -> str:
    """The one error line of a parser that refuses its element."""
    from morpho.apps.soda import SodaError

    with pytest.raises(SodaError) as e:
        call()
    return str(e.value)


def test_elements_sorts_the_model_and_refuses_what_it_lacks():
    from morpho.apps.soda import _elements

    root, r = _read(
        '<model><environment/><wave/><mass id="1"/><links><spring/><hinge/></links></model>'
    )
    found = _elements(root, r)
    assert sorted(found.sections) == ["environment", "links", "wave"]
    assert [e.tag for e in found.masses] == ["mass"]  # the unwrapped variant
    assert [e.tag for e in found.links] == ["spring"]
    assert [str(w) for w in r.warnings] == [
        "/model/links[1]/hinge[1]: unknown element in <links>, ignored"
    ]
    root, r = _read("<model><wave/><mass/></model>")
    assert (
        _error(lambda: _elements(root, r)) == "snippet.xml: /model: missing element <environment>"
    )
    root, r = _read("<model><wave/><wave/></model>")
    assert _error(lambda: _elements(root, r)) == (
        "snippet.xml: /model/wave[2]: <wave> appears more than once"
    )


def test_container_reads_the_area_or_takes_the_classic_one():
    from morpho.apps.soda import DEFAULT_CONTAINER, _container

    root, r = _read('<model><container width="600" height="400"/></model>')
    assert _container(root[0], r) == (600.0, 400.0)
    assert [w.location for w in r.warnings] == ["/model/container"]  # no walls in morpho
    root, r = _read("<model/>")
    assert _container(None, r) == DEFAULT_CONTAINER
    root, r = _read('<model><container width="0" height="400"/></model>')
    assert _error(lambda: _container(root[0], r)) == (
        "snippet.xml: /model/container[1]: width and height must be positive"
    )


def test_environment_bounds_its_friction_below_one():
    from morpho.apps.soda import _environment

    root, r = _read(
        '<model><environment gravity="0.25" friction="0.04" springyness="0.3"/></model>'
    )
    assert _environment(root[0], r) == (0.25, 0.04, 0.3)
    root, r = _read('<model><environment gravity="0.25" friction="1" springyness="0.3"/></model>')
    assert _error(lambda: _environment(root[0], r)) == (
        "snippet.xml: /model/environment[1]/@friction: 1 must be below 1"
    )


def test_collisions_clip_the_restitution_with_a_warning():
    from morpho.apps.soda import _collisions

    root, r = _read('<model><collisions surface_friction="0.5" surface_reflection="0.5"/></model>')
    assert _collisions(root[0], r) == (0.5, 0.0)  # a reflection of +0.5: restitution -0.5
    assert "clipped to 0" in str(r.warnings[-1])
    root, r = _read('<model><collisions surface_friction="2" surface_reflection="-0.5"/></model>')
    assert _error(lambda: _collisions(root[0], r)) == (
        "snippet.xml: /model/collisions[1]/@surface_friction: 2 is above 1"
    )


def test_wave_and_settings():
    from morpho.apps.soda import _settings, _wave

    root, r = _read('<model><wave amplitude="0.4" phase="0.1" speed="0.01"/></model>')
    wave = _wave(root[0], r)
    assert (wave.amplitude, wave.phase, wave.speed) == (0.4, 0.1, 0.01)
    root, r = _read('<model><wave amplitude="0.4" phase="0.1"/></model>')
    assert _error(lambda: _wave(root[0], r)) == (
        "snippet.xml: /model/wave[1]: missing attribute 'speed'"
    )
    root, r = _read('<model><settings gravitydirection="off" wavedirection="backward"/></model>')
    assert _settings(root[0], 0.25, r) == (0.0, -1)
    assert "the gravity value 0.25 is not kept" in str(r.warnings[-1])
    root, r = _read('<model><settings wavedirection="sideways"/></model>')
    assert _error(lambda: _settings(root[0], 0.25, r)).startswith(
        "snippet.xml: /model/settings[1]/@wavedirection: 'sideways' is not one of forward"
    )


def test_masses_keep_the_file_order_and_refuse_a_duplicate_id():
    from morpho.apps.soda import _masses

    units = Units()
    root, r = _read(
        '<model><mass id="m1" x="1" y="2" vx="3" vy="4"/><mass id="m0" x="5" y="6"/></model>'
    )
    masses = _masses(list(root), 400.0, units, r)
    assert masses.ids == ["m1", "m0"] and masses.index == {"m1": 0, "m0": 1}
    np.testing.assert_array_equal(masses.xy, [[1, 2], [5, 6]])
    assert not masses.fixed.any()
    assert str(r.warnings[-1]).startswith("/model/mass[1]/@vx: initial velocities")
    assert "largest |v| 2.5 m/s" in str(r.warnings[-1])  # 5 px/frame at 120 px/m, 60 frames/s
    root, r = _read('<model><mass id="m1" x="1" y="2"/><mass id="m1" x="5" y="6"/></model>')
    assert _error(lambda: _masses(list(root), 400.0, units, r)) == (
        "snippet.xml: /model/mass[2]/@id: duplicate id 'm1'"
    )
    root, r = _read('<model><mass id="m1" x="1" y="401"/></model>')
    assert _error(lambda: _masses(list(root), 400.0, units, r)) == (
        "snippet.xml: /model/mass[1]/@y: 401 is below the floor (container height 400)"
    )


def test_link_folds_the_wave_into_a_muscles_phase():
    from morpho.apps.soda import _link

    root, r = _read(
        '<model><spring a="m0" b="m1" restlength="100"/>'
        '<muscle a="m1" b="m0" restlength="80" amplitude="0.5" phase="0.25"/></model>'
    )
    index = {"m0": 0, "m1": 1}
    spring = _link(root[0], index, 0.0, 1, r)
    assert (spring.a, spring.b, spring.rest, spring.amplitude) == (0, 1, 100.0, None)
    muscle = _link(root[1], index, 0.1, 1, r)
    assert (muscle.a, muscle.b, muscle.amplitude) == (1, 0, 0.5)
    assert muscle.phi == pytest.approx((-(2 * math.pi * 0.35 + math.pi)) % (2 * math.pi))
    assert _error(lambda: _link(root[0], {"m0": 0}, 0.0, 1, r)) == (
        "snippet.xml: /model/spring[1]/@b: no mass with id 'm1'"
    )
