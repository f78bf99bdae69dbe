"""The morphology loader: every bad-input class of the issue is rejected with its JSON path."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pydantic
import pytest

import morpho
from morpho import morphology as mm

QUAD = json.loads(morpho.bundled.resolve("quadruped").read_text())


def mutated(fn) -> dict:
    data = copy.deepcopy(QUAD)
    fn(data)
    return data


def problems_of(data) -> list[str]:
    with pytest.raises(mm.MorphologyError) as info:
        mm.from_data(data, "robot.json")
    return [str(p) for p in info.value.problems]


def _set(path, value):
    def fn(d):
        *head, last = path
        for key in head:
            d = d[key]
        d[last] = value

    return fn


CASES = {
    "unknown field": (_set(("masses", 0, "colour"), "red"), "$.masses[0].colour: unknown field"),
    "unknown top-level field": (_set(("gravity",), [0, -9.81]), "$.gravity: unknown field"),
    "duplicate id": (_set(("masses", 3, "id"), 1), "$.masses[3].id: duplicate mass id 1"),
    "spring to missing mass": (_set(("springs", 2, "b"), 99), "$.springs[2].b: no mass with id 99"),
    "muscle to missing mass": (_set(("muscles", 5, "a"), 42), "$.muscles[5].a: no mass with id 42"),
    "self-loop": (
        _set(("springs", 0), {"a": 5, "b": 5}),
        "$.springs[0]: connects mass 5 to itself",
    ),
    "duplicated spring": (
        _set(("springs", 1), {"a": 6, "b": 5}),
        "$.springs[1]: duplicates springs[0]",
    ),
    "spring duplicating a muscle": (
        lambda d: d["springs"].append({"a": 6, "b": 1}),
        "$.muscles[0]: duplicates springs[14]",
    ),
    "coincident masses": (
        _set(("masses", 4, "position"), [0.55, 0.6]),
        "$.masses[5].position: coincides with masses[4]",
    ),
    "zero-length spring": (
        _set(("masses", 4, "position"), [0.55, 0.6]),
        "has zero rest length",
    ),
    "negative mass": (
        _set(("masses", 2, "mass"), -1.0),
        "$.masses[2].mass: Input should be greater than 0",
    ),
    "zero radius": (
        _set(("masses", 2, "radius"), 0),
        "$.masses[2].radius: Input should be greater",
    ),
    "negative k": (
        _set(("spring_constant",), -3),
        "$.spring_constant: Input should be greater than or equal to 0",
    ),
    "T < 0": (
        _set(("oscillator", "period"), -1),
        "$.oscillator.period: Input should be greater than or equal to 0",
    ),
    "R above 1": (
        _set(("muscles", 0, "amplitude"), 1.5),
        "$.muscles[0].amplitude: Input should be less than or equal to 1",
    ),
    "R below 0": (_set(("muscles", 7, "amplitude"), -0.1), "$.muscles[7].amplitude"),
    "A above 1": (_set(("oscillator", "amplitude"), 2), "$.oscillator.amplitude"),
    "phase above 2 pi": (_set(("muscles", 0, "phase"), 7.0), "$.muscles[0].phase"),
    "negative drag": (_set(("environment", "drag"), -0.5), "$.environment.drag"),
    "restitution above 1": (
        _set(("environment", "floor", "restitution"), 1.5),
        "$.environment.floor.restitution",
    ),
    "gene range low > high": (
        _set(("genes",), {"k": {"low": 10, "high": 1}}),
        "$.genes.k: low 10.0 is above high 1.0",
    ),
    "gene range outside domain": (
        _set(("genes",), {"R": {"low": 0, "high": 2}}),
        "$.genes.R.high: must be <= 1",
    ),
    "mass below the floor": (
        _set(("masses", 0, "position"), [0.55, 0.01]),
        "$.masses[0].position: mass 1 is below the floor",
    ),
    "mass outside the field": (
        _set(("masses", 9, "position"), [-20, 0.9]),
        "$.masses[9].position: mass 10 starts outside the field",
    ),
    "field box inverted": (
        _set(("environment", "field", "x_min"), 9),
        "$.environment.field.x_min: x_min must be below x_max",
    ),
    "wrong type": (
        _set(("masses", 0, "mass"), "heavy"),
        "$.masses[0].mass: Input should be a valid number",
    ),
    "position of wrong length": (
        _set(("masses", 0, "position"), [1, 2, 3]),
        "$.masses[0].position",
    ),
    "no masses": (_set(("masses",), []), "$.masses: List should have at least 1 item"),
    "unknown fitness term": (
        _set(("environment", "fitness"), ["speed"]),
        "$.environment.fitness[0]",
    ),
    "trial time zero": (_set(("environment", "trial_time"), 0), "$.environment.trial_time"),
    "start inside goal": (
        _set(("environment", "goal"), {"x_min": -1, "x_max": 8, "y_min": -1, "y_max": 10}),
        "$.environment.goal: the centre of mass starts inside the goal",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_rejected_with_its_path(case):
    fn, expected = CASES[case]
    problems = problems_of(mutated(fn))
    assert any(expected in p for p in problems), problems


def test_every_problem_is_reported_at_once():
    def fn(d):
        d["masses"][3]["id"] = 1
        d["springs"][2]["b"] = 99
        d["muscles"][0]["a"] = d["muscles"][0]["b"]

    problems = problems_of(mutated(fn))
    assert len(problems) >= 3
    assert any(p.startswith("$.masses[3].id") for p in problems)
    assert any(p.startswith("$.springs[2].b") for p in problems)
    assert any(p.startswith("$.muscles[0]:") for p in problems)


@pytest.mark.parametrize(
    "text, expected",
    [
        ('{"masses": [', "invalid JSON"),
        ('{"masses": [{"id": 1, "position": [0, NaN], "mass": 1}]}', "NaN is not valid JSON"),
        (
            '{"masses": [{"id": 1, "position": [0, 1], "mass": Infinity}]}',
            "Infinity is not valid JSON",
        ),
        ('{"masses": [], "masses": []}', "duplicate key 'masses'"),
        ("[1, 2]", "Input should be a valid dictionary"),
        ("[" * 100000 + "]" * 100000, "nested 100000 levels deep"),
        ('{"masses": [{"id": 1, "position": [0, 1], "mass": 1e999}]}', "finite number"),
    ],
)
def test_unparseable_text_gives_one_clear_problem(text, expected):
    with pytest.raises(mm.MorphologyError) as info:
        mm.loads(text, "x.json")
    assert expected in str(info.value)
    assert str(info.value).startswith("x.json: ")


def test_non_utf8_bytes():
    with pytest.raises(mm.MorphologyError, match="not UTF-8"):
        mm.loads(b'{"name": "\xff"}', "x.json")


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(mm.MorphologyError, match="no such file"):
        mm.load(tmp_path / "nope.json")
    with pytest.raises(mm.MorphologyError, match="is a directory"):
        mm.load(tmp_path)


def test_round_trip_and_frozen(quadruped):
    again = mm.loads(mm.dumps(quadruped))
    assert again == quadruped
    with pytest.raises(pydantic.ValidationError, match="frozen"):
        quadruped.spring_constant = 3.0


def test_quadruped_is_the_robot_of_fig_2(quadruped):
    assert [m.id for m in quadruped.masses] == list(range(1, 11))
    muscles = {frozenset((m.a, m.b)) for m in quadruped.muscles}
    assert muscles == {
        frozenset(p) for p in [(1, 6), (1, 7), (2, 6), (2, 7), (3, 8), (3, 9), (4, 8), (4, 9)]
    }
    springs = {frozenset((s.a, s.b)) for s in quadruped.springs}
    body = range(5, 11)
    expected = {frozenset((a, b)) for a in body for b in body if a < b} - {frozenset((6, 9))}
    assert springs == expected and len(springs) == 14


def test_schema_is_valid_json_schema():
    jsonschema = pytest.importorskip("jsonschema")
    schema = mm.schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(QUAD, schema)
    assert "masses" in schema["required"]


def test_default_genes_are_table_2(quadruped):
    layout = morpho.GenomeLayout.of(quadruped)
    assert layout.size == 19
    assert layout.names[:8] == tuple(f"phi{i}" for i in range(1, 9))
    assert layout.names[-3:] == ("k", "T", "A")
    assert layout.high[:8] == pytest.approx([2 * math.pi] * 8)
    assert list(layout.high[-3:]) == [125, 60, 1]


def test_experiment_3_fixes_table_4(quadruped):
    m = morpho.apply_experiment(quadruped, 3)
    layout = morpho.GenomeLayout.of(m)
    assert layout.size == 16
    p = layout.decode(layout.low)
    assert (p.k, p.T, p.A) == (125.0, 6.0, 0.3)
    assert m.environment.fitness == ("distance", "altitude")
    assert morpho.apply_experiment(quadruped, 4).environment.fitness == (
        "distance",
        "altitude",
        "time",
    )


# Strict types, names, limits and editing aids (issues 13 and 14). ----------------------------
@pytest.mark.parametrize(
    "path, value",
    [
        (("masses", 2, "id"), "3"),
        (("masses", 2, "id"), True),
        (("masses", 2, "id"), 3.0),
        (("masses", 2, "mass"), True),
        (("masses", 2, "mass"), "0.1"),
        (("masses", 2, "fixed"), "yes"),
        (("masses", 2, "fixed"), 1),
        (("masses", 2, "position"), ["0.1", 0.5]),
        (("environment", "floor", "enabled"), "false"),
        (("springs", 0, "a"), "5"),
        (("genes",), {"k": {"low": "0", "high": 125}}),
    ],
)
def test_no_type_is_coerced(path, value):
    problems = problems_of(mutated(_set(path, value)))
    assert any(p.startswith(mm._json_path(path)) for p in problems), problems


def test_integers_are_numbers():
    robot = mm.from_data(mutated(_set(("masses", 2, "mass"), 1)))
    assert robot.masses[2].mass == 1.0 and isinstance(robot.masses[2].mass, float)


@pytest.mark.parametrize(
    "name, needle",
    [
        ("a" * 101, "at most 100 characters"),
        ("", "at least 1 character"),
        ("bad\x00name", "a control character (U+0000)"),
        ("line\nbreak", "a control character (U+000A)"),
        ("\ud800", "unicode string"),  # pydantic refuses a lone surrogate itself
    ],
)
def test_names_are_bounded_and_printable(name, needle):
    problems = problems_of(mutated(_set(("name",), name)))
    assert any(p.startswith("$.name: ") and needle in p for p in problems), problems
    assert mm.name_problem(name) is not None
    assert mm.name_problem("quadruped-2 (copy)") is None


def test_a_description_keeps_its_line_breaks_but_not_nul():
    assert mm.from_data(mutated(_set(("description",), "two\nlines"))).description == "two\nlines"
    assert any("$.description" in p for p in problems_of(mutated(_set(("description",), "\x00"))))


def test_the_link_limit_counts_springs_and_muscles_together():
    n = 2000
    masses = [
        {"id": i, "position": [i * 0.004 - 4, 1.0], "mass": 0.1, "radius": 0.001} for i in range(n)
    ]
    pairs = [(i, i + d) for d in range(1, 12) for i in range(n - d)]
    half = mm.MAX_CONNECTIONS // 2 + 1
    data = {
        "masses": masses,
        "springs": [{"a": a, "b": b} for a, b in pairs[:half]],
        "muscles": [{"a": a, "b": b} for a, b in pairs[half : 2 * half]],
        "environment": {"fitness": ["distance"]},
    }
    problems = problems_of(data)
    assert problems == [
        f"$.muscles: {half} springs + {half} muscles = {2 * half} links: at most 20000 together"
    ]
    data["muscles"] = data["muscles"][:-2]
    assert len(mm.from_data(data).springs) == half


def test_schema_key_is_accepted_and_written(quadruped):
    data = json.loads(mm.dumps(quadruped))
    assert next(iter(data)) == "$schema" and data["$schema"] == mm.SCHEMA_ID
    assert mm.from_data(data) == quadruped
    assert any("$.$schema" in p for p in problems_of({**QUAD, "$schema": 3}))
    schema = mm.schema()
    assert schema["$id"] == mm.SCHEMA_ID and "$schema" in schema["properties"]
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.validate(data, schema)


def test_dumps_is_compact_and_round_trips(quadruped):
    for robot in (quadruped, morpho.load("caterpillar")):
        text = mm.dumps(robot)
        assert mm.loads(text) == robot
        assert max(map(len, text.splitlines())) <= 100 or "description" in text
        assert len(text.splitlines()) < 90
    for path in morpho.bundled.bundled_morphologies().values():
        text = path.read_text()
        assert len(text.splitlines()) < 70 and text.startswith('{\n  "$schema"')


def test_range_errors_give_unit_and_range():
    cases = {
        ("muscles", 0, "phase"): (7.0, "(radians, 0 … 2π)"),
        ("masses", 0, "mass"): (0, "(kilograms, > 0)"),
        ("muscles", 0, "amplitude"): (2, "(dimensionless, 0 … 1)"),
        ("oscillator", "period"): (-1, "(seconds, ≥ 0)"),
        ("environment", "drag"): (-1, "(N s/m, ≥ 0)"),
    }
    for path, (value, hint) in cases.items():
        problems = problems_of(mutated(_set(path, value)))
        assert any(p.startswith(mm._json_path(path)) and p.endswith(hint) for p in problems), (
            path,
            problems,
        )


def test_unknown_key_suggests_the_known_one_and_says_nothing_more():
    data = mutated(lambda d: d["masses"][0].update(positon=d["masses"][0].pop("position")))
    assert problems_of(data) == ["$.masses[0].positon: unknown field; did you mean 'position'?"]
    data = mutated(_set(("environment", "trial_tme"), 10))
    assert problems_of(data) == [
        "$.environment.trial_tme: unknown field; did you mean 'trial_time'?"
    ]
    assert problems_of(mutated(_set(("colour",), 1))) == ["$.colour: unknown field"]


def test_problems_carry_line_and_column_of_the_value():
    text = json.dumps(mutated(_set(("muscles", 3, "amplitude"), 5)), indent=2)
    with pytest.raises(mm.MorphologyError) as info:
        mm.loads(text, "x.json")
    (problem,) = info.value.problems
    line = text.splitlines()[problem.line - 1]
    assert line[problem.column - 1 :].startswith("5") and '"amplitude"' in line
    # The same problem from already-parsed data has no position.
    assert problems_of(json.loads(text))[0] == str(problem).split(" (line")[0]


def test_genome_fingerprint_is_the_body(quadruped):
    from morpho.genome import body_fingerprint

    caterpillar = morpho.load("caterpillar")
    assert body_fingerprint(quadruped) == body_fingerprint(morpho.apply_experiment(quadruped, 3))
    assert body_fingerprint(quadruped) != body_fingerprint(caterpillar)
    moved = mm.from_data(mutated(_set(("masses", 4, "position"), [0.36, 0.95])))
    assert body_fingerprint(moved) != body_fingerprint(quadruped)


@pytest.mark.parametrize("engine", ["reference", "box2d3"])
@pytest.mark.parametrize("name", ["quadruped", "quadruped_low"])
def test_each_bundled_quadruped_stands_still_with_its_muscles_still(name, engine):
    """Experiment 3 with every muscle's R = 0, 20 s: the centre of mass stays where it was in x
    and settles, never rising (measured: quadruped 0.5115 -> 0.5027 m, quadruped_low 0.2808 ->
    0.2691 m on the reference, box2d3 within 0.12 mm of these, |dx| <= 1.3e-5 m)."""
    from morpho.genome import GenomeLayout
    from morpho.trial import TrialSettings, run_trial

    robot = morpho.apply_experiment(morpho.load(name), 3)
    layout = GenomeLayout.of(robot)
    still = np.where([n.startswith("R") for n in layout.names], 0.0, layout.low)
    result = run_trial(robot, layout.decode(still), TrialSettings(engine=engine, trial_time=20.0))
    (x0, y0), (x1, y1) = result.start_com, result.final_com
    assert abs(x1 - x0) < 1e-4
    assert result.max_com_height == y0 and 0.005 < y0 - y1 < 0.015


def test_quadruped_low_is_the_study_s_reading_low_long_soda():
    """The bundled quadruped_low is the study's robot low_long with the drag variant "soda"
    (docs/study/plan.toml): only its name, description and drag differ from the plan's file."""
    bundled = morpho.load("quadruped_low").model_dump()
    study = morpho.load(Path(__file__).parents[1] / "docs/study/robots/low_long.json").model_dump()
    assert bundled["environment"].pop("drag") == 0.158 and study["environment"].pop("drag") == 0
    for key in ("name", "description"):
        bundled.pop(key), study.pop(key)
    assert bundled == study
