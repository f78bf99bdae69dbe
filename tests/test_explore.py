"""`morpho explore`: a real pyribs archive over real trials; every elite's fitness and
descriptors are what a trial of it gives; the archive does not depend on workers, Dask or
resumption; bad input exits 2; the archive page plays the clicked elite in headless Chromium."""

from __future__ import annotations

import copy
import csv
import importlib.util
import json
import math
import os
import re
import signal
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import morpho
from morpho import checkpoint as ck
from morpho.apps.explore import (
    INSTALL,
    MEASURES,
    ExploreSettings,
    ExploreState,
    explore,
    read_checkpoint,
    to_json,
    write_checkpoint,
)
from morpho.apps.explore_run import check_work
from morpho.behaviour import classify, describe
from morpho.cli._common import UserError
from morpho.crosscheck import crosscheck
from morpho.errors import CheckpointError
from morpho.evaluate import evaluate_genome
from morpho.genome import GenomeLayout
from morpho.trial import TrialSettings

# Skipped without pyribs, which is imported by the tests that explore, not here: every worker
# collects this file, one runs it, and `import ribs` costs 3-4 CPU-s (scikit-learn, scipy).
if importlib.util.find_spec("ribs") is None:
    pytest.skip("pyribs (the explore extra) is not installed", allow_module_level=True)

SMALL = ExploreSettings(
    iterations=3,
    batch=4,
    cells=10,
    trial=TrialSettings(trial_time=5.0),
    seed=3,
    crosscheck_every=2,
)


