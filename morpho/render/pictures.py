"""Static pictures: a morphology drawing (`morpho show`) and a film strip of a trial.

Conventions shared with the animations (`video`) and the HTML player (`player`):
- world coordinates in metres, y up, the floor is y = 0;
- springs are thin dark-grey lines, muscles thick lines coloured by their strain
  l / L0 - 1 (current length over the muscle's rest length L0): blue = contracted,
  grey = at rest, red = stretched, saturating at +-`STRAIN_SCALE`;
- masses are discs of their contact radius (fixed masses ringed in black), the centre of mass
  a black cross.

matplotlib is imported inside the functions, never at `import morpho`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._files import pyplot, save_figure
from ..genome import Parameters
from ..morphology import Morphology
from ..scene import Scene, build_scene
from ..trial import TrialResult, TrialSettings, record_trial

__all__ = [
    "MASS_COLOUR",
    "MUSCLE_COLOURS",
    "SPRING_COLOUR",
    "STRAIN_SCALE",
    "drawing_unit",
    "film_strip",
    "genome_figure",
    "morphology_figure",
    "muscle_colours",
    "muscle_strain",
    "show",
    "show_genome",
    "strip_times",
]

#: Strain |l / L0 - 1| at which a muscle's colour saturates.
STRAIN_SCALE = 0.3
MASS_COLOUR = (31, 90, 200)
SPRING_COLOUR = (90, 90, 90)
#: Muscle colour at strain -STRAIN_SCALE, 0, +STRAIN_SCALE (linear in between).
MUSCLE_COLOURS = ((40, 110, 255), (170, 170, 170), (230, 40, 40))
GOAL_COLOUR = (120, 200, 120)
FLOOR_COLOUR = (120, 90, 60)


def muscle_strain(scene: Scene, positions: np.ndarray) -> np.ndarray:
    """Strain l / L0 - 1 of every muscle, shape (n_muscles,), for positions (n_masses, 2)."""
    e = scene.edges[scene.n_springs :]
    length = np.linalg.norm(positions[e[:, 1]] - positions[e[:, 0]], axis=1)
    return length / scene.rest_lengths[scene.n_springs :] - 1.0


def muscle_colours(strain: np.ndarray) -> np.ndarray:
    """RGB colours (n, 3) in 0-255 for muscle strains (see `MUSCLE_COLOURS`)."""
    s = np.clip(np.asarray(strain, dtype=float) / STRAIN_SCALE, -1.0, 1.0)[:, None]
    lo, mid, hi = (np.array(c, dtype=float) for c in MUSCLE_COLOURS)
    return np.where(s < 0, mid + (mid - lo) * s, mid + (hi - mid) * s)


def _rgb(c: tuple[int, int, int] | np.ndarray) -> tuple[float, float, float]:
    r, g, b = (float(v) / 255.0 for v in c)
    return r, g, b


#: Largest coordinate [m] drawn in metres; beyond it a picture's axes count in a power of ten
#: of metres (`drawing_unit`), so that limits, spans and ticks stay finite near DBL_MAX.
LARGEST_METRES = 1e100
#: Largest ratio of a panel's x and y spans drawn to scale (equal aspect); beyond it the panel
#: is stretched and its title says so.
MAX_ASPECT = 1e3


def drawing_unit(*coordinates: float) -> float:
    """Metres per drawing unit: 1, or for coordinates beyond `LARGEST_METRES` the power of ten
    of the largest, so that every drawn coordinate is at most 10 and a difference of two is
    finite."""
    big = max(abs(float(v)) for v in coordinates)
    return 1.0 if big <= LARGEST_METRES else 10.0 ** np.floor(np.log10(big))


def _unit_label(axis: str, unit: float) -> str:
    return f"{axis} [m]" if unit == 1 else f"{axis} [{unit:.0e} m]"


def _set_view(ax, x: tuple[float, float], y: tuple[float, float]) -> bool:
    """Limits in drawing units; equal aspect unless the spans' ratio exceeds `MAX_ASPECT`
    (returns whether the panel is to scale)."""
    ax.set_xlim(*x)
    ax.set_ylim(*y)
    ratio = (x[1] - x[0]) / (y[1] - y[0])
    to_scale = 1 / MAX_ASPECT <= ratio <= MAX_ASPECT
    ax.set_aspect("equal" if to_scale else "auto")
    return to_scale


def _draw_floor_goal(
    ax, scene: Scene, x_lo: float, x_hi: float, y_lo: float, y_hi: float, unit: float = 1.0
):
    """The goal band and the floor within x_lo..x_hi, y_lo.. [m], drawn in `unit`s."""
    g = scene.goal
    if g.x_max > x_lo and g.x_min < x_hi:
        ax.axvspan(
            max(g.x_min, x_lo) / unit,
            min(g.x_max, x_hi) / unit,
            color=_rgb(GOAL_COLOUR),
            alpha=0.25,
            lw=0,
        )
    if scene.floor and y_lo < 0:
        ax.axhspan(y_lo / unit, 0, color=_rgb(FLOOR_COLOUR), alpha=0.25, lw=0)
        ax.axhline(0, color=_rgb(FLOOR_COLOUR), lw=1.5)


def _draw_body(
    ax, scene: Scene, pos: np.ndarray, *, labels: bool = False, lw: float = 1.0, unit: float = 1.0
):
    """Springs, muscles (coloured by strain), masses and the COM at `pos` [m], drawn in
    `unit`s; the segments drawn (n_edges, 2, 2) in those units."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    colours = [_rgb(c) for c in muscle_colours(muscle_strain(scene, pos))]
    com = scene.weights @ (pos / unit)
    pos = pos / unit
    e = scene.edges
    segs = np.stack([pos[e[:, 0]], pos[e[:, 1]]], axis=1)
    ns = scene.n_springs
    ax.add_collection(LineCollection(list(segs[:ns]), colors=[_rgb(SPRING_COLOUR)], linewidths=lw))
    ax.add_collection(LineCollection(list(segs[ns:]), colors=colours, linewidths=3 * lw, zorder=2))
    for (x, y), r, fixed in zip(pos, scene.radii / unit, scene.fixed, strict=True):
        ax.add_patch(
            Circle(
                (x, y),
                r,
                fc=_rgb(MASS_COLOUR),
                ec="black" if fixed else "none",
                lw=2 * lw,
                zorder=3,
            )
        )
    ax.plot(*com, marker="x", color="black", ms=6 * lw, mew=1.5 * lw, zorder=4)
    return segs


