"""A live view of a run folder: a local web page that follows a running `morpho evolve`.

`serve(run_dir)` starts a standard-library HTTP server on 127.0.0.1 (a free port unless one is
given) and a thread that watches the run folder's checkpoint.json, which `morpho evolve`
rewrites atomically after every generation. The page (template `watch.html`) polls
`/state.json` about once a second and draws:

- the best and mean (± std) fitness per generation;
- the current champion playing, in the HTML player of `render.player` (`/champion.html`): one
  trial with the run's trial settings, simulated when a page first asks for that champion (no
  page open, no trial);
- the behaviour classes of the champions, as the run recorded them (history.csv's and the
  checkpoint's `best_class`, `behaviour.classify` run by evolve): how many generations each
  class led, and the champion's class per generation. Nothing else is simulated: the view
  costs the run's machine no trial per generation.

Only files are read: the view never talks to the evolving process, may start before it (the
page waits for the first checkpoint) and outlives it. A checkpoint that cannot be read is shown
as a message and retried.

Only requests addressed to this machine are answered (`Host` 127.0.0.1, localhost or [::1],
with any port; 403 otherwise), so a page of another site that a DNS rebinding points at
127.0.0.1 cannot read a run. A client that goes away mid-response is dropped silently.
"""

from __future__ import annotations

import json
import re
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .. import behaviour
from ..checkpoint import CHECKPOINT, read_checkpoint
from ..errors import MorphoError, OptionError
from ..genome import GenomeLayout
from ..render import Replay, player
from ..runfolder import check_kind

__all__ = ["POLL_INTERVAL", "RunView", "WatchServer", "local_host", "serve", "watch_run"]

#: How often the run folder is checked [s].
POLL_INTERVAL = 0.5
#: Host headers answered: this machine's names, with an optional port.
_LOCAL_HOST = re.compile(r"(127\.0\.0\.1|localhost|\[::1\])(:[0-9]{1,5})?")


def local_host(host: str | None) -> bool:
    """Whether a request's Host header names this machine (127.0.0.1, localhost, [::1], any
    port); a missing header is not."""
    return host is not None and _LOCAL_HOST.fullmatch(host.strip().lower()) is not None


def class_counts(best_classes: list[str]) -> dict[str, int]:
    """How many generations each behaviour class led (the champion's class per generation),
    in `behaviour.CLASS_COLOURS`' order; "" (not recorded) is left out."""
    return {c: best_classes.count(c) for c in behaviour.CLASS_COLOURS if c in best_classes}


@dataclass
class RunView:
    """What the page shows of one run folder; `refresh` brings it up to date."""

    run_dir: Path
    state: dict[str, Any] = field(default_factory=dict)
    _stamp: tuple[int, int] | None = None
    _champion_key: str = ""
    _champion_page: Callable[[], str] | None = None  # builds the champion's player page
    _champion_html: str = ""
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _page_lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self.state = {
            "status": "waiting",
            "message": "waiting for the first generation",
            "class_colours": behaviour.CLASS_COLOURS,
        }

    def publish(self, **changes: Any) -> None:
        with self._lock:
            self.state = {**self.state, **changes}

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return dict(self.state)

    def champion_html(self) -> str:
        """The player page of the current champion ("" before the first, or if it cannot be
        simulated: the page then shows why), simulated on the first request for that champion
        and kept."""
        with self._page_lock:
            build, self._champion_page = self._champion_page, None
            if build is not None:
                try:
                    self._champion_html = build()
                except Exception as e:  # noqa: BLE001 - the view must outlive a bad champion
                    self._champion_html = ""
                    self.publish(status="error", message=f"champion: {type(e).__name__}: {e}")
            return self._champion_html

    def refresh(self) -> bool:
        """Re-read the checkpoint if it changed; return whether the view changed."""
        path = self.run_dir / CHECKPOINT
        try:
            st = path.stat()
        except OSError:
            return False
        stamp = (st.st_mtime_ns, st.st_size)
        if stamp == self._stamp:
            return False
        self._stamp = stamp
        try:
            state, morphology, settings = read_checkpoint(self.run_dir)
        except MorphoError as e:
            self.publish(status="error", message=f"{path}: {e}")
            return True
        history = [
            {
                "generation": r.generation,
                "best": r.best,
                "mean": r.mean,
                "std": r.std,
                "best_class": r.best_class,
            }
            for r in state.history
        ]
        done = len(history)
        complete = done >= settings.generations
        self.publish(
            status="complete" if complete else "running",
            message=f"generation {done} of {settings.generations}"
            + (" (complete)" if complete else ""),
            name=morphology.name,
            generations_done=done,
            generations=settings.generations,
            history=history,
            best=state.best.fitness,
            best_generation=state.best_generation,
            fitness_terms=list(morphology.environment.fitness),
        )
        key = json.dumps(np.asarray(state.best_genome).tolist())
        if key != self._champion_key:
            params = GenomeLayout.of(morphology).decode(state.best_genome)
            title = f"{morphology.name}: champion of generation {state.best_generation}"
            scoring = replace(settings.trial, record=False)

            def page() -> str:
                replay = Replay.run(morphology, params, scoring=scoring, title=title)
                return player.html(replay, reference=False)

            with self._page_lock:
                self._champion_page = page
            self._champion_key = key
            self.publish(champion=state.best_generation, champion_version=done)
        self.publish(
            classes=class_counts([r.best_class for r in state.history]),
            classes_generation=state.history[-1].generation,
        )
        return True


