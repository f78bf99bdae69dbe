"""Hostile input: a corpus of broken files and fuzzing of the loader and the CLI.

Every bad input must give MorphologyError (a one-line-per-problem message) from the library, and
exit status 2 with no traceback and no output folder from the CLI.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import morpho
from morpho import morphology as mm

DATA = Path(__file__).parent / "data"
BROKEN = sorted((DATA / "broken").glob("*.json"))
QUAD = json.loads(morpho.bundled.resolve("quadruped").read_text())


@pytest.mark.parametrize("path", BROKEN, ids=[p.name for p in BROKEN])
def test_broken_file_is_refused_with_one_clear_error(path):
    with pytest.raises(mm.MorphologyError) as info:
        mm.load(path)
    assert str(info.value).startswith(f"{path}: ")
    assert all(p.message for p in info.value.problems)


@pytest.mark.parametrize("path", BROKEN[:6], ids=[p.name for p in BROKEN[:6]])
def test_cli_refuses_broken_file_without_traceback_or_output(path, tmp_path, cli):
    out = tmp_path / "run"
    proc = cli("evolve", path, "--generations", "1", "--population", "4", "--out", out)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.startswith("error: ")
    assert not out.exists()  # nothing half-written


def test_a_byte_order_mark_is_tolerated():
    assert mm.load(DATA / "valid" / "bom_quadruped.json") == morpho.load("quadruped")


def test_deeply_nested_junk(tmp_path, cli):
    f = tmp_path / "deep.json"
    f.write_text('{"masses": ' + "[" * 200000 + "]" * 200000 + "}")
    with pytest.raises(
        mm.MorphologyError, match="nested 200001 levels deep; morpho reads at most 64"
    ):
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


# The input boundary (issue 13): every file morpho reads, bounded and strictly validated ----------
import copy  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import re  # noqa: E402

from morpho import checkpoint as ck  # noqa: E402
from morpho._files import MAX_JSON_DEPTH, json_depth, read_json  # noqa: E402
from morpho.apps.evolve_run import check_work  # noqa: E402
from morpho.cli._common import UserError  # noqa: E402
from morpho.errors import CheckpointError, InputError, UnreadableFile  # noqa: E402
from morpho.genome import load_parameters  # noqa: E402
from morpho.render.player import script_safe  # noqa: E402
from morpho.runfolder import slug  # noqa: E402

V01 = DATA / "checkpoint_v0.1"
NOTHING_WRITTEN = ["--generations", "1", "--population", "4", "--trial-time", "1", "--quiet"]


def assert_one_line_error(proc, *needles):
    """Exit status 2, no traceback, every stderr line an `error: ` line naming the problem."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert lines and all(line.startswith("error: ") for line in lines), proc.stderr
    for needle in needles:
        assert needle in proc.stderr, proc.stderr


@pytest.fixture(scope="module")
def v2_checkpoint() -> dict:
    """The v0.1 checkpoint as this morpho writes it (format 2, with its digest)."""
    state, robot, settings = ck.read_checkpoint(V01)
    return ck.to_json(state, robot, settings)


def resealed(data: dict, fingerprint: bool = False) -> dict:
    """`data` with its digest (and with `fingerprint`, its fingerprint) recomputed, as a
    determined editor would."""
    if fingerprint:
        data["fingerprint"] = ck.fingerprint(data["morphology"], data["settings"])
    data["digest"] = ck.digest(data)
    return data


def test_json_depth_counts_brackets_outside_strings():
    assert json_depth(b"1") == 0
    assert json_depth(b'[[1, "[[[\\"["], {}]') == 2
    assert json_depth(b'{"a": [{"b": []}]}') == 4


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: os.mkfifo(p), "not a regular file (a FIFO)"),
        (lambda p: p.mkdir(), "is a directory"),
        (lambda p: None, "no such file"),
        (lambda p: p.write_bytes(b"\xff\xfe{}"), "not UTF-8 text"),
        (lambda p: p.write_text("[" * 5000 + "]" * 5000), "JSON nested 5000 levels deep"),
        (lambda p: p.write_text('{"a": 1, "a": 2}'), "duplicate key 'a'"),
        (lambda p: p.write_bytes(b" " * (16 * 2**20 + 1)), "larger than 16 MiB"),
    ],
    ids=["fifo", "folder", "missing", "not-utf8", "deep", "duplicate-key", "too-large"],
)
def test_the_reader_refuses_what_is_not_a_small_regular_json_file(tmp_path, make, message):
    path = tmp_path / "file.json"
    make(path)
    with pytest.raises(UnreadableFile, match=re.escape(message)) as info:
        read_json(path)  # never blocks, never a RecursionError or MemoryError
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_the_reader_refuses_a_character_device():
    with pytest.raises(UnreadableFile, match="not a regular file"):
        read_json("/dev/zero")