def same_state(a: ExploreState, b: ExploreState) -> None:
    assert [r.row() for r in a.history] == [r.row() for r in b.history]
    for name in ("index", "solutions", "fitness", "measures"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.info == b.info
    assert a.checks == b.checks


@pytest.fixture(scope="module")
def robot(quadruped) -> morpho.Morphology:
    return morpho.apply_experiment(quadruped, 3)


@pytest.fixture(scope="module")
def small(robot):
    return explore(robot, SMALL)


def test_every_elite_is_what_its_trial_gives(small, robot):
    """Fitness as `evolve` scores it (an unrecorded trial), descriptors of the recorded trial,
    the cell ribs' grid puts those descriptors in, and the record's statistics."""
    s, layout = small.state, small.layout
    assert len(s.index) > 3 and np.all(np.diff(s.index) > 0)  # sorted, one elite per cell
    terms = tuple(robot.environment.fitness)
    recorded = replace(SMALL.trial, record=True)
    lows = np.array([m.low for m in SMALL.axes])
    widths = np.array([(m.high - m.low) / SMALL.cells for m in SMALL.axes])
    for i, key in enumerate(s.keys()[:4]):
        genome = small.genome(i)
        plain = evaluate_genome(robot, layout, genome, SMALL.trial, terms)
        assert plain.fitness == s.fitness[i] > 0
        trial = evaluate_genome(robot, layout, genome, recorded, terms).trial
        d = describe(robot, trial)
        values = d.as_dict()
        assert [values[k] for k in SMALL.measures] == s.measures[i].tolist()
        assert s.info[key]["class"] == classify(d)
        cell = np.clip(((s.measures[i] - lows) / widths).astype(int), 0, SMALL.cells - 1)
        assert s.index[i] == cell[0] * SMALL.cells + cell[1]
    last = s.history[-1]
    assert last.evaluations == SMALL.iterations * 2 * SMALL.batch
    assert last.elites == len(s.index) and last.coverage == len(s.index) / SMALL.cells**2
    assert last.qd_score == pytest.approx(s.fitness.sum()) and last.best == s.fitness.max()
    assert sum(r.new for r in s.history) >= last.elites  # cells only fill, never empty


def test_every_final_elite_is_crosschecked_on_the_reference(small, robot):
    s = small.state
    assert set(s.checks) == set(s.keys())
    i = len(s.index) // 2
    check = crosscheck(robot, small.layout.decode(small.genome(i)), SMALL.trial)
    stored = s.checks[s.keys()[i]]
    assert stored["reference_fitness"] == check.reference_fitness
    assert stored["fitness"] == s.fitness[i]


def test_result_does_not_depend_on_workers_or_resumption(small, robot, tmp_path):
    same_state(explore(robot, replace(SMALL, workers=2)).state, small.state)
    # Stopped after the first iteration, checkpointed, read back and resumed.
    first = explore(robot, replace(SMALL, iterations=1))
    write_checkpoint(tmp_path, first.state, robot, replace(SMALL, iterations=1))
    state, stored_robot, settings = read_checkpoint(tmp_path)
    assert stored_robot == robot and settings == replace(SMALL, iterations=1)
    same_state(state, first.state)
    resumed = explore(robot, replace(settings, iterations=SMALL.iterations), resume=state)
    same_state(resumed.state, small.state)


@pytest.mark.slow
def test_dask_gives_the_same_archive(small, robot, dask_scheduler):
    state = explore(robot, replace(SMALL, scheduler=dask_scheduler)).state
    same_state(state, small.state)


def test_settings_are_checked():
    for bad in (
        {"measures": ("mean_duty_factor",)},
        {"measures": ("mean_duty_factor", "mean_duty_factor")},
        {"measures": ("mean_duty_factor", "speed")},
        {"batch": 0},
        {"cells": 1.5},
        {"sigma": -1.0},
    ):
        with pytest.raises(morpho.SettingsError, match="ExploreSettings"):
            ExploreSettings(**bad)
    assert set(ExploreSettings().measures) <= set(MEASURES)


# The checkpoint: evolve's envelope and strict validation ------------------------------------
def resealed_file(folder: Path, data: dict, fingerprint: bool = False) -> Path:
    """`data` written as `folder`'s checkpoint with its digest (and with `fingerprint`, its
    fingerprint) recomputed, as a determined editor would."""
    if fingerprint:
        data["fingerprint"] = ck.fingerprint(data["morphology"], data["settings"])
    data["digest"] = ck.digest(data)
    folder.mkdir(exist_ok=True)
    (folder / "checkpoint.json").write_text(json.dumps(data))
    return folder


def edited(data: dict, path: tuple, value) -> dict:
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value(node[path[-1]]) if callable(value) else value
    return data


#: (where, new value, the message) in an explore checkpoint resealed after the edit: each was
#: a traceback or accepted before explore's checkpoint had evolve's validation.
HOSTILE_EXPLORE = [
    (("state", "fitness", 0), math.nan, "$.state.fitness[0]: Input should be a finite number"),
    (("state", "fitness", 0), 5.0, "$.state.fitness[0]: Input should be less than or equal to 1"),
    (("iterations",), math.inf, "$.iterations: Input should be a valid integer"),
    (("iterations",), "5", "$.iterations: Input should be a valid integer"),
    (("iterations",), 2.7, "$.iterations: Input should be a valid integer"),
    (("state", "index", 0), 10**400, "$.state.index[0]: Input should be less than"),
    (("state", "index", 0), -1, "$.state.index[0]: Input should be greater than or equal to 0"),
    (("state", "index"), lambda i: i[::-1], "$.state.index: cells not in increasing order"),
    (("state", "index", -1), 100, "$.state.index: cell 100 outside the 10x10 grid"),
    (("state", "checks"), [1], "$.state.checks: Input should be an object"),
    (("state", "checks"), {"ab": {"x": 1}}, "$.state.checks.ab.fitness: Field required"),
    (("state", "info"), {}, "$.state.info: the elites and their info disagree"),
    (("state", "solutions", 0, 0), 1.5, "$.state.solutions[0][0]: Input should be less than"),
    (("state", "fitness"), lambda f: f[:1], "$.state.fitness: 1 elites, expected"),
    (("state", "history", 0, "iteration"), 4, "$.state.history[0].iteration: 4, expected 0"),
    (("state", "history", 0, "elapsed"), "3", "$.state.history[0].elapsed: Input should be"),
    (("extra",), 1, "$.extra: unknown field"),
]
#: The same for settings, with the fingerprint recomputed too: the command line's bounds hold.
RESEALED_EXPLORE = [
    (("settings", "trial", "numerics", "substeps"), 10**6, "numerics.substeps: must be <= 100"),
    (("settings", "trial", "numerics", "max_step"), 1e-9, "unknown field 'max_step'"),
    (("settings", "cells"), 10**6, "ExploreSettings.cells: must be in [1, 1,000]"),
    (("settings", "trial", "trial_time"), 1e300, "$.settings: TrialSettings.trial_time"),
]


@pytest.fixture(scope="module")
def stored(small, robot) -> dict:
    """`small`'s archive as a checkpoint object."""
    return to_json(small.state, robot, SMALL)


def test_an_explore_checkpoint_round_trips(stored, small, tmp_path):
    state, _, settings = read_checkpoint(resealed_file(tmp_path, copy.deepcopy(stored)))
    same_state(state, small.state)
    assert settings == replace(SMALL, workers=1)


@pytest.mark.parametrize("where, value, message", HOSTILE_EXPLORE)
def test_a_resealed_explore_checkpoint_of_wrong_content_is_refused(
    stored, tmp_path, where, value, message
):
    folder = resealed_file(tmp_path, edited(copy.deepcopy(stored), where, value))
    with pytest.raises(CheckpointError) as info:
        read_checkpoint(folder)
    assert f"{folder / 'checkpoint.json'}: {message}" in str(info.value)


@pytest.mark.parametrize("where, value, message", RESEALED_EXPLORE)
def test_an_explore_checkpoint_keeps_the_command_lines_limits(
    stored, tmp_path, where, value, message
):
    data = edited(copy.deepcopy(stored), where, value)
    with pytest.raises(CheckpointError, match=re.escape(message)):
        read_checkpoint(resealed_file(tmp_path, data, fingerprint=True))


def test_an_explore_checkpoint_without_its_digest_is_refused(stored, tmp_path):
    data = copy.deepcopy(stored)
    (tmp_path / "checkpoint.json").write_text(json.dumps({**data, "digest": None}))
    with pytest.raises(CheckpointError, match=r"\$\.digest: the content does not match"):
        read_checkpoint(tmp_path)


# Bounded work ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "option, value",
    [("--batch", "1000000000"), ("--cells", "100000"), ("--iterations", "10000001")],
)
def test_explore_refuses_unbounded_work_in_one_line(tmp_path, cli, option, value):
    """Before anything is written (these allocated 238 and 37 GiB, or ran on)."""
    proc = cli("explore", "quadruped", option, value, "-o", "x", cwd=tmp_path)
    assert proc.returncode == 2
    err = proc.stderr
    assert err.startswith(f"error: {option}: ") and len(err.splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_explore_refuses_work_beyond_the_memory(robot):
    with pytest.raises(UserError, match=r"--batch 400000: needs about .* GB of memory"):
        check_work(robot, ExploreSettings(batch=400_000), "q", available=10**9)
    with pytest.raises(UserError, match=r"--cells 1000: needs about .* GB of memory"):
        check_work(robot, ExploreSettings(cells=1000), "q", available=10**8)
    check_work(robot, ExploreSettings(), "q", available=10**9)  # the default fits


# The command -------------------------------------------------------------------------------

ARGS = [
    "quadruped",
    "--experiment",
    "3",
    "--iterations",
    "4",
    "--batch",
    "4",
    "--cells",
    "8",
    "--trial-time",
    "5",
    "--seed",
    "2",
    "--crosscheck-every",
    "2",
    "--quiet",
]


@pytest.fixture(scope="module")
def folder(tmp_path_factory, cli) -> Path:
    out = tmp_path_factory.mktemp("explore")
    proc = cli("explore", *ARGS, "--workers", "1", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "coverage" in proc.stdout and "QD-score" in proc.stdout
    return out


def test_command_writes_the_archive_and_its_pictures(folder):
    run = json.loads((folder / "run.json").read_text())
    rows = list(csv.DictReader((folder / "archive.csv").open()))
    assert len(rows) == run["elites"] > 0 and run["complete"] is True
    columns = ["cell_0", "cell_1", "mean_duty_factor", "com_height_ratio", "fitness", "class"]
    columns += ["reference_fitness", "fitness_gap", "gap_flagged", "phi1", "R8"]
    assert set(columns) <= set(rows[0])
    assert all(r["reference_fitness"] != "nan" for r in rows)  # every elite cross-checked
    progress = list(csv.DictReader((folder / "progress.csv").open()))
    assert [int(p["iteration"]) for p in progress] == [0, 1, 2, 3]
    assert float(progress[-1]["qd_score"]) == pytest.approx(sum(float(r["fitness"]) for r in rows))
    for png in ("archive.png", "progress.png"):
        assert (folder / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (folder / "archive.html").read_text()
    players = sorted(p.name for p in (folder / "elites").iterdir())
    assert len(players) == len(rows) and page.count("data-player=") == len(rows)
    for r in rows:
        assert f'data-player="elites/cell_{r["cell_0"]}_{r["cell_1"]}.html"' in page


def test_the_folder_holds_only_what_the_run_folder_list_names(folder):
    """One file list (`runfolder.RUN_FILES`): what --force replaces is what explore writes."""
    from morpho.runfolder import ELITES_FOLDER, RUN_FILES, RUN_MARKER, folder_kind

    names = {p.name for p in folder.iterdir()} - {RUN_MARKER, ELITES_FOLDER}
    assert names <= set(RUN_FILES["explore"]), names - set(RUN_FILES["explore"])
    assert folder_kind(folder) == "explore"


def test_a_resume_with_nothing_to_do_says_so(folder, cli):
    """C11 for explore: fewer iterations than were run is refused naming what to pass; a
    complete exploration is left untouched with "nothing to do"."""
    before = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    proc = cli("explore", "--resume", folder, "--iterations", "2")
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1, proc.stderr
    assert "fewer than the 4 iterations" in proc.stderr and "--iterations 5 or more" in proc.stderr
    proc = cli("explore", "--resume", folder)
    assert proc.returncode == 0 and "nothing to do" in proc.stderr, proc.stderr
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == before


def test_explore_talks_when_piped_and_reports_its_wall_time(tmp_path, cli):
    """C5/C6: a start line, a line per iteration and one before the elites' cross-check and
    the files, all on a pipe; the time reported is the command's wall time (it was the loop's:
    28.8 s of 55)."""
    out = tmp_path / "map"
    args = ["explore", "quadruped", "-e", "3", "--iterations", "2", "--batch", "2", "--cells"]
    args += ["5", "--trial-time", "1", "--crosscheck-every", "1", "--workers", "1", "-o", out]
    started = time.perf_counter()
    proc = cli(*args)
    wall = time.perf_counter() - started
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("exploring quadruped (experiment 3): 16 genes, 2 x 2 genomes")
    assert any(line.startswith("iteration 0 (1/2)  elites ") for line in lines)
    assert any(line.startswith("iteration 1 (2/2)  elites ") for line in lines)
    assert any("cross-checking" in line for line in lines)
    assert any(line.startswith("writing archive.csv") for line in lines)
    reported = float(re.search(r"; ([0-9.]+) s; wrote", lines[-1])[1])
    loop = json.loads((out / "run.json").read_text())["wall_time"]
    # The files, start-up and imports included; the line shows 0.1 s (0.96 s prints as 1.0).
    assert loop < reported <= wall + 0.05


@pytest.mark.slow
def test_resume_after_sigint_gives_the_uninterrupted_archive(folder, tmp_path, cli):
    # A real process: the signal and the exit status 130 are the property.
    proc = cli.start("explore", *ARGS, "--workers", "2", "--out", tmp_path, "--no-players")
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        try:
            if len(json.loads((tmp_path / "checkpoint.json").read_text())["state"]["history"]):
                break
        except (FileNotFoundError, json.JSONDecodeError):
            pass
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert f"Resume with: morpho explore --resume {tmp_path}" in stderr
    assert "Traceback" not in stderr
    assert json.loads((tmp_path / "run.json").read_text())["complete"] is False
    resumed = cli("explore", "--resume", tmp_path, "--workers", "1", "--quiet", "--no-players")
    assert resumed.returncode == 0, resumed.stderr
    for name in ("archive.csv", "progress.csv"):
        assert (tmp_path / name).read_bytes() == (folder / name).read_bytes(), name


def test_bad_input_is_one_line_and_exit_2(folder, tmp_path, cli):
    """In process: each refusal comes before pyribs is imported or anything is written."""
    checks = [
        (("explore", "quadruped", "--descriptors", "duty"), "--descriptors: expected two"),
        (("explore", "quadruped", "--descriptors", "duty, duty"), "--descriptors: expected two"),
        (("explore", "--resume", folder, "--seed", "9"), "the run was made with --seed 2"),
        (
            ("explore", "--resume", folder, "--descriptors", "pitch_mean,phase_lag"),
            "--descriptors mean_duty_factor,com_height_ratio",
        ),
        (("explore", "caterpillar", "--resume", folder), "another morphology"),
        (("explore", "--resume", tmp_path), "no checkpoint"),
    ]
    data = json.loads((folder / "checkpoint.json").read_text())
    data["settings"]["seed"] = 7
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "checkpoint.json").write_text(json.dumps(data))
    checks.append((("explore", "--resume", tmp_path / "t"), "$.digest"))
    data = json.loads((folder / "checkpoint.json").read_text())
    data["state"]["fitness"][0] = 0.5  # the digest covers the archive too, not only settings
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "checkpoint.json").write_text(json.dumps(data))
    checks.append((("explore", "--resume", tmp_path / "e"), "$.digest"))
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "checkpoint.json").write_text(json.dumps(data)[:300])
    checks.append((("explore", "--resume", tmp_path / "c"), "checkpoint.json: "))
    (tmp_path / "f").mkdir()
    os.mkfifo(tmp_path / "f" / "checkpoint.json")  # read through the bounded reader: no hang
    checks.append((("explore", "--resume", tmp_path / "f"), "checkpoint.json: "))
    for args, message in checks:
        proc = cli(*args, timeout=60)  # 60 s: a hang (the FIFO)
        assert proc.returncode == 2, (args, proc.stderr)
        assert message in proc.stderr and len(proc.stderr.splitlines()) == 1, proc.stderr