def show(morphology: Morphology, path: Path, params: Parameters | None = None) -> None:
    """Draw a morphology to a PNG (`morphology_figure`)."""
    save_figure(morphology_figure(morphology, params), path)


def morphology_figure(morphology: Morphology, params: Parameters | None = None) -> Any:
    """The whole field with the goal, and a close-up of the robot with masses numbered by their
    file ids and muscles by their index (phi_i, R_i). A field or robot beyond `LARGEST_METRES`
    is drawn in a power of ten of metres (`drawing_unit`), said on its axes."""
    plt = pyplot()
    from matplotlib.lines import Line2D

    scene = build_scene(morphology, params)
    pos = scene.positions
    env = morphology.environment
    fig, (ax_f, ax_r) = plt.subplots(
        1, 2, figsize=(11, 5), dpi=110, gridspec_kw={"width_ratios": [1, 1.3]}
    )
    f = env.field
    unit = drawing_unit(f.x_min, f.x_max, f.y_min, f.y_max)
    for box, style in (
        (f, {"fill": False, "ec": "black", "lw": 1, "ls": "--"}),
        (env.goal, {"color": _rgb(GOAL_COLOUR), "alpha": 0.35, "lw": 0}),
    ):
        x0, y0 = box.x_min / unit, box.y_min / unit
        corner, size = (x0, y0), (box.x_max / unit - x0, box.y_max / unit - y0)
        ax_f.add_patch(plt.Rectangle(corner, *size, **style))
    if scene.floor:
        ax_f.axhline(0, color=_rgb(FLOOR_COLOUR), lw=1.5)
    _draw_body(ax_f, scene, pos, lw=0.5, unit=unit)
    margin = 0.3 / unit
    to_scale = _set_view(
        ax_f,
        (f.x_min / unit - margin, f.x_max / unit + margin),
        (f.y_min / unit - margin, f.y_max / unit + margin),
    )
    ax_f.set_title("field (dashed) and goal (green)" + ("" if to_scale else ", not to scale"))
    ax_f.set_xlabel(_unit_label("x", unit))
    ax_f.set_ylabel(_unit_label("y", unit))

    segs, unit = _draw_robot(ax_r, scene, pos, 0.15)
    for mass, (x, y), r in zip(morphology.masses, pos / unit, scene.radii / unit, strict=True):
        ax_r.annotate(
            str(mass.id),
            (x, y),
            xytext=(x + 1.1 * r, y + 1.1 * r),
            fontsize=11,
            weight="bold",
            color="black",
            zorder=5,
        )
    ax_r.grid(alpha=0.2)
    ax_r.set_title(
        f"{morphology.name}: {len(morphology.masses)} masses, {len(morphology.springs)} springs, "
        f"{len(morphology.muscles)} muscles",
        parse_math=False,  # a name is plain text, never TeX
    )
    ax_r.legend(
        handles=[
            Line2D([], [], color=_rgb(SPRING_COLOUR), lw=1.5, label="spring"),
            Line2D([], [], color=_rgb(MUSCLE_COLOURS[1]), lw=4.5, label="muscle mi"),
            Line2D([], [], color=_rgb(MASS_COLOUR), marker="o", ls="", label="mass (file id)"),
            Line2D([], [], color="black", marker="x", ls="", label="centre of mass"),
        ],
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12),
        ncol=4,
        fontsize=8,
    )
    fig.tight_layout()
    muscles = segs[scene.n_springs :]
    _label_muscles(ax_r, muscles, [f"m{i + 1}" for i in range(len(muscles))], 8)
    return fig


