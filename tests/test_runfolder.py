"""Run folders (morpho.runfolder): one file list per kind, the marker and its kind, --force,
folders left by a run killed before its first checkpoint, hostile markers, commands given a
folder of another kind, outputs into a run folder, and what evolve says as it runs and resumes.
Real files, real runs (tiny: 4 individuals, 1-s trials), the CLI in process and in
subprocesses."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

import morpho
from morpho import render
from morpho.cli import app
from morpho.runfolder import (
    CHAMPION_FILES,
    RUN_FILES,
    RUN_MARKER,
    RunFolder,
    RunFolderError,
    check_output,
    folder_kind,
    read_marker,
)

runner = CliRunner()
PACKAGE = Path(morpho.__file__).parent
#: A tiny evolve run: every champion cross-checked at once, and with a gap tolerance of 0 each
#: is flagged (Box2D and the reference never agree to the last digit).
TINY = [
    "quadruped",
    "--experiment",
    "3",
    "--population",
    "4",
    "--trial-time",
    "1",
    "--workers",
    "1",
    "--crosscheck",
    "champions",
    "--crosscheck-every",
    "1",
    "--gap-tolerance",
    "0",
]


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def one_line_error(result, *needles) -> None:
    """Exit status 2, no traceback, one `error:` line holding every needle."""
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.fixture(scope="module")
def run2(tmp_path_factory) -> tuple[Path, str]:
    """A finished 2-generation evolve run and what it printed (stdout is not a terminal)."""
    out = tmp_path_factory.mktemp("runs") / "run"
    result = invoke("evolve", *TINY, "--generations", "2", "--out", out)
    assert result.exit_code == 0, result.output
    return out, result.output


def explore_folder(path: Path, old_marker: bool = False) -> Path:
    """A folder as explore leaves it, marked with its kind (or, `old_marker`, with a marker
    from before kinds and explore's checkpoint format)."""
    path.mkdir(parents=True)
    marker = {"morpho": "run", "fingerprint": "0" * 64}
    if not old_marker:
        marker["kind"] = "explore"
    (path / RUN_MARKER).write_text(json.dumps(marker))
    (path / "checkpoint.json").write_text(json.dumps({"format": "morpho-explore-checkpoint-1"}))
    (path / "archive.csv").write_text("cell_0\n")
    return path


# The file list ---------------------------------------------------------------------------------
def test_one_file_list_names_everything_evolve_and_render_write(run2, tmp_path):
    out, _ = run2
    assert render.RUN_FILES is CHAMPION_FILES  # render_run writes from the run folder's list
    assert set(CHAMPION_FILES.values()) <= set(RUN_FILES["evolve"])
    written = {p.name for p in out.iterdir()} - {RUN_MARKER}
    assert written <= set(RUN_FILES["evolve"]), written - set(RUN_FILES["evolve"])


def test_force_onto_another_run_leaves_none_of_its_files(run2, tmp_path):
    """S5: --force onto a run that was rendered (champion_gait.png and friends) and onto an
    explore folder (its archive and elite players) leaves nothing of either."""
    old = tmp_path / "old"
    old.mkdir()
    for name in (*RUN_FILES["evolve"], *RUN_FILES["explore"]):
        (old / name).write_text("old")
    (old / "elites").mkdir()
    (old / "elites" / "cell_1_2.html").write_text("old")
    (old / "notes.txt").write_text("the user's own")
    (old / RUN_MARKER).write_text(json.dumps({"morpho": "run", "fingerprint": "f" * 64}))
    folder = RunFolder.claim(old, "evolve", "a" * 64, force=True)
    folder.release()
    assert sorted(p.name for p in old.iterdir()) == [RUN_MARKER, "notes.txt"]
    assert read_marker(old).kind == "evolve" and read_marker(old).fingerprint == "a" * 64


def test_force_never_replaces_a_reproduction(tmp_path):
    repro = tmp_path / "repro"
    (repro / "box2d3" / "exp3" / "seed0").mkdir(parents=True)
    (repro / "box2d3" / "exp3" / "seed0" / "result.json").write_text("{}")
    (repro / "summary.json").write_text("{}")
    with pytest.raises(RunFolderError, match="holds a reproduction"):
        RunFolder.claim(repro, "evolve", "a" * 64, force=True)
    assert (repro / "summary.json").exists()


# Kinds -----------------------------------------------------------------------------------------
def test_a_folder_knows_its_kind_and_old_markers_read_as_they_are(run2, tmp_path):
    out, _ = run2
    assert json.loads((out / RUN_MARKER).read_text())["kind"] == "evolve"
    assert folder_kind(explore_folder(tmp_path / "new")) == "explore"
    assert folder_kind(explore_folder(tmp_path / "old", old_marker=True)) == "explore"
    old_evolve = tmp_path / "old_evolve"
    old_evolve.mkdir()
    (old_evolve / RUN_MARKER).write_text(json.dumps({"morpho": "run", "fingerprint": "0" * 64}))
    assert folder_kind(old_evolve) == "evolve"  # a marker from before kinds, nothing else
    assert folder_kind(tmp_path / "missing") is None


@pytest.mark.parametrize("old_marker", [False, True], ids=["marker-kind", "old-marker"])
@pytest.mark.parametrize(
    "args, needles",
    [
        (("render", "{f}"), ["explore folder", "morpho render cannot use it", "archive.html"]),
        (("watch", "{f}"), ["explore folder", "morpho watch cannot use it"]),
        (("compare", "{f}"), ["explore folder", "morpho compare cannot use it"]),
        (("evolve", "--resume", "{f}"), ["explore folder", "morpho explore --resume"]),
    ],
    ids=["render", "watch", "compare", "evolve-resume"],
)
def test_a_command_given_an_explore_folder_says_what_it_is(tmp_path, old_marker, args, needles):
    """C9: one line naming the folder once, what it is and what to run instead (was
    `TrialSettings.trial_time ... got 0.0`, "not a morpho checkpoint")."""
    folder = explore_folder(tmp_path / "map", old_marker)
    result = invoke(*(a.format(f=folder) for a in args))
    one_line_error(result, *needles)
    assert result.output.count(str(folder)) <= 2  # the path and what to run with it


def test_explore_resume_of_an_evolve_run_says_what_it_is(run2):
    out, _ = run2
    pytest.importorskip("ribs")
    one_line_error(invoke("explore", "--resume", out), "an evolve folder", "morpho evolve --resume")


# Outputs into a run folder (C14) ----------------------------------------------------------------
def test_outputs_into_a_run_folder_or_over_a_file_need_force(run2, tmp_path):
    out, _ = run2
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    one_line_error(
        invoke("render", "quadruped", "-f", "strip", "--trial-time", "0.2", "-o", out / "a.png"),
        "inside the run folder",
        "--force",
    )
    one_line_error(invoke("show", "quadruped", "-o", out / "q.png"), "inside the run folder")
    one_line_error(invoke("compare", out, "-o", out), "inside the run folder")
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before  # nothing written
    existing = tmp_path / "q.png"
    existing.write_bytes(b"mine")
    one_line_error(invoke("show", "quadruped", "-o", existing), "exists; add --force")
    assert existing.read_bytes() == b"mine"
    result = invoke("show", "quadruped", "-o", existing, "--force")
    assert result.exit_code == 0, result.output
    assert existing.read_bytes()[:4] == b"\x89PNG"


def test_check_output_allows_a_new_file_outside_run_folders(tmp_path):
    check_output(tmp_path / "new.png", force=False)  # no exception
    with pytest.raises(RunFolderError, match="exists"):
        (tmp_path / "old.png").write_text("x")
        check_output(tmp_path / "old.png", force=False)


# A run killed before its first checkpoint; hostile markers ------------------------------------
def test_a_folder_holding_only_a_marker_is_taken_again_by_the_same_command(tmp_path):
    """kill -9 before the first checkpoint leaves only the marker: the same command takes the
    folder again, and --resume says there is nothing to resume and what to run."""
    out = tmp_path / "killed"
    out.mkdir()
    (out / RUN_MARKER).write_text(
        json.dumps({"morpho": "run", "kind": "evolve", "fingerprint": "e" * 64})
    )
    (out / ".checkpoint.json.abcd1234.tmp").write_text("half")  # what the killed writer left
    one_line_error(
        invoke("evolve", "--resume", out), "before its first checkpoint", "without --resume"
    )
    result = invoke("evolve", *TINY, "--generations", "1", "--crosscheck", "off", "--out", out)
    assert result.exit_code == 0, result.output
    assert (out / "checkpoint.json").is_file() and read_marker(out).kind == "evolve"
    assert not (out / ".checkpoint.json.abcd1234.tmp").exists()


def _fifo(path: Path) -> None:
    os.mkfifo(path)


def _dev_zero(path: Path) -> None:
    path.symlink_to("/dev/zero")


@pytest.mark.parametrize(
    "make, said",
    [
        (_fifo, "not a regular file (a FIFO)"),
        (_dev_zero, "not a regular file (a device or socket)"),
        (lambda p: p.write_bytes(b"\xff\x00garbage"), "not UTF-8 text"),
        (lambda p: p.write_text("{nope"), "invalid JSON"),
        (lambda p: p.write_text('{"morpho": "run", "kind": "mine", "fingerprint": "x"}'), "kind"),
        (lambda p: p.write_text("[1, 2]"), "not a morpho marker"),
        (lambda p: p.write_text('{"morpho": "run", "kind": [1], "fingerprint": "x"}'), "kind"),
    ],
    ids=["fifo", "dev-zero", "binary", "bad-json", "unknown-kind", "not-a-marker", "list-kind"],
)
def test_a_hostile_marker_is_reported_as_what_it_is(tmp_path, make, said, cli):
    """Read through the bounded reader: never a hang, never "a run of another robot"."""
    out = tmp_path / "run"
    out.mkdir()
    make(out / RUN_MARKER)
    assert said in read_marker(out).problem
    proc = cli("evolve", *TINY, "--generations", "1", "--out", out, timeout=60)  # 60 s: a hang
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert said in proc.stderr and "another robot" not in proc.stderr, proc.stderr
    assert [p.name for p in out.iterdir()] == [RUN_MARKER]  # nothing written, nothing removed


# What evolve says (C5-C7, C11, the result's note) -------------------------------------------------
def test_evolve_talks_through_its_final_checks(run2):
    """C7: after the last generation a line for the champions' cross-checks, the result's
    perturbations and the files, before the result; the note on the result is a sentence."""
    _, said = run2
    lines = said.splitlines()
    last = max(i for i, line in enumerate(lines) if line.startswith("generation 1 (2/2)"))
    assert any("cross-checking" in line for line in lines[:last])
    after = lines[last + 1 :]
    assert after[0].startswith("result (generation ") and "trials with the time step" in after[0]
    assert after[1].startswith("writing the run's files")
    assert any(line.startswith("result: fitness") for line in after[2:])
    assert "note: result chosen: every champion was flagged" in said
    assert "the result is every" not in said


def test_generations_are_counted_from_0_and_a_resume_with_nothing_to_do_says_so(run2, tmp_path):
    """C11: "generation N" is history.csv's 0-based number everywhere; a resume that asks for
    fewer generations than were run, or finds the run complete, says so and what to pass."""
    out, said = run2
    assert re.search(r"^generation 0 \(1/2\)", said, re.M)
    assert re.search(r"^generation 1 \(2/2\)", said, re.M)
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    one_line_error(
        invoke("evolve", "--resume", out, "--generations", "1"),
        "fewer than the 2 generations",
        "--generations 3 or more",
    )
    result = invoke("evolve", "--resume", out)
    assert result.exit_code == 0 and "nothing to do" in result.output, result.output
    assert "--generations 3 or more" in result.output and "about -" not in result.output
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before
    extended = tmp_path / "extended"
    extended.mkdir()
    for p in out.iterdir():
        (extended / p.name).write_bytes(p.read_bytes())
    result = invoke("evolve", "--resume", extended, "--generations", "3")
    assert result.exit_code == 0, result.output
    assert "generations 0 to 1 done, continuing from generation 2" in result.output
    assert re.search(r"^generation 2 \(3/3\)", result.output, re.M)


# Ctrl-C at start-up (item 8) ----------------------------------------------------------------------
def test_ctrl_c_while_the_package_imports_is_recorded_then_one_line_and_130():
    """Signals that come while `morpho` imports (the command line's first statements) are
    recorded, not raised mid-import; main then exits 130 with one line. Deterministic: the
    signals are raised from inside the process at the points the race hit."""
    script = (
        "import os, signal, sys\n"
        "sys.argv[0] = '-m'; sys.orig_argv = [sys.executable, '-m', 'morpho']  # as runpy has\n"
        "import morpho\n"
        "os.kill(os.getpid(), signal.SIGINT); os.kill(os.getpid(), signal.SIGINT)\n"
        "from morpho.__main__ import main\n"
        "main()\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 130 and proc.stderr.strip() == "interrupted", proc.stderr


def test_another_programs_python_m_keeps_its_ctrl_c_when_it_imports_morpho():
    """`python -m other` has sys.argv[0] == '-m' while it imports too: morpho's start-up
    recording is for `python -m morpho` (and the `morpho` script) only. The child sets Python's
    own handler first: a process started with SIGINT ignored (a shell's background job, and
    then every process it starts) keeps it ignored, which is not morpho's doing (seen in CI
    started with `&`)."""
    script = (
        "import signal, sys\n"
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "sys.argv[0] = '-m'; sys.orig_argv = [sys.executable, '-m', 'other']\n"
        "import morpho\n"
        "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert proc.stdout.strip() == "True", proc.stderr


def test_a_second_ctrl_c_while_the_first_is_handled_is_ignored():
    script = (
        "import signal, sys\n"
        "from morpho import __main__ as m\n"
        "signal.signal(signal.SIGINT, m._interrupt_once)\n"
        "try:\n"
        "    signal.raise_signal(signal.SIGINT)\n"
        "except KeyboardInterrupt:\n"
        "    signal.raise_signal(signal.SIGINT)  # while the first is handled: ignored\n"
        "    print('one')\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0 and proc.stdout.strip() == "one", proc.stderr


@pytest.mark.slow
def test_two_quick_ctrl_cs_at_start_up_never_give_a_traceback_from_morpho(tmp_path):
    """Two SIGINTs 2 ms apart at 10 moments of start-up: exit 130 (or killed by SIGINT before
    Python installed its handler), and no traceback through morpho's code. (CPython's own
    start-up, before the package's first statement, can still print one, exit 1: out of its
    reach. In 60 tries at load ~10, 30-330 ms after the start, a traceback came from CPython's
    start-up 12 times before the fix and 18 after, from morpho's code 5 times before, 0 after.)"""
    for i in range(10):
        out = tmp_path / f"r{i}"
        proc = subprocess.Popen(
            [sys.executable, "-m", "morpho", "evolve", *TINY, "--generations", "1", "-o", out],
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            proc.wait(0.05 + 0.1 * i)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(0.002)
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGINT)
        stderr = proc.communicate(timeout=120)[1]
        assert f"{PACKAGE}/" not in stderr, (i, stderr)  # no traceback through morpho's code
        if "Traceback" not in stderr:  # else CPython's own start-up (site, runpy) was hit
            assert proc.returncode in (0, 130, -signal.SIGINT), (i, proc.returncode, stderr)


def test_signals_held_back_by_a_native_import_are_handled_after_it_each_one():
    """`interrupts_deferred` (around an engine binding's import: pyb2d3's native init calls
    back into Python, and a KeyboardInterrupt raised there aborted the process, exit -6, as
    test_two_quick_ctrl_cs_at_start_up_never_give_a_traceback_from_morpho once saw): morpho's
    handlers record the signals instead of acting, and each one is handled, in order, once
    the block ends; two Ctrl-Cs stay two (a run's second one abandons it)."""
    from morpho.runfolder import deferred, interrupts_deferred

    calls: list[int] = []

    def handler(signum: int, frame: object) -> None:
        if not deferred(signum):
            calls.append(signum)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        with interrupts_deferred():
            for _ in range(2):
                signal.raise_signal(signal.SIGINT)
                time.sleep(0.01)  # Python runs the handler here, inside the block
            assert calls == []
        assert calls == [signal.SIGINT, signal.SIGINT]
    finally:
        signal.signal(signal.SIGINT, previous)