class WatchServer(ThreadingHTTPServer):
    """The HTTP server of one `RunView` (daemon threads: Ctrl-C stops it at once)."""

    daemon_threads = True

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A client that went away (a closed tab, a dropped connection) is not an error."""
        import sys

        if isinstance(sys.exc_info()[1], ConnectionError):
            return
        super().handle_error(request, client_address)

    def __init__(self, view: RunView, port: int = 0):
        self.view = view
        self.page = (resources.files("morpho.apps") / "watch.html").read_text(encoding="utf-8")
        self.stopped = threading.Event()
        super().__init__(("127.0.0.1", port), _Handler)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}/"

    def follow(self) -> None:
        """Refresh the view until `stopped` is set (run in a thread)."""
        while not self.stopped.is_set():
            try:
                self.view.refresh()
            except Exception as e:  # noqa: BLE001 - the view must outlive a bad generation
                self.view.publish(status="error", message=f"{type(e).__name__}: {e}")
            self.stopped.wait(POLL_INTERVAL)


class _Handler(BaseHTTPRequestHandler):
    server: WatchServer

    def do_GET(self) -> None:  # noqa: N802 - the http.server name
        if not local_host(self.headers.get("Host")):
            self.send_error(403, "only requests to 127.0.0.1 or localhost are answered")
            return
        route = self.path.split("?", 1)[0].split("#", 1)[0]
        view = self.server.view
        if route == "/":
            self._send(self.server.page, "text/html")
        elif route == "/state.json":
            self._send(json.dumps(view.snapshot()), "application/json")
        elif route == "/champion.html" and (champion := view.champion_html()):
            self._send(champion, "text/html")
        else:
            self.send_error(404)

    def _send(self, text: str, kind: str) -> None:
        body = text.encode()
        try:
            self.send_response(200)
            self.send_header("Content-Type", f"{kind}; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)
        except ConnectionError:  # the client went away mid-response (BrokenPipe, reset)
            self.close_connection = True

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base's name
        pass  # no line per request on the terminal


def serve(run_dir: Path, port: int = 0) -> WatchServer:
    """A server for `run_dir` bound to 127.0.0.1:`port` (0: a free port), its follower thread
    started; call `serve_forever()` on it, `shutdown()` and `stopped.set()` to end."""
    server = WatchServer(RunView(Path(run_dir)), port)
    threading.Thread(target=server.follow, daemon=True, name="morpho-watch").start()
    return server


def watch_run(run_dir: Path, port: int = 0) -> WatchServer:
    """`serve` for `morpho watch`: `run_dir` a folder (or not yet made) and not a run folder of
    another kind, `port` one to listen on; OptionError/RunFolderError, one line, otherwise."""
    if run_dir.exists() and not run_dir.is_dir():
        raise OptionError(f"{run_dir}: is not a folder (give the run folder, e.g. runs/try)")
    if run_dir.is_dir():
        check_kind(run_dir, "evolve", "morpho watch")
    try:
        return serve(run_dir, port)
    except OSError as e:
        raise OptionError(f"--port {port}: cannot listen on 127.0.0.1 ({e.strerror})") from None
