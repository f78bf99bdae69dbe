"""The gait picture of a trial: a footfall diagram over the centre of mass's x(t) and y(t).

The footfall diagram has one row per foot (`behaviour.feet`, labelled with its file id and duty
factor) with a bar wherever the foot touches the floor, by the contact rule of `behaviour`
(gap y - r at most `behaviour.CONTACT_GAP`), so that the bars' share of each row is exactly the
duty factor `behaviour.describe` reports; the body's contacts (any non-foot mass on the floor)
are a grey row under them. Below: the centre of mass's x(t) with the goal's near edge, and its
y(t) with the start height. matplotlib is imported when drawing.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .. import behaviour
from .._files import pyplot, save_figure
from ..morphology import Morphology
from ..scene import build_scene
from ..trial import TrialResult

__all__ = ["gait_figure", "gait_picture", "runs_of"]


def runs_of(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of every run of True in a 1-D bool array, in samples."""
    padded = np.concatenate([[False], np.asarray(flags, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def gait_figure(morphology: Morphology, trial: TrialResult, title: str = "") -> Any:
    """The figure (see the module docstring) of a recorded trial of `morphology`."""
    plt = pyplot()
    scene = build_scene(morphology)
    times, traj = trial.recording(finite=True)
    touching = behaviour.contacts(scene, traj)
    feet = behaviour.feet(scene)
    body = np.setdiff1d(np.arange(scene.n_masses), feet)
    com = np.einsum("m,nmd->nd", scene.weights, traj)
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 1.0
    fig, (ax_f, ax_x, ax_y) = plt.subplots(
        3,
        1,
        figsize=(9, 2.2 + 0.28 * len(feet) + 3.2),
        dpi=110,
        sharex=True,
        gridspec_kw={"height_ratios": [0.6 + 0.28 * len(feet), 1.6, 1.6]},
        layout="constrained",
    )
    rows: list[tuple[str, np.ndarray, str]] = [
        (f"foot {morphology.masses[i].id}", touching[:, i], "black") for i in feet
    ]
    if len(body):
        rows.append(("body", np.asarray(touching[:, body].any(axis=1)), "0.6"))
    for k, (_, flags, colour) in enumerate(rows):
        spans = [(times[a], n * dt) for a, n in runs_of(flags)]
        ax_f.broken_barh(spans, (k - 0.35, 0.7), color=colour)
    ax_f.set_yticks(range(len(rows)), [f"{label} ({flags.mean():.0%})" for label, flags, _ in rows])
    ax_f.set_ylim(len(rows) - 0.5, -0.5)
    ax_f.set_title(
        (title + "\n" if title else "") + "floor contact (share of the time in brackets)",
        fontsize=9,
    )
    ax_x.plot(times, com[:, 0], color="C0")
    goal = morphology.environment.goal
    near = goal.x_min if goal.x_min >= com[0, 0] else goal.x_max
    ax_x.axhline(near, color="C2", ls="--", lw=1, label="goal's near edge")
    ax_x.set_ylabel("COM x [m]")
    ax_x.legend(loc="upper left", fontsize=7)
    ax_y.plot(times, com[:, 1], color="C1")
    ax_y.axhline(com[0, 1], color="0.5", ls=":", lw=1, label="start height")
    ax_y.set_ylabel("COM y [m]")
    ax_y.set_xlabel("t [s]")
    ax_y.legend(loc="upper left", fontsize=7)
    for ax in (ax_f, ax_x, ax_y):
        ax.grid(alpha=0.3, axis="x")
    return fig


def gait_picture(morphology: Morphology, trial: TrialResult, path: Path, title: str = "") -> Path:
    """`gait_figure` saved as a PNG."""
    return save_figure(gait_figure(morphology, trial, title), path)