def test_without_ribs_the_command_names_the_extra(tmp_path, cli, monkeypatch):
    """`import ribs` fails exactly as when it is not installed (a None entry in sys.modules
    is how Python marks a module as unimportable; `import ribs.archives` imports `ribs`
    first, so that an earlier test's import of it does not count)."""
    monkeypatch.setitem(sys.modules, "ribs", None)
    proc = cli("explore", "quadruped", "--out", tmp_path / "x")
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"error: {INSTALL}" and "pip install 'morpho[explore]'" in INSTALL
    assert not (tmp_path / "x").exists()


# The page in a real browser ----------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.skipif(
    __import__("shutil").which("chromium") is None, reason="chromium is not installed"
)
def test_clicking_a_cell_plays_its_elite(folder, tmp_path_factory, robot):
    from test_player_browser import Browser, expected_centres, is_colour

    from morpho.render import Replay, pictures, player

    rows = list(csv.DictReader((folder / "archive.csv").open()))
    row = max(rows, key=lambda r: float(r["fitness"]))
    cell = f"{row['cell_0']}_{row['cell_1']}"
    frame = 60  # 2 s into the trial
    browser = Browser(tmp_path_factory.mktemp("chromium-profile"))
    try:
        session = browser.open(f"{(folder / 'archive.html').as_uri()}#frame={frame}")
        browser.call(
            "Emulation.setDeviceMetricsOverride",
            session,
            width=1600,
            height=900,
            deviceScaleFactor=1,
            mobile=False,
        )
        # The cells are parsed before the script that gives them their click handlers: a click
        # as soon as the cell exists can land before the handler does (CI saw exactly that).
        browser.wait_for(session, "document.readyState === 'complete'")
        box = browser.wait_for(
            session,
            f"(() => {{ const r = document.querySelector('[data-cell=\"{cell}\"]')"
            ".getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; })()",
        )
        # Input events are hit-tested on the last frame the compositor drew, which under load
        # can predate the metrics override and the layout measured above (elementFromPoint,
        # below, reads the current layout): wait until two frames have been drawn since.
        browser.call(
            "Runtime.evaluate",
            session,
            expression="new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))",
            awaitPromise=True,
        )
        for kind in ("mousePressed", "mouseReleased"):
            browser.call(
                "Input.dispatchMouseEvent",
                session,
                type=kind,
                x=box[0],
                y=box[1],
                button="left",
                clickCount=1,
            )
        hit = browser.call(
            "Runtime.evaluate",
            session,
            expression=f"document.elementFromPoint({box[0]}, {box[1]}).dataset.cell || ''",
            returnByValue=True,
        )["result"].get("value")
        assert hit == cell, f"the click at {box} lands on cell {hit!r}, not {cell}"
        browser.wait_for(session, f"document.body.dataset.shown === {json.dumps(cell)}")
        wanted = f"elites/cell_{cell}.html#frame={frame}"
        browser.wait_for(session, f"document.body.dataset.loaded === {json.dumps(wanted)}")
        left, top = browser.wait_for(
            session,
            "(() => { const f = document.getElementById('player'); const r = "
            "f.getBoundingClientRect(); return [r.x + f.clientLeft, r.y + f.clientTop]; })()",
        )
        # The player has drawn the frame once its page says so (`body.dataset.frame`, set at
        # the end of each drawing); its document is another origin (file://), so it is read
        # in a world of its own in that frame.
        child = browser.call("Page.getFrameTree", session)["frameTree"]["childFrames"][0]
        world = browser.call("Page.createIsolatedWorld", session, frameId=child["frame"]["id"])
        browser.wait_for(
            session,
            f"document.body && document.body.dataset.frame === '{frame}'",
            contextId=world["executionContextId"],
        )
        png = browser.call("Page.captureScreenshot", session, format="png")["data"]
    finally:
        browser.close()
    import base64
    import io

    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(base64.b64decode(png))).convert("RGB")).astype(int)
    names = [n for n in row if n.startswith(("phi", "R"))]
    stored = json.loads((folder / "run.json").read_text())
    genome = np.array([float(row[n]) for n in names])
    params = GenomeLayout.of(robot).decode(genome)
    scoring = TrialSettings.from_json(stored["trial"])
    data = player.data(Replay.run(robot, params, scoring=scoring), reference=False)
    centres = expected_centres(data, frame) + np.array([left, top])
    hits = [is_colour(img[int(round(r)), int(round(c))], pictures.MASS_COLOUR) for c, r in centres]
    assert all(hits), f"the elite's masses are not drawn where frame {frame} puts them"