def _draw_robot(ax: Any, scene: Scene, pos: np.ndarray, pad: float) -> tuple[list[Any], float]:
    """The robot at positions `pos` (shape (n_masses, 2), [m]) on `ax` with the floor and goal,
    framed with `pad` of its size (and a mass's radius) around it, the x axis labelled; (its
    drawn segments, springs then muscles; the drawing unit [m])."""
    unit = drawing_unit(*pos.ravel(), scene.radii.max())
    lo, hi = pos.min(axis=0) / unit, pos.max(axis=0) / unit
    margin = pad * max(hi - lo) + scene.radii.max() / unit
    y_lo = min(lo[1] - margin, -0.1 / unit) if scene.floor else lo[1] - margin
    x_lo, x_hi = lo[0] - margin, hi[0] + margin
    _draw_floor_goal(ax, scene, x_lo * unit, x_hi * unit, y_lo * unit, np.inf, unit)
    segs = _draw_body(ax, scene, pos, lw=1.5, unit=unit)
    _set_view(ax, (x_lo, x_hi), (y_lo, hi[1] + margin))
    ax.set_xlabel(_unit_label("x", unit))
    return segs, unit


def strip_times(trial: TrialResult, frames: int) -> np.ndarray:
    """Indices of `frames` samples evenly spread over the recorded trial, first and last
    included."""
    n = len(trial.recording()[0])
    return np.unique(np.linspace(0, n - 1, min(frames, n)).round().astype(int))


@dataclass(frozen=True)
class _Window:
    width: float  # [m]
    y_lo: float
    y_hi: float


def _strip_window(scene: Scene, traj: np.ndarray) -> _Window:
    span = traj.max(axis=1) - traj.min(axis=1)  # (n, 2) body extent per sample
    r = scene.radii.max()
    width = float(span[:, 0].max()) + 4 * r + 0.3
    y_lo = -0.1 if scene.floor else float(traj[..., 1].min()) - 2 * r
    y_hi = float(traj[..., 1].max()) + 2 * r + 0.1
    return _Window(width, y_lo, y_hi)