def test_a_5000_deep_valid_json_is_not_called_invalid(tmp_path):
    f = tmp_path / "deep.json"
    f.write_text("[" * 5000 + "]" * 5000)
    with pytest.raises(mm.MorphologyError) as info:
        mm.load(f)
    assert "invalid" not in str(info.value)
    assert f"nested 5000 levels deep; morpho reads at most {MAX_JSON_DEPTH}" in str(info.value)


def test_cli_never_blocks_on_a_fifo_or_reads_a_device(tmp_path, cli):
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    for args in (
        ("validate", fifo),
        ("simulate", "quadruped", "--genome", fifo, "--trial-time", "0.1"),
        ("simulate", "/dev/zero"),
        ("simulate", "quadruped", "--genome", "/dev/zero", "--trial-time", "0.1"),
    ):
        assert_one_line_error(cli(*args, timeout=60), "not a regular file")  # 60 s: a hang


def test_a_fifo_checkpoint_or_run_json_is_refused(tmp_path, v2_checkpoint, cli):
    run = tmp_path / "run"
    run.mkdir()
    os.mkfifo(run / "checkpoint.json")
    assert_one_line_error(cli("evolve", "--resume", run, timeout=60), "not a regular file (a FIFO)")
    (run / "checkpoint.json").unlink()
    (run / "checkpoint.json").write_text(json.dumps(v2_checkpoint))
    os.mkfifo(run / "run.json")
    assert_one_line_error(
        cli("evolve", "--resume", run, timeout=60), "run.json: not a regular file"
    )


@pytest.mark.parametrize("name", ["checkpoint.json", "run.json"])
def test_deep_json_in_a_run_folder_is_one_line(tmp_path, v2_checkpoint, name, cli):
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.json").write_text(json.dumps(v2_checkpoint))
    (run / name).write_text("[" * 100000 + "]" * 100000)
    proc = cli("evolve", "--resume", run)
    assert_one_line_error(proc, f"{name}: ", "JSON nested 100000 levels deep")


def test_a_run_json_of_the_wrong_type_is_one_line(tmp_path, v2_checkpoint, cli):
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.json").write_text(json.dumps(v2_checkpoint))
    (run / "run.json").write_text("[1]")
    assert_one_line_error(cli("evolve", "--resume", run), "run.json: $: Input should be")


def test_long_names_and_symlink_loops_are_one_line(tmp_path, cli):
    long = "x" * 300
    assert_one_line_error(cli("validate", long), "no bundled morphology")
    out = tmp_path / "a" / long
    proc = cli("evolve", "quadruped", *NOTHING_WRITTEN, "--out", out)
    assert_one_line_error(proc, "File name too long")
    assert not (tmp_path / "a").exists()  # no stub folder, not even the parent
    (tmp_path / "loop1").symlink_to(tmp_path / "loop2")
    (tmp_path / "loop2").symlink_to(tmp_path / "loop1")
    assert_one_line_error(cli("validate", tmp_path / "loop1"), "Too many levels of symbolic links")


# Checkpoints: the digest covers everything; a resealed checkpoint is still validated -----------
def test_a_v2_checkpoint_round_trips_and_any_edit_breaks_its_digest(v2_checkpoint):
    state, _, _ = ck.from_json(copy.deepcopy(v2_checkpoint))
    assert state.generations_done == 2
    for edit in (
        lambda d: d["history"][0].update(mean=d["history"][0]["mean"] + 1e-9),
        lambda d: d["population"][0].__setitem__(0, d["population"][0][0] * 1.0001),
        lambda d: d["fitness"].__setitem__(1, 0.5),
        lambda d: d["best"].update(fitness=0.9),
        lambda d: d["checks"].clear(),
    ):
        data = copy.deepcopy(v2_checkpoint)
        edit(data)
        with pytest.raises(CheckpointError, match=r"\$\.digest: the content does not match"):
            ck.from_json(data)


def edited(data: dict, path: tuple, value) -> dict:
    """`data` with the value at `path` replaced by `value` (or by `value(old)` if callable)."""
    node = data
    for key in path[:-1]:
        node = node[key]
    old = node.get(path[-1]) if isinstance(node, dict) else node[path[-1]]
    node[path[-1]] = value(old) if callable(value) else value
    return data


