"""Hostile input: a corpus of broken files and fuzzing of the loader and the CLI.

Every bad input must give MorphologyError (a one-line-per-problem message) from the library, and
exit status 2 with no traceback and no output folder from the CLI.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import morpho
from morpho import morphology as mm

DATA = Path(__file__).parent / "data"
BROKEN = sorted((DATA / "broken").glob("*.json"))
QUAD = json.loads(morpho.bundled.resolve("quadruped").read_text())


def cli(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "morpho", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )


@pytest.mark.parametrize("path", BROKEN, ids=[p.name for p in BROKEN])
def test_broken_file_is_refused_with_one_clear_error(path):
    with pytest.raises(mm.MorphologyError) as info:
        mm.load(path)
    assert str(info.value).startswith(f"{path}: ")
    assert all(p.message for p in info.value.problems)


@pytest.mark.parametrize("path", BROKEN[:6], ids=[p.name for p in BROKEN[:6]])
def test_cli_refuses_broken_file_without_traceback_or_output(path, tmp_path):
    out = tmp_path / "run"
    proc = cli("evolve", path, "--generations", "1", "--population", "4", "--out", out)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.startswith("error: ")
    assert not out.exists()  # nothing half-written


def test_a_byte_order_mark_is_tolerated():
    assert mm.load(DATA / "valid" / "bom_quadruped.json") == morpho.load("quadruped")


def test_deeply_nested_junk(tmp_path):
    f = tmp_path / "deep.json"
    f.write_text('{"masses": ' + "[" * 200000 + "]" * 200000 + "}")
    with pytest.raises(mm.MorphologyError, match="nested 200001 levels deep; morpho reads at most 64"):
        mm.load(f)
    proc = cli("validate", f)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_thousands_of_masses(tmp_path):
    def robot(n):
        return {
            "masses": [
                {"id": i, "position": [i * 0.001 - 1, 1.0], "mass": 0.1, "radius": 0.0004}
                for i in range(n)
            ],
            "springs": [{"a": i, "b": i + 1} for i in range(n - 1)],
            "environment": {"fitness": ["distance"]},
        }

    ok = mm.from_data(robot(mm.MAX_MASSES))  # the limit itself loads (in well under a second)
    assert len(ok.masses) == mm.MAX_MASSES
    with pytest.raises(mm.MorphologyError, match="at most 2000 items"):
        mm.from_data(robot(mm.MAX_MASSES + 1))


def test_oversized_file(tmp_path):
    f = tmp_path / "big.json"
    f.write_bytes(b" " * (mm.MAX_FILE_BYTES + 1))
    with pytest.raises(mm.MorphologyError, match="larger than 16 MiB"):
        mm.load(f)


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4)
    ),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_only_ever_give_morphology_error(raw):
    try:
        mm.loads(raw, "fuzz.json")
    except mm.MorphologyError as e:
        assert e.problems


@settings(max_examples=300, deadline=None)
@given(json_values)
def test_random_json_only_ever_gives_morphology_error(value):
    try:
        mm.loads(json.dumps(value), "fuzz.json")
    except mm.MorphologyError as e:
        assert e.problems


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


PATHS = [p for p in _paths(QUAD) if p]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(PATHS), json_values)
def test_mutated_quadruped_gives_a_model_or_errors_with_paths(path, value):
    data = json.loads(json.dumps(QUAD))
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    try:
        mm.from_data(data, "fuzz.json")
    except mm.MorphologyError as e:
        assert all(p.path.startswith("$") or p.path == "" for p in e.problems)