def film_strip(
    morphology: Morphology,
    params: Parameters | None,
    path: Path,
    *,
    frames: int = 8,
    trial: TrialResult | None = None,
    trial_time: float | None = None,
    title: str | None = None,
) -> TrialResult:
    """Write a film-strip PNG: `frames` stroboscopic snapshots of one trial side by side, each
    panel centred on the centre of mass, all at the same scale, labelled with time and x.

    Runs the trial (recorded) unless `trial` is given; returns the trial drawn.
    """
    if trial is None:
        trial = record_trial(morphology, params, TrialSettings(trial_time=trial_time))
    times, traj = trial.recording()
    plt = pyplot()
    scene = build_scene(morphology, params)
    keep = np.isfinite(traj).all(axis=(1, 2))
    idx = [i for i in strip_times(trial, frames) if keep[i]]
    w = _strip_window(scene, traj[keep])
    height = w.y_hi - w.y_lo
    panel_w = 1.9
    fig, axes = plt.subplots(
        1,
        len(idx),
        figsize=(panel_w * len(idx), max(1.2, panel_w * height / w.width) + 0.7),
        dpi=110,
        sharey=True,
        squeeze=False,
    )
    weights = scene.weights
    for ax, i in zip(axes[0], idx, strict=True):
        pos = traj[i]
        cx = float(weights @ pos[:, 0])
        x_lo, x_hi = cx - w.width / 2, cx + w.width / 2
        _draw_floor_goal(ax, scene, x_lo, x_hi, w.y_lo, w.y_hi)
        past = weights @ traj[: i + 1]
        ax.plot(past[:, 0], past[:, 1], color="black", lw=0.6, alpha=0.5)
        _draw_body(ax, scene, pos)
        ax.set_xlim(x_lo, x_hi)
        ax.set_ylim(w.y_lo, w.y_hi)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_title(f"t={times[i]:.1f} s\nx={cx:.2f} m", fontsize=8)
    axes[0][0].set_ylabel("y [m]")
    _scale_bar(axes[0][0], w.width)
    fig.legend(
        handles=_legend_handles(),
        loc="lower center",
        ncol=5,
        fontsize=7,
        frameon=False,
        bbox_to_anchor=(0.5, 0.0),
    )
    if title:
        fig.suptitle(title, fontsize=9, parse_math=False)  # a name is plain text, never TeX
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    save_figure(fig, path)
    return trial


def _legend_handles() -> list:
    """Legend entries of the drawing conventions: springs, the muscle colours, the COM."""
    from matplotlib.lines import Line2D

    lo, mid, hi = (_rgb(c) for c in MUSCLE_COLOURS)
    return [
        Line2D([], [], color=_rgb(SPRING_COLOUR), lw=1, label="spring"),
        Line2D([], [], color=lo, lw=3, label=f"muscle shorter ({-STRAIN_SCALE:.0%})"),
        Line2D([], [], color=mid, lw=3, label="at rest"),
        Line2D([], [], color=hi, lw=3, label=f"longer (+{STRAIN_SCALE:.0%})"),
        Line2D([], [], color="black", marker="x", ls="", label="centre of mass"),
    ]


