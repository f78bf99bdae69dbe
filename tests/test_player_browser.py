"""The HTML player in real headless Chromium: screenshots show the robot where the player's
documented world-to-canvas transform puts it."""

from __future__ import annotations

import base64
import fcntl
import io
import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from morpho.genome import Parameters
from morpho.render import Replay, pictures, player

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")

#: Largest per-channel difference [0-255] between a drawn disc's centre pixel and its fill
#: colour; discs are >= 8 px across, so their centre is never anti-aliased.
COLOUR_TOLERANCE = 30
FRAME = 45  # 1.5 s into the trial (samples every 1/30 s)


@pytest.fixture(scope="module")
def page(tmp_path_factory, quadruped) -> tuple[Path, dict]:
    params = Parameters(
        phase=np.array([0, np.pi, np.pi, 0, 0, np.pi, np.pi, 0]),
        amplitude=np.ones(8),
        k=125.0,
        T=1.0,
        A=0.3,
    )
    replay = Replay.run(quadruped, params, trial_time=2.0)
    path = tmp_path_factory.mktemp("player") / "player.html"
    player.write(replay, path)
    return path, player.data(replay)


def _high(fd: int) -> int:
    """A duplicate of `fd` numbered 10 or above (the original is closed)."""
    high = fcntl.fcntl(fd, fcntl.F_DUPFD, 10)
    os.close(fd)
    return high


