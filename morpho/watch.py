"""A live view of a run folder: a local web page that follows a running `morpho evolve`.

`serve(run_dir)` starts a standard-library HTTP server on 127.0.0.1 (a free port unless one is
given) and a thread that watches the run folder's checkpoint.json, which `morpho evolve`
rewrites atomically after every generation. The page (template `watch.html`) polls
`/state.json` about once a second and draws:

- the best and mean (± std) fitness per generation;
- the current champion playing, in the HTML player of `render.player` (`/champion.html`), re-
  simulated with the run's trial settings whenever the champion changes;
- the behaviour classes (`behaviour.classify`) of the last evaluated population (at most
  `CLASSIFIED` individuals, evenly spread over the fitness ranking, each a recorded trial with
  the run's settings), and the champion's class per generation.

Only files are read: the view never talks to the evolving process, may start before it (the
page waits for the first checkpoint) and outlives it. A checkpoint that cannot be read is shown
as a message and retried.
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field, replace
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from . import behaviour
from .checkpoint import CHECKPOINT, read_checkpoint
from .errors import MorphoError
from .evolution import EvolutionSettings
from .genome import GenomeLayout
from .morphology import Morphology
from .render import Replay, player
from .trial import record_trial

__all__ = ["CLASSIFIED", "POLL_INTERVAL", "RunView", "WatchServer", "serve"]

#: Most individuals of a population whose behaviour is classified (each costs a trial).
CLASSIFIED = 32
#: How often the run folder is checked [s].
POLL_INTERVAL = 0.5


def classified_sample(fitness: np.ndarray, at_most: int = CLASSIFIED) -> np.ndarray:
    """Indices of at most `at_most` individuals evenly spread over the fitness ranking (best
    first; all of them for a population that small)."""
    order = np.argsort(-np.asarray(fitness), kind="stable")
    if len(order) <= at_most:
        return order
    return order[np.unique(np.linspace(0, len(order) - 1, at_most).round().astype(int))]


def population_classes(
    morphology: Morphology, settings: EvolutionSettings, genomes: np.ndarray
) -> list[str]:
    """Behaviour class of each genome, from a trial recorded with the run's trial settings
    ("blowup" when it blew up at once)."""
    layout = GenomeLayout.of(morphology)
    out = []
    for genome in genomes:
        trial = record_trial(morphology, layout.decode(genome), settings.trial)
        try:
            out.append(behaviour.classify(behaviour.describe(morphology, trial)))
        except ValueError:
            out.append("blowup")
    return out


@dataclass
class RunView:
    """What the page shows of one run folder; `refresh` brings it up to date."""

    run_dir: Path
    state: dict[str, Any] = field(default_factory=dict)
    champion_html: str = ""
    _stamp: tuple[int, int] | None = None
    _champion_key: str = ""
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self.state = {"status": "waiting", "message": "waiting for the first generation"}

    def publish(self, **changes: Any) -> None:
        with self._lock:
            self.state = {**self.state, **changes}

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return dict(self.state)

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
            replay = Replay.run(
                morphology,
                params,
                scoring=replace(settings.trial, record=False),
                title=f"{morphology.name}: champion of generation {state.best_generation}",
            )
            self.champion_html = player.html(replay, reference=False)
            self._champion_key = key
            self.publish(champion=state.best_generation, champion_version=done)
        # The population the checkpoint's fitness belongs to is the last one evaluated.
        sample = classified_sample(state.fitness)
        classes = population_classes(morphology, settings, state.evaluated[sample])
        counts = {c: classes.count(c) for c in (*behaviour.CLASSES, "blowup") if c in classes}
        self.publish(
            classes=counts,
            classes_generation=state.history[-1].generation,
            classified=len(sample),
            population=len(state.fitness),
        )
        return True


class WatchServer(ThreadingHTTPServer):
    """The HTTP server of one `RunView` (daemon threads: Ctrl-C stops it at once)."""

    daemon_threads = True

    def __init__(self, view: RunView, port: int = 0):
        self.view = view
        self.page = (resources.files("morpho") / "watch.html").read_text(encoding="utf-8")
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
        route = self.path.split("?", 1)[0].split("#", 1)[0]
        view = self.server.view
        if route == "/":
            self._send(self.server.page, "text/html")
        elif route == "/state.json":
            self._send(json.dumps(view.snapshot()), "application/json")
        elif route == "/champion.html" and view.champion_html:
            self._send(view.champion_html, "text/html")
        else:
            self.send_error(404)

    def _send(self, text: str, kind: str) -> None:
        body = text.encode()
        self.send_response(200)
        self.send_header("Content-Type", f"{kind}; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base's name
        pass  # no line per request on the terminal


def serve(run_dir: Path, port: int = 0) -> WatchServer:
    """A server for `run_dir` bound to 127.0.0.1:`port` (0: a free port), its follower thread
    started; call `serve_forever()` on it, `shutdown()` and `stopped.set()` to end."""
    server = WatchServer(RunView(Path(run_dir)), port)
    threading.Thread(target=server.follow, daemon=True, name="morpho-watch").start()
    return server