def _scale_bar(ax, window_width: float) -> None:
    """A metre scale in the lower left of `ax` (the longest round length within a third of the
    panel's `window_width` [m])."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    metres = next((m for m in (2.0, 1.0, 0.5, 0.2, 0.1) if m <= window_width / 3), 0.05)
    ax.add_artist(
        AnchoredSizeBar(
            ax.transData,
            metres,
            f"{metres:g} m",
            "upper left",
            frameon=False,
            size_vertical=0,
            fontproperties={"size": 7},
        )
    )


#: Offsets [points] tried, in order, for a label that overlaps one already placed: rings
#: around its anchor, nearest first (with a leader line back to the anchor).
_RINGS = tuple(
    (r * np.cos(a), r * np.sin(a))
    for r in (14, 24, 36, 50, 66, 84)
    for a in np.linspace(np.pi / 2, np.pi / 2 + 2 * np.pi, 12, endpoint=False)
)


def _place_labels(
    ax,
    candidates: list[list[tuple[float, float]]],
    labels: list[str],
    on_anchor: bool = True,
    **style: Any,
) -> None:
    """Write each label at the first of its candidate anchors (data coordinates; unless not
    `on_anchor`), or failing that at the first ring offset from its first anchor, whose box
    overlaps no label placed before and stays inside the figure; the least overlapping choice
    if none is free. Call after the figure's layout is final: boxes are measured in display
    coordinates."""
    renderer = ax.figure.canvas.get_renderer()
    frame = ax.figure.bbox
    placed: list = []
    for anchors, label in zip(candidates, labels, strict=True):
        options = [(xy, (0.0, 0.0)) for xy in anchors] if on_anchor else []
        options += [(anchors[0], o) for o in _RINGS]
        best = None
        for xy, offset in options:
            text = ax.annotate(
                label, xy, xytext=offset, textcoords="offset points", ha="center",
                va="center", zorder=5, **style,
            )  # fmt: skip
            box = text.get_window_extent(renderer).padded(2)
            inside = frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0
            inside = inside and box.y1 <= frame.y1
            cost = sum(_overlap(box, other) for other in placed) + (0 if inside else 1e9)
            if best is None or cost < best[0]:
                if best is not None:
                    best[1].remove()
                best = (cost, text, box, offset)
            else:
                text.remove()
            if cost == 0:
                break
        assert best is not None
        _, text, box, offset = best
        if offset != (0.0, 0.0):  # moved off its muscle or point: a leader line back
            ax.annotate(
                "", text.xy, xytext=offset, textcoords="offset points", zorder=4,
                arrowprops={"arrowstyle": "-", "color": style.get("color", "black"), "lw": 0.6},
            )  # fmt: skip
        placed.append(box)


def _overlap(a, b) -> float:
    """Area [display px^2] shared by two boxes."""
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return max(w, 0.0) * max(h, 0.0)


def _label_muscles(ax, muscle_segments, labels: list[str], fontsize: int) -> None:
    """Write each muscle's label on it (a third of the way from its end a, else halfway, two
    thirds, ...), in a white box above the drawing, so that no two labels overlap."""
    ts = (1 / 3, 1 / 2, 2 / 3, 1 / 4, 3 / 4)
    candidates = [[tuple(seg[0] + (seg[1] - seg[0]) * t) for t in ts] for seg in muscle_segments]
    _place_labels(
        ax,
        candidates,
        labels,
        fontsize=fontsize,
        color="darkred",
        bbox={"fc": "white", "ec": "none", "alpha": 0.8, "pad": 0.5},
    )


def show_genome(morphology: Morphology, params: Parameters, path: Path) -> None:
    """Draw a genome on its robot to a PNG (`genome_figure`)."""
    save_figure(genome_figure(morphology, params), path)


def genome_figure(morphology: Morphology, params: Parameters) -> Any:
    """A genome on its robot: the robot with each muscle mi labelled with its
    phase phi_i [rad] and relative amplitude R_i, and a polar chart of the muscles at angle
    phi_i and radius R_i (muscles at one point share one label); k, T and A in the title. No
    two labels overlap (`_place_labels`)."""
    plt = pyplot()
    scene = build_scene(morphology, params)
    pos = scene.positions
    fig = plt.figure(figsize=(11, 5), dpi=110)
    ax_r = fig.add_subplot(1, 2, 1)
    ax_p = fig.add_subplot(1, 2, 2, projection="polar")
    segs, unit = _draw_robot(ax_r, scene, pos, 0.2)
    ax_r.set_ylabel(_unit_label("y", unit))
    ax_r.set_title("muscles: phase φ [rad], relative amplitude R", fontsize=10)
    phase = np.mod(params.phase, 2 * np.pi)
    ax_p.scatter(phase, params.amplitude, color="darkred", zorder=3)
    ax_p.set_ylim(0, 1)
    ax_p.set_xticks(np.arange(4) * np.pi / 2, ["0", "π/2", "π", "3π/2"])
    ax_p.set_title("φ (angle) and R (radius) of each muscle", fontsize=10)
    fig.suptitle(
        f"{morphology.name}: k {params.k:.4g} N/m, T {params.T:.4g} s, A {params.A:.3g}",
        fontsize=11,
        parse_math=False,  # a name is plain text, never mathtext
    )
    fig.tight_layout()
    labels = [
        f"m{i + 1}\nφ {params.phase[i]:.2f}\nR {params.amplitude[i]:.2f}"
        for i in range(len(scene.muscle_R))
    ]
    _label_muscles(ax_r, segs[scene.n_springs :], labels, 7)
    points, names = _shared_points(phase, params.amplitude)
    box = {"fc": "white", "ec": "none", "alpha": 0.8, "pad": 0.5}
    _place_labels(ax_p, [[p] for p in points], names, on_anchor=False, fontsize=8, bbox=box)
    return fig


def _shared_points(
    phase: np.ndarray, amplitude: np.ndarray
) -> tuple[list[tuple[float, float]], list[str]]:
    """The distinct (phi, R) points of the muscles (equal at the labels' 2 decimals) and the
    label of each: the muscles at it, "m1, m2, ..." (five to a line)."""
    groups: dict[tuple[float, float], list[int]] = {}
    for i, key in enumerate(zip(np.round(phase, 2), np.round(amplitude, 2), strict=True)):
        groups.setdefault((float(key[0]), float(key[1])), []).append(i)
    points, names = [], []
    for members in groups.values():
        points.append((float(phase[members[0]]), float(amplitude[members[0]])))
        words = [f"m{i + 1}" for i in members]
        names.append("\n".join(", ".join(words[k : k + 5]) for k in range(0, len(words), 5)))
    return points, names