#: (where, new value, the message): content a determined editor resealed (digest recomputed).
HOSTILE_CHECKPOINTS = [
    (("generations",), math.inf, "$.generations: Input should be a valid integer"),
    (("best_generation",), math.inf, "$.best_generation: Input should be a valid integer"),
    (("fitness", 0), "0.5", "$.fitness[0]: Input should be a valid number"),
    (("history", 0, "elapsed"), "3", "$.history[0].elapsed: Input should be a valid number"),
    (("behaviours",), {"ab": 3}, "$.behaviours.ab: Input should be an object"),
    (("checks",), [1], "$.checks: Input should be an object"),
    (("population", 0, 0), math.nan, "$.population[0][0]: Input should be a finite number"),
    (("population", 0, 0), 1e9, "$.population: genes outside their ranges"),
    (
        ("population",),
        lambda pop: [[g * 10 for g in row] for row in pop],
        "$.population: genes outside their ranges",
    ),
    (("fitness",), lambda f: f[:1], "$.fitness: 1 values, expected 6"),
    (("fitness", 0), 2.0, "$.fitness[0]: Input should be less than or equal to 1"),
    (("history", 1, "generation"), 5, "$.history[1].generation: 5, expected 1"),
    (("best_generation",), 7, "$.best_generation: 7 not in the history"),
    (("best_genome",), lambda g: [g], "$.best_genome[0]: Input should be a valid number"),
    (("extra",), 1, "$.extra: unknown field"),
]
#: The same for the morphology and settings, with the fingerprint recomputed too.
RESEALED_SETTINGS = [
    (("morphology", "masses", 0, "mass"), "x", "$.morphology.masses[0].mass"),
    (("settings", "trial", "trial_time"), 1e300, "$.settings: TrialSettings.trial_time"),
    (
        ("settings", "trial", "numerics", "dt"),
        1e-9,
        "$.settings: TrialSettings.numerics.dt: must be >= 1e-05 s",
    ),
    (
        ("settings", "ga", "population"),
        10**9,
        "$.settings: GASettings.population: must be in [2, 1,000,000]",
    ),
    # The command line's bounds hold a checkpoint too (these ran until killed, or were taken).
    (
        ("settings", "crosscheck_step"),
        1e-9,
        "$.settings: EvolutionSettings.crosscheck_step: must be >= 1e-05 s",
    ),
    (
        ("settings", "trial", "numerics", "substeps"),
        10**6,
        "$.settings: TrialSettings.numerics.substeps: must be <= 100",
    ),
    (  # a knob of another engine than the run's
        ("settings", "trial", "numerics", "max_step"),
        1e-9,
        "$.settings: Box2D3Numerics: unknown field 'max_step'",
    ),
]


@pytest.mark.parametrize("where, value, message", HOSTILE_CHECKPOINTS)
def test_a_resealed_checkpoint_of_wrong_content_is_refused(v2_checkpoint, where, value, message):
    data = edited(copy.deepcopy(v2_checkpoint), where, value)
    with pytest.raises(CheckpointError) as info:
        ck.from_json(resealed(data), "checkpoint.json")
    assert f"checkpoint.json: {message}" in str(info.value)


@pytest.mark.parametrize("where, value, message", RESEALED_SETTINGS)
def test_a_checkpoint_with_a_recomputed_fingerprint_keeps_the_limits(
    v2_checkpoint, where, value, message
):
    data = edited(copy.deepcopy(v2_checkpoint), where, value)
    with pytest.raises(CheckpointError) as info:
        ck.from_json(resealed(data, fingerprint=True), "checkpoint.json")
    assert f"checkpoint.json: {message}" in str(info.value)


def test_a_later_checkpoint_relabelled_as_format_1_is_refused(v2_checkpoint):
    """Format 1 had no digest: a format-2 checkpoint relabelled "morpho-checkpoint-1" with its
    digest deleted (to have an edited value resumed) is refused for the fields format 1 did
    not have; morpho 0.1's own checkpoint still loads."""
    data = copy.deepcopy(v2_checkpoint)
    data["format"] = "morpho-checkpoint-1"
    del data["digest"]
    data["history"][0]["mean"] += 0.01
    with pytest.raises(CheckpointError, match="not a field of format 'morpho-checkpoint-1'"):
        ck.from_json(data, "checkpoint.json")
    data = copy.deepcopy(v2_checkpoint)
    data["format"] = "morpho-checkpoint-1"  # with its digest: format 1 had none
    with pytest.raises(CheckpointError, match=r"\$: digest: not a field of format"):
        ck.from_json(data, "checkpoint.json")
    assert ck.read_checkpoint(V01)[0].generations_done == 2


def test_cli_refuses_a_hostile_checkpoint_in_one_line_and_writes_nothing(
    tmp_path, v2_checkpoint, cli
):
    run = tmp_path / "run"
    run.mkdir()
    data = copy.deepcopy(v2_checkpoint)
    data["settings"]["trial"].update(trial_time=1e300)  # would run forever
    (run / "checkpoint.json").write_text(json.dumps(resealed(data, fingerprint=True)))
    proc = cli("evolve", "--resume", run, "--quiet")
    assert_one_line_error(proc, "checkpoint.json: $.settings: TrialSettings.trial_time")
    assert sorted(p.name for p in run.iterdir()) == ["checkpoint.json"]


