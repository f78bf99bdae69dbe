"""`morpho watch`: the live page of a run, in real headless Chromium, against a real `morpho
evolve` running in another process."""

from __future__ import annotations

import base64
import http.client
import io
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import urllib.error
import urllib.request

import numpy as np
import pytest
from PIL import Image
from test_player_browser import CHROMIUM, Browser, is_colour
from typer.testing import CliRunner

import morpho
from morpho.apps.watch import RunView, local_host
from morpho.behaviour import CLASS_COLOURS
from morpho.checkpoint import write_checkpoint
from morpho.cli import app
from morpho.evolution import EvolutionSettings, evolve
from morpho.ga import GASettings
from morpho.render import pictures
from morpho.trial import TrialSettings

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
        # The champions' classes: a row per class, counts adding up to the generations, each
        # bar in the class's colour of the one table (behaviour.CLASS_COLOURS).
        rows = browser.wait_for(
            session,
            "document.querySelectorAll('#classes tr').length && "
            "Array.from(document.querySelectorAll('#classes tr'), r => [r.dataset.class, "
            "r.innerText, getComputedStyle(r.querySelector('.bar')).backgroundColor])",
            timeout=120,
        )
        assert sum(int(r[1].split("\t")[1].split(" of ")[0]) for r in rows) == GENERATIONS, rows
        for name, _, colour in rows:
            red, green, blue = (int(CLASS_COLOURS[name][k : k + 2], 16) for k in (1, 3, 5))
            assert colour == f"rgb({red}, {green}, {blue})", (name, colour)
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


@pytest.fixture(scope="module")
def checkpointed(tmp_path_factory, quadruped):
    """A run folder holding the checkpoint of a tiny real evolution (3 generations of 4)."""
    folder = tmp_path_factory.mktemp("checkpointed")
    robot = morpho.apply_experiment(quadruped, 3)
    settings = EvolutionSettings(
        generations=3,
        ga=GASettings(population=4),
        trial=TrialSettings(trial_time=2.0),
        seed=1,
        crosscheck_every=0,
    )
    result = evolve(
        robot,
        settings,
        on_generation=lambda _, state: write_checkpoint(folder, state, robot, settings),
    )
    return folder, [r.best_class for r in result.history]


def test_the_view_shows_the_classes_the_run_recorded(checkpointed):
    """The view re-simulated up to 32 individuals per generation; it now shows the champions'
    classes as the run recorded them, and simulates the champion only when a page asks."""
    folder, recorded = checkpointed
    view = RunView(folder)
    assert view.refresh()
    state = view.snapshot()
    assert state["classes"] == {c: recorded.count(c) for c in CLASS_COLOURS if c in recorded}
    assert sum(state["classes"].values()) == 3 and state["classes_generation"] == 2
    assert state["class_colours"] == CLASS_COLOURS
    assert view._champion_page is not None  # pending: not simulated by refresh
    assert "<canvas" in view.champion_html() and view._champion_page is None


@pytest.mark.parametrize(
    ("host", "answered"),
    [
        ("127.0.0.1", True),
        ("127.0.0.1:8080", True),
        ("localhost:1234", True),
        ("LOCALHOST", True),
        ("[::1]:80", True),
        ("evil.example", False),
        ("evil.example:8080", False),
        ("127.0.0.1.evil.example", False),
        ("localhost.evil.example:80", False),
        ("127.0.0.1:80@evil.example", False),
        ("", False),
        (None, False),
    ],
)
def test_local_host_names_only_this_machine(host, answered):
    assert local_host(host) is answered


def test_watch_refuses_a_file(tmp_path):
    f = tmp_path / "x.json"
    f.write_text("{}")
    result = runner.invoke(app, ["watch", str(f)])
    assert result.exit_code == 2 and "is not a folder" in result.output


def _get(url: str, path: str, host: str) -> int:
    """The status of GET `path` on the server at `url`, with the Host header `host`."""
    address = url.split("//", 1)[1].rstrip("/")
    connection = http.client.HTTPConnection(address, timeout=30)
    try:
        connection.putrequest("GET", path, skip_host=True)
        connection.putheader("Host", host)
        connection.endheaders()
        response = connection.getresponse()
        response.read()
        return response.status
    finally:
        connection.close()


def test_watch_answers_only_requests_to_this_machine(tmp_path):
    """Any Host header was answered (Host: evil.example -> 200 on state.json: a DNS rebinding
    could read the run)."""
    proc = _morpho("watch", str(tmp_path))
    try:
        url = _url(proc)
        port = url.rstrip("/").rsplit(":", 1)[1]
        for path in ("/", "/state.json", "/champion.html"):
            assert _get(url, path, "evil.example") == 403
            assert _get(url, path, f"evil.example:{port}") == 403
        assert _get(url, "/state.json", f"127.0.0.1:{port}") == 200
        assert _get(url, "/state.json", f"localhost:{port}") == 200
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_a_client_leaving_mid_response_is_dropped_silently(tmp_path):
    """A client that disconnected mid-response printed a BrokenPipeError traceback."""
    proc = _morpho("watch", str(tmp_path))
    try:
        url = _url(proc)
        host, port = url.split("//", 1)[1].rstrip("/").rsplit(":", 1)
        for _ in range(20):  # reset at once: the reply is written to a closed connection
            client = socket.create_connection((host, int(port)), timeout=30)
            client.sendall(f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
            client.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            client.close()
        assert urllib.request.urlopen(f"{url}state.json", timeout=30).status == 200  # still up
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    assert "Traceback" not in out and "Error" not in out, out


def test_ctrl_c_stops_watch_with_one_line_and_status_130(tmp_path):
    """Ctrl-C exited 0 (the README says 130)."""
    proc = _morpho("watch", str(tmp_path))
    _url(proc)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 130, (proc.returncode, out)
    assert [line for line in out.splitlines() if line.strip()] == ["interrupted"], out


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
