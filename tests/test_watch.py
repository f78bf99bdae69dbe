"""`morpho watch`: the live page of a run, in real headless Chromium, against a real `morpho
evolve` running in another process."""

from __future__ import annotations

import base64
import io
import json
import os
import subprocess
import sys
import urllib.error
import urllib.request

import numpy as np
import pytest
from PIL import Image
from test_player_browser import CHROMIUM, Browser, is_colour
from typer.testing import CliRunner

from morpho.cli import app
from morpho.render import pictures
from morpho.watch import RunView, classified_sample

runner = CliRunner()
GENERATIONS = 4
#: The fitness curves' colours on the page (watch.html: BEST, MEAN).
BEST_COLOUR, MEAN_COLOUR = (214, 39, 40), (31, 119, 180)


def _morpho(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "morpho", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        **kw,
    )


def _url(proc: subprocess.Popen) -> str:
    """The page address `morpho watch` prints on its first line."""
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.startswith("watching "), line
    return line.split(" at ", 1)[1].split()[0]


@pytest.fixture
def watched(tmp_path):
    """`morpho watch RUN` started before the run exists; yields (url, RUN); stopped after."""
    run = tmp_path / "run"
    proc = _morpho("watch", str(run))
    try:
        yield _url(proc), run
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_the_page_follows_a_running_evolution(watched, tmp_path):
    url, run = watched
    assert url.startswith("http://127.0.0.1:")
    browser = Browser(tmp_path / "profile")
    try:
        session = browser.open(url)
        browser.wait_for(session, "document.body.dataset.status === 'waiting'")
        evolve = _morpho(
            "evolve",
            "quadruped",
            "--experiment",
            "3",
            "--generations",
            str(GENERATIONS),
            "--population",
            "6",
            "--trial-time",
            "2",
            "--seed",
            "1",
            "--workers",
            "1",
            "--crosscheck-every",
            "0",
            "--out",
            str(run),
            env={**os.environ, "COLUMNS": "100"},
        )
        out, _ = evolve.communicate(timeout=300)
        assert evolve.returncode == 0, out
        browser.wait_for(
            session,
            f"document.body.dataset.generationsDone === '{GENERATIONS}' && "
            "document.body.dataset.status === 'complete'",
            timeout=120,
        )
        seen = browser.call(
            "Runtime.evaluate", session, expression="window.watch.seen", returnByValue=True
        )["result"]["value"]
        assert seen[0] == 0 and seen[-1] == GENERATIONS and seen == sorted(seen)
        # The population's classes: a row per class, counts adding up to the population.
        rows = browser.wait_for(
            session,
            "document.querySelectorAll('#classes tr').length && "
            "Array.from(document.querySelectorAll('#classes tr'), r => r.innerText)",
            timeout=120,
        )
        assert sum(int(r.split("\t")[1].split(" of ")[0]) for r in rows) == 6, rows
        # The champion's player is in the frame (it played its 2 s): its masses are drawn.
        browser.wait_for(
            session,
            "(() => { const f = document.getElementById('champion');"
            " return f.contentWindow && f.contentWindow.morpho"
            " && f.contentWindow.document.body.dataset.frame; })()",
            timeout=120,
        )
        png = browser.call("Page.captureScreenshot", session, format="png")["data"]
        img = _pixels(png)
        assert is_colour(img, pictures.MASS_COLOUR).sum() > 50
        curves = img[: img.shape[0] // 2 + 200, :620]
        assert is_colour(curves, BEST_COLOUR).sum() > 20
        assert is_colour(curves, MEAN_COLOUR).sum() > 20
        history = json.loads(urllib.request.urlopen(f"{url}state.json", timeout=30).read())
        assert [r["generation"] for r in history["history"]] == list(range(GENERATIONS))
    finally:
        browser.close()


def _pixels(png_b64: str) -> np.ndarray:
    raw = base64.b64decode(png_b64)
    return np.asarray(Image.open(io.BytesIO(raw)).convert("RGB")).astype(int)


def test_the_view_of_a_missing_or_broken_run_waits_or_says_why(tmp_path):
    view = RunView(tmp_path / "nothing")
    assert not view.refresh() and view.snapshot()["status"] == "waiting"
    folder = tmp_path / "broken"
    folder.mkdir()
    (folder / "checkpoint.json").write_text("{")
    assert view.refresh() is False  # another folder: the first view is unchanged
    broken = RunView(folder)
    assert broken.refresh()
    state = broken.snapshot()
    assert state["status"] == "error" and "checkpoint.json" in state["message"]


def test_classified_sample_spreads_over_the_ranking():
    fitness = np.arange(100.0)
    sample = classified_sample(fitness, 5)
    assert sample.tolist() == [99, 74, 49, 25, 0]  # ranks 0, 25, 50, 74, 99
    assert sorted(classified_sample(fitness[:4], 5).tolist()) == [0, 1, 2, 3]


def test_watch_refuses_a_file(tmp_path):
    f = tmp_path / "x.json"
    f.write_text("{}")
    result = runner.invoke(app, ["watch", str(f)])
    assert result.exit_code == 2 and "is not a folder" in result.output


def test_watch_serves_the_page_and_the_state(tmp_path):
    proc = _morpho("watch", str(tmp_path))
    try:
        url = _url(proc)
        page = urllib.request.urlopen(url, timeout=30).read().decode()
        assert '<canvas id="fitness"' in page
        state = json.loads(urllib.request.urlopen(f"{url}state.json", timeout=30).read())
        assert state["status"] == "waiting"  # an empty folder: no generation yet
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(f"{url}champion.html", timeout=30)  # no champion yet
    finally:
        proc.terminate()
        proc.wait(timeout=30)