class Browser:
    """Headless Chromium driven over the DevTools protocol on a pipe (--remote-debugging-pipe:
    the browser reads JSON messages from fd 3 and writes to fd 4, each ended by a NUL byte)."""

    def __init__(self, profile: Path):
        # Pipes above fd 10, so that the dup2 onto 3 and 4 in the child cannot clobber them.
        to_browser_r, self._w = (_high(fd) for fd in os.pipe())
        self._r, from_browser_w = (_high(fd) for fd in os.pipe())

        def protocol_fds() -> None:  # in the child: the pipe ends become fds 3 and 4
            os.dup2(to_browser_r, 3)
            os.dup2(from_browser_w, 4)

        cmd = [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            "--force-device-scale-factor=1",
            "--hide-scrollbars",
            "--window-size=960,560",
            "--remote-debugging-pipe",
            "about:blank",
        ]
        self.proc = subprocess.Popen(
            cmd,
            pass_fds=(3, 4),
            preexec_fn=protocol_fds,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buf = b""
        self._id = 0

    def call(self, method: str, session: str | None = None, **params):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        while True:
            while b"\0" not in self._buf:
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise RuntimeError("chromium closed the protocol pipe")
                self._buf += chunk
            raw, self._buf = self._buf.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]

    def open(self, url: str) -> str:
        target = self.call("Target.createTarget", url=url)["targetId"]
        return self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]

    def wait_for(self, session: str, expression: str, timeout: float = 30.0, **params):
        """Poll a JavaScript expression until it is truthy; return its value (`params`: more
        of Runtime.evaluate's, e.g. contextId)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = self.call(
                "Runtime.evaluate", session, expression=expression, returnByValue=True, **params
            )["result"].get("value")
            if value:
                return value
            time.sleep(0.05)
        raise TimeoutError(expression)

    def screenshot(self, url: str, ready: str) -> np.ndarray:
        """RGB pixels (H, W, 3) of the page at `url` once the expression `ready` holds."""
        session = self.open(url)
        self.wait_for(session, ready)
        png = self.call("Page.captureScreenshot", session, format="png")["data"]
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(png))).convert("RGB")).astype(int)

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait(timeout=30)
        os.close(self._w)
        os.close(self._r)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    b = Browser(tmp_path_factory.mktemp("chromium-profile"))
    yield b
    b.close()


def shown(frame: int) -> str:
    """JavaScript: the player shows `frame` and is not playing."""
    return (
        f"window.morpho && !window.morpho.state.playing && "
        f"document.body.dataset.frame === '{frame}'"
    )


def expected_centres(data: dict, frame: int) -> np.ndarray:
    """Canvas pixel (column, row) of every mass at `frame`, by the documented transform."""
    v = data["view"]
    xy = np.array(data["frames"][frame]).reshape(-1, 2)
    px = (xy[:, 0] - v["x0"]) * v["scale"]
    py = v["height"] - (xy[:, 1] - v["y0"]) * v["scale"]
    return np.stack([px, py], axis=1)


def is_colour(pixels: np.ndarray, colour) -> np.ndarray:
    return (np.abs(pixels - np.array(colour)) <= COLOUR_TOLERANCE).all(axis=-1)


def assert_robot_at(img: np.ndarray, data: dict, frame: int) -> None:
    centres = expected_centres(data, frame).round().astype(int)
    hits = [is_colour(img[r, c], pictures.MASS_COLOUR) for c, r in centres]
    assert all(hits), f"masses not drawn at {centres[~np.array(hits)]}"


def test_frame_from_url_puts_masses_at_the_transformed_positions(page, browser):
    path, data = page
    start, moved = expected_centres(data, 0), expected_centres(data, FRAME)
    radius_px = min(data["radii"]) * data["view"]["scale"]
    assert radius_px >= 4
    # The trial must move the robot, or the test could not tell frames apart.
    far = np.linalg.norm(start[:, None] - moved[None], axis=-1).min(axis=1) > 2.5 * radius_px
    assert far.any()
    img = browser.screenshot(f"{path.as_uri()}#frame={FRAME}", shown(FRAME))
    assert_robot_at(img, data, FRAME)
    c, r = start[far][0].round().astype(int)
    assert not is_colour(img[r, c], pictures.MASS_COLOUR), "a mass is still drawn at its start"


def test_playing_stops_at_the_requested_frame(page, browser):
    path, data = page
    img = browser.screenshot(f"{path.as_uri()}#play=1&speed=2&until={FRAME}", shown(FRAME))
    assert_robot_at(img, data, FRAME)


def test_reference_toggle(page, browser):
    path, data = page
    ref = data["reference"]
    plain = browser.screenshot(f"{path.as_uri()}#frame={FRAME}", shown(FRAME))
    with_ref = browser.screenshot(f"{path.as_uri()}#frame={FRAME}&reference=1", shown(FRAME))
    assert not is_colour(plain, player.REFERENCE_COLOUR).any()
    if not ref["available"]:
        assert (plain == with_ref).all(), ref["note"]
        pytest.skip(f"reference overlay not available: {ref['note']}")
    assert is_colour(with_ref, player.REFERENCE_COLOUR).sum() > 20


def press(browser: Browser, session: str, key: str, code: str, key_code: int) -> None:
    """A real key press (keyDown + keyUp) through the DevTools input domain."""
    text = key if len(key) == 1 else ""
    for kind in ("keyDown", "keyUp"):
        browser.call(
            "Input.dispatchKeyEvent",
            session,
            type=kind,
            key=key,
            code=code,
            windowsVirtualKeyCode=key_code,
            **({"text": text} if kind == "keyDown" and text else {}),
        )


def test_keyboard_steps_plays_and_changes_speed(page, browser):
    path, _ = page
    session = browser.open(f"{path.as_uri()}#frame=10")
    browser.wait_for(session, shown(10))
    press(browser, session, "ArrowRight", "ArrowRight", 39)
    browser.wait_for(session, shown(11))
    press(browser, session, "ArrowLeft", "ArrowLeft", 37)
    press(browser, session, "ArrowLeft", "ArrowLeft", 37)
    browser.wait_for(session, shown(9))
    press(browser, session, "+", "Equal", 187)
    assert browser.wait_for(session, "window.morpho.state.speed === 2 && 'ok'") == "ok"
    press(browser, session, "-", "Minus", 189)
    press(browser, session, "-", "Minus", 189)
    assert browser.wait_for(session, "window.morpho.state.speed === 0.5 && 'ok'") == "ok"
    press(browser, session, " ", "Space", 32)
    assert browser.wait_for(session, "window.morpho.state.playing && 'ok'") == "ok"
    press(browser, session, " ", "Space", 32)
    assert browser.wait_for(session, "!window.morpho.state.playing && 'ok'") == "ok"


def test_legend_and_metre_scale_are_drawn(page, browser):
    path, data = page
    img = browser.screenshot(f"{path.as_uri()}#frame=0", shown(0))
    width = data["view"]["width"]
    bar = img[13, width - 10 - 120 : width - 10]  # the muscle-colour bar, top right
    lo, hi = (np.array(c) for c in (pictures.MUSCLE_COLOURS[0], pictures.MUSCLE_COLOURS[2]))
    assert np.abs(bar[1] - lo).max() <= COLOUR_TOLERANCE
    assert np.abs(bar[-2] - hi).max() <= COLOUR_TOLERANCE
    metres = next(m for m in (10, 5, 2, 1, 0.5, 0.2, 0.1) if m * data["view"]["scale"] <= width / 4)
    length = round(metres * data["view"]["scale"])
    scale_row = img[48, width - 10 - length + 3 : width - 10 - 3]
    assert (scale_row.max(axis=-1) < 80).all(), "no metre scale under the legend"
