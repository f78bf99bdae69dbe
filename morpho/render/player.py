"""A self-contained HTML player of one trial: one file, no network, the data inlined as JSON.

The page (template `player.html`) draws on a canvas at the top-left corner of the page through
the transform of `replay.View`:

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

from .._files import atomic_write
from ..engines import ENGINES, check_engine
from ..trial import TrialSettings, record_trial
from . import pictures
from .replay import Replay, View

__all__ = ["REFERENCE_COLOUR", "REFERENCE_ENGINE", "data", "html", "write"]

#: The engine the player draws the reference run of (the registry's engine of role "check").
REFERENCE_ENGINE = check_engine()
REFERENCE_COLOUR = (240, 150, 30)
#: Canvas size [px].
WIDTH, HEIGHT = 960, 480
_PLACEHOLDER = "__MORPHO_DATA__"


def _frames(traj: np.ndarray) -> list[list[float]]:
    """Samples (n, n_masses, 2) flattened to [x0, y0, x1, y1, ...], rounded to 0.1 mm."""
    return np.round(traj.reshape(len(traj), -1), 4).tolist()


def _reference(replay: Replay) -> dict[str, Any]:
    if REFERENCE_ENGINE not in ENGINES:
        return {"available": False, "note": "no reference engine in this morpho", "frames": []}
    try:
        settings = TrialSettings(engine=REFERENCE_ENGINE, trial_time=replay.trial.trial_time)
        trial = record_trial(replay.morphology, replay.params, settings)
    except Exception as e:  # noqa: BLE001 - an optional overlay must not stop the player
        return {"available": False, "note": f"reference engine failed: {e}", "frames": []}
    frames = _frames(trial.recording(finite=True)[1])
    note = "reference engine in orange" + (f" (blew up: {trial.blowup})" if trial.blowup else "")
    return {"available": bool(frames), "note": note, "frames": frames}


def data(replay: Replay, *, reference: bool = True) -> dict[str, Any]:
    """The JSON the page draws from."""
    scene = replay.scene
    times, traj = replay.trial.recording(finite=True)
    view = View.fit(scene, traj, WIDTH, HEIGHT)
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
        "times": np.round(times, 6).tolist(),
        "frames": _frames(traj),
        "radii": scene.radii.tolist(),
        "weights": scene.weights.tolist(),
        "edges": scene.edges.tolist(),
        "n_springs": scene.n_springs,
        "rest": scene.rest_lengths.tolist(),
        "goal": replay.morphology.environment.goal.model_dump(),
        "floor": scene.floor,
        "colours": {
            "mass": pictures.MASS_COLOUR,
            "spring": pictures.SPRING_COLOUR,
            "muscle": pictures.MUSCLE_COLOURS,
            "floor": pictures.FLOOR_COLOUR,
            "reference": REFERENCE_COLOUR,
            "strain_scale": pictures.STRAIN_SCALE,
        },
        "reference": ref,
    }


def html(replay: Replay, *, reference: bool = True) -> str:
    """The player page with the data inlined."""
    template = (resources.files("morpho.render") / "player.html").read_text(encoding="utf-8")
    payload = json.dumps(data(replay, reference=reference), separators=(",", ":"))
    return template.replace(_PLACEHOLDER, script_safe(payload))


def script_safe(payload: str) -> str:
    """JSON text safe inside a <script> element: `<`, `>` and `&` (which only occur inside
    strings) as \\u escapes, so that no name can close the script or open a comment."""
    return payload.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def write(replay: Replay, path: Path, *, reference: bool = True) -> None:
    """Write the player page to `path` (atomically)."""
    atomic_write(Path(path), html(replay, reference=reference))
