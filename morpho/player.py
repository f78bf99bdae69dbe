"""A self-contained HTML player of one trial: one file, no network, the data inlined as JSON.

The page (template `player.html`) draws on a canvas at the top-left corner of the page through
the transform of `animate.View`:

    px = (x - view.x0) * view.scale,   py = view.height - (y - view.y0) * view.scale

with play/pause, a scrub bar, a speed menu and a toggle for the trajectory of the reference
engine (engine name "reference"), drawn flat in `REFERENCE_COLOUR` behind the Box2D body. When
morpho has no reference engine, or it fails on this trial, the toggle is disabled with a note.

URL fragment (or query) parameters: `frame=K` or `t=SECONDS` (shown sample), `play=1`,
`until=K` (stop playing at frame K), `speed=S`, `reference=1`.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from . import draw
from .animate import Replay, View
from .engines import ENGINES
from .report import atomic_write

__all__ = ["REFERENCE_COLOUR", "REFERENCE_ENGINE", "data", "html", "write"]

REFERENCE_ENGINE = "reference"
REFERENCE_COLOUR = (240, 150, 30)
#: Canvas size [px].
WIDTH, HEIGHT = 960, 480
_PLACEHOLDER = "__MORPHO_DATA__"


def _frames(traj: np.ndarray) -> list[list[float]]:
    """Finite samples flattened to [x0, y0, x1, y1, ...], rounded to 0.1 mm."""
    ok = np.isfinite(traj).all(axis=(1, 2))
    n = int(np.argmin(ok)) if not ok.all() else len(ok)
    return np.round(traj[:n].reshape(n, -1), 4).tolist()


def _reference(replay: Replay) -> dict[str, Any]:
    if REFERENCE_ENGINE not in ENGINES:
        return {"available": False, "note": "no reference engine in this morpho", "frames": []}
    try:
        trial = draw.record_trial(
            replay.morphology, replay.params, replay.trial.trial_time, engine=REFERENCE_ENGINE
        )
    except Exception as e:  # noqa: BLE001 - an optional overlay must not stop the player
        return {"available": False, "note": f"reference engine failed: {e}", "frames": []}
    frames = _frames(trial.trajectory)
    note = "reference engine in orange" + (f" (blew up: {trial.blowup})" if trial.blowup else "")
    return {"available": bool(frames), "note": note, "frames": frames}


def data(replay: Replay, *, reference: bool = True) -> dict[str, Any]:
    """The JSON the page draws from."""
    scene = replay.scene
    frames = _frames(replay.trial.trajectory)
    view = View.fit(scene, replay.trial.trajectory[: len(frames)], WIDTH, HEIGHT)
    ref = (
        _reference(replay)
        if reference
        else {"available": False, "note": "reference trajectory not included", "frames": []}
    )
    return {
        "title": replay.title,
        "caption": replay.caption(),
        "terms": replay.terms,
        "fitness": replay.fitness,
        "view": view.as_dict(),
        "times": np.round(replay.trial.times[: len(frames)], 6).tolist(),
        "frames": frames,
        "radii": scene.radii.tolist(),
        "weights": (scene.masses / scene.masses.sum()).tolist(),
        "edges": scene.edges.tolist(),
        "n_springs": scene.n_springs,
        "rest": scene.rest_lengths.tolist(),
        "goal": replay.morphology.environment.goal.model_dump(),
        "floor": scene.floor,
        "colours": {
            "mass": draw.MASS_COLOUR,
            "spring": draw.SPRING_COLOUR,
            "muscle": draw.MUSCLE_COLOURS,
            "floor": draw.FLOOR_COLOUR,
            "reference": REFERENCE_COLOUR,
            "strain_scale": draw.STRAIN_SCALE,
        },
        "reference": ref,
    }


def html(replay: Replay, *, reference: bool = True) -> str:
    """The player page with the data inlined."""
    template = (resources.files("morpho") / "player.html").read_text(encoding="utf-8")
    payload = json.dumps(data(replay, reference=reference), separators=(",", ":"))
    return template.replace(_PLACEHOLDER, payload.replace("</", "<\\/"))


def write(replay: Replay, path: Path, *, reference: bool = True) -> None:
    """Write the player page to `path` (atomically)."""
    atomic_write(Path(path), html(replay, reference=reference))