# Genomes (--genome best.json) ------------------------------------------------------------------
HOSTILE = DATA / "hostile"
#: The hostile genome files and what each must be refused with.
HOSTILE_GENOMES = {
    "genome_2d_R.json": "$.parameters.R[0]: Input should be a valid number",
    "genome_nan_k.json": "$.parameters.k: Input should be a finite number",
    "genome_null_phi.json": "$.parameters.phi[0]: Input should be a valid number",
    "genome_infinity_A.json": "$.parameters.A: Input should be a finite number",
    "genome_string_k.json": "$.parameters.k: Input should be a valid number",
    "genome_zero_T.json": "$.parameters.T: Input should be greater than 0",
    "genome_seven_R.json": "$.parameters: not of this morphology",
    "genome_list.json": "$: Input should be a valid dictionary",
    "genome_deep.json": "JSON nested 100000 levels deep",
    "genome_duplicate_key.json": "invalid JSON: duplicate key 'parameters'",
}


def test_the_hostile_genome_corpus_is_complete():
    assert sorted(p.name for p in HOSTILE.glob("genome_*.json")) == sorted(HOSTILE_GENOMES)


@pytest.mark.parametrize("name", sorted(HOSTILE_GENOMES))
def test_a_hostile_genome_is_refused(name):
    path = HOSTILE / name
    with pytest.raises(InputError) as info:
        load_parameters(path, morpho.load("quadruped"))
    assert f"{path}: {HOSTILE_GENOMES[name]}" in str(info.value)


@pytest.mark.parametrize("name", ["genome_2d_R.json", "genome_nan_k.json", "genome_deep.json"])
def test_cli_refuses_a_hostile_genome_in_one_line(name, cli):
    proc = cli("simulate", "quadruped", "--genome", HOSTILE / name, "--trial-time", "0.1")
    assert_one_line_error(proc, f"{name}: {HOSTILE_GENOMES[name]}")


# Names -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, expected",
    [
        ("quadruped", "quadruped"),
        ("../../x", "x"),
        ("/abs/path", "abs-path"),
        ("a\x00b", "a-b"),
        ("m$\\sqrt{x}$ <!--<script>", "m-sqrt-x-script"),
        ("über robot", "ber-robot"),
        ("...", "robot"),
        ("y" * 10**6, "y" * 64),
    ],
)
def test_the_default_folder_is_a_bounded_slug_of_the_name(name, expected):
    assert slug(name) == expected


def test_the_player_escapes_what_could_end_its_script():
    safe = script_safe(json.dumps({"name": "<!--<script></script>&"}))
    assert "<" not in safe and ">" not in safe and "&" not in safe
    assert json.loads(safe) == {"name": "<!--<script></script>&"}


def test_a_name_with_mathtext_is_drawn_as_plain_text(tmp_path, cli):
    robot = copy.deepcopy(QUAD)
    robot["name"] = "$\\sqrt{" * 12 + " a $x^2$ robot"  # unbalanced mathtext, 98 characters
    f = tmp_path / "tex.json"
    f.write_text(json.dumps(robot))
    proc = cli("show", f, "--out", tmp_path / "tex.png")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "tex.png").stat().st_size > 0


# Bounds on work and one-line option errors -------------------------------------------------------
@pytest.mark.parametrize(
    "args, message",
    [
        (["--workers", "0"], "error: --workers: must be >= 1, got 0"),
        (["--dt", "1e-9"], "error: --dt: must be >= 0.00001, got 1e-9"),
        (["--experiment", "9"], "'9' is not one of '1', '2', '3', '4'"),
        (["--population", "1000000000"], "error: --population: must be <= 1000000"),
        (["--trial-time", "1000000"], "takes 1.2e+08 steps, more than the 1e+08 allowed"),
        (["--bogus"], "error: No such option: --bogus"),
    ],
)
def test_option_errors_are_one_line_and_write_nothing(tmp_path, args, message, cli):
    out = tmp_path / "run"
    proc = cli("evolve", "quadruped", "--generations", "1", "--out", out, *args)
    assert_one_line_error(proc, message)
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_a_population_beyond_the_memory_is_refused():
    robot = morpho.load("quadruped")
    settings = morpho.EvolutionSettings(ga=morpho.GASettings(population=100_000))
    check_work(robot, settings, available=2 * 10**9)  # 0.5 GB of 2 GB: accepted
    with pytest.raises(UserError, match="--population 100000: a generation needs about 0.531 GB"):
        check_work(robot, settings, available=10**9)
