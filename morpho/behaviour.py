"""Behaviour descriptors of a recorded trial, and a classifier naming the gait.

Definitions (SI units; docs/behaviour.md shows the examples the thresholds come from):

- a mass *touches the floor* at a sample when its gap y - r is at most `CONTACT_GAP` (0.02 m:
  Box2D keeps a resting disc about 0.005 m above y = r because of the floor edge's 0.01 m skin);
- the *feet* are the masses touching the floor in the start pose (the quadruped's 1-4); if none
  does, the masses whose start gap is within `CONTACT_GAP` of the lowest. The *front* feet are
  those at or ahead of the feet's mean x in the direction of the goal, the rest are *rear*;
- *airborne fraction*: share of samples in which no mass at all touches the floor (a robot lying
  on its body with its feet up is not airborne);
- *body contact fraction*: share of samples in which some non-foot mass touches the floor;
- *duty factor* of a foot: share of samples in which it touches the floor;
- *COM height*: mean and standard deviation of the centre of mass height, and its mean relative
  to the start height; *COM rise*: the highest point minus the start height;
- *pitch*: rotation [rad] of the non-foot masses relative to the start pose (least-squares fit
  of a 2-D rotation, positive = nose up for a robot walking towards +x); mean and spread;
- *stride frequency* [Hz]: the peak of the summed power spectra of the feet's heights (0 when no
  foot moves by a millimetre);
- *phase lag* [rad] in (-pi, pi]: phase of the front feet's mean height minus that of the rear
  feet at the stride frequency; 0 means front and rear legs move in phase (a skip or a bound).

`classify` maps descriptors to one of `CLASSES`; `run_gait` splits runs into skip and gallop;
`champion_behaviour` is both for one parameter set, as a run records it for its champions.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .genome import Parameters
from .morphology import Morphology
from .scene import Scene, build_scene
from .trial import TrialResult, TrialSettings, record_trial

__all__ = [
    "CLASSES",
    "CLASS_COLOURS",
    "CONTACT_GAP",
    "THRESHOLDS",
    "Descriptors",
    "champion_behaviour",
    "Thresholds",
    "classify",
    "contacts",
    "describe",
    "feet",
    "run_gait",
]

#: Largest gap y - r [m] at which a mass counts as touching the floor.
CONTACT_GAP = 0.02
#: Behaviour classes, in the order `classify` tests them (after "stand").
CLASSES = ("stand", "tumble", "jump", "crawl", "run", "walk")
#: The one colour of each behaviour class in every picture and page (archive.png, compare's
#: class picture, reproduce's behaviours.png, the watch page), "#rrggbb"; "blowup": a trial
#: that could not be described.
CLASS_COLOURS = {
    "stand": "#9e9e9e",
    "tumble": "#d62728",
    "jump": "#9467bd",
    "crawl": "#8c564b",
    "run": "#ff7f0e",
    "walk": "#2ca02c",
    "blowup": "#000000",
}


@dataclass(frozen=True)
class Descriptors:
    """What a trial looked like (see the module docstring for definitions)."""

    duration: float  # recorded time [s]
    forward_distance: float  # COM displacement towards the goal [m]
    mean_speed: float  # forward_distance / duration [m/s]
    airborne_fraction: float
    body_contact_fraction: float
    com_height_mean: float  # [m]
    com_height_std: float  # [m]
    com_height_ratio: float  # mean COM height / start COM height
    com_rise: float  # max COM height - start height [m]
    pitch_mean: float  # [rad]
    pitch_std: float  # [rad]
    pitch_max: float  # largest |pitch| [rad]
    stride_frequency: float  # [Hz]
    phase_lag: float  # [rad], front minus rear feet
    feet: tuple[int, ...]  # mass ids
    duty_factors: tuple[float, ...]  # one per foot, same order
    front_feet: tuple[int, ...]  # mass ids

    @property
    def mean_duty_factor(self) -> float:
        return float(np.mean(self.duty_factors)) if self.duty_factors else 0.0

    def as_dict(self) -> dict[str, float | str]:
        """Flat JSON/CSV-ready scalars: duty factors as `duty_<id>`, feet as "1 2 3 4"."""
        out: dict[str, float | str] = {
            k: v for k, v in asdict(self).items() if k not in ("feet", "duty_factors", "front_feet")
        }
        out["mean_duty_factor"] = self.mean_duty_factor
        out.update({f"duty_{i}": d for i, d in zip(self.feet, self.duty_factors, strict=True)})
        out["feet"] = " ".join(map(str, self.feet))
        out["front_feet"] = " ".join(map(str, self.front_feet))
        return out


def feet(scene: Scene) -> np.ndarray:
    """Indices of the feet (see module docstring)."""
    gap = scene.positions[:, 1] - scene.radii
    if scene.floor and (gap <= CONTACT_GAP).any():
        return np.flatnonzero(gap <= CONTACT_GAP)
    return np.flatnonzero(gap <= gap.min() + CONTACT_GAP)


def contacts(scene: Scene, traj: np.ndarray) -> np.ndarray:
    """Floor contact of every mass at every sample, (n, n_masses) bool: gap y - r at most
    `CONTACT_GAP` (all False without a floor)."""
    if not scene.floor:
        return np.zeros(traj.shape[:2], dtype=bool)
    return (traj[..., 1] - scene.radii) <= CONTACT_GAP


def _pitch(p0: np.ndarray, traj: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Best-fit rotation [rad] of each pose (n, m, 2) relative to p0 (m, 2), weights w (m,)."""
    a = p0 - w @ p0
    b = traj - np.einsum("m,nmd->nd", w, traj)[:, None, :]
    cross = np.einsum("m,nm->n", w, a[:, 0] * b[..., 1] - a[:, 1] * b[..., 0])
    dot = np.einsum("m,nm->n", w, a[:, 0] * b[..., 0] + a[:, 1] * b[..., 1])
    return np.unwrap(np.arctan2(cross, dot))


def _spectrum(signals: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies [Hz] and complex spectra (k, n_freq) of detrended signals (k, n)."""
    x = signals - signals.mean(axis=1, keepdims=True)
    return np.fft.rfftfreq(x.shape[1], dt), np.fft.rfft(x * np.hanning(x.shape[1]), axis=1)


def describe(robot: Scene | Morphology, trial: TrialResult) -> Descriptors:
    """Descriptors of a recorded trial of `robot` (a Scene, or a Morphology: its geometry is all
    that is used). Blown-up trials are described up to the last finite sample."""
    times, traj = trial.recording(finite=True)
    scene = robot if isinstance(robot, Scene) else build_scene(robot)
    n = len(times)
    if n < 2:
        raise ValueError("describe needs at least two finite samples")
    w = scene.weights
    com = np.einsum("m,nmd->nd", w, traj)
    goal = scene.goal
    heading = 1.0 if (goal.x_min + goal.x_max) / 2 >= com[0, 0] else -1.0

    touching = contacts(scene, traj)
    foot = feet(scene)
    body = np.setdiff1d(np.arange(scene.n_masses), foot)
    foot_x = scene.positions[foot, 0] * heading
    front = foot[foot_x >= foot_x.mean() - 1e-9]
    rear = np.setdiff1d(foot, front)

    pitch = (
        _pitch(scene.positions[body], traj[:, body], w[body] / w[body].sum()) * heading
        if len(body) >= 2
        else np.zeros(n)
    )

    dt = float(np.median(np.diff(times)))
    heights = traj[:, foot, 1].T
    stride, lag = 0.0, 0.0
    if n >= 8 and heights.std(axis=1).max() > 1e-3:
        freq, spec = _spectrum(heights, dt)
        power = (np.abs(spec) ** 2).sum(axis=0)
        power[0] = 0.0
        k = int(np.argmax(power))
        stride = float(freq[k])
        if len(rear):
            _, pair = _spectrum(
                np.stack([traj[:, front, 1].mean(axis=1), traj[:, rear, 1].mean(axis=1)]), dt
            )
            lag = float(np.angle(pair[0, k] * np.conj(pair[1, k])))

    h0 = float(com[0, 1])
    duration = float(times[-1] - times[0])
    forward = float((com[-1, 0] - com[0, 0]) * heading)
    return Descriptors(
        duration=duration,
        forward_distance=forward,
        mean_speed=forward / duration if duration > 0 else 0.0,
        airborne_fraction=float((~touching.any(axis=1)).mean()),
        body_contact_fraction=float(touching[:, body].any(axis=1).mean()) if len(body) else 0.0,
        com_height_mean=float(com[:, 1].mean()),
        com_height_std=float(com[:, 1].std()),
        com_height_ratio=float(com[:, 1].mean() / h0) if h0 > 0 else math.nan,
        com_rise=float(com[:, 1].max() - h0),
        pitch_mean=float(pitch.mean()),
        pitch_std=float(pitch.std()),
        pitch_max=float(np.abs(pitch).max()),
        stride_frequency=stride,
        phase_lag=lag,
        feet=tuple(int(scene_id) for scene_id in _ids(robot, foot)),
        duty_factors=tuple(float(touching[:, i].mean()) for i in foot),
        front_feet=tuple(int(scene_id) for scene_id in _ids(robot, front)),
    )


def _ids(robot: Scene | Morphology, index: np.ndarray) -> list[int]:
    """File ids of mass indices (1-based positions when only a Scene is known)."""
    if isinstance(robot, Morphology):
        return [robot.masses[i].id for i in index]
    return [int(i) + 1 for i in index]


@dataclass(frozen=True)
class Thresholds:
    """Classifier thresholds (justified in docs/behaviour.md)."""

    stand_distance: float = 0.25  # [m] travelled less than this: "stand"
    crawl_body_contact: float = 0.5  # body on the floor at least this share of the time
    crawl_height_ratio: float = 0.6  # or the COM's mean height below this share of its start
    jump_rise: float = 0.5  # the COM rose by at least this share of its start height
    tumble_pitch: float = math.pi / 2  # the body turned by more than this at some time [rad]
    run_airborne: float = 0.02  # flight phases in at least this share of the samples
    run_duty: float = 0.5  # or each foot on the floor less than half the time (mean)
    skip_lag: float = math.pi / 4  # |phase lag| below this: a skip (in phase), else a gallop


THRESHOLDS = Thresholds()


def classify(d: Descriptors, t: Thresholds = THRESHOLDS) -> str:
    """Name the behaviour, testing in this order:

    stand  - the centre of mass moved less than `stand_distance` and never flew;
    tumble - the body turned over (rolls or flips: |pitch| beyond `tumble_pitch`);
    jump   - the centre of mass rose by `jump_rise` of its start height, or the robot hops
             (flight phases) without getting anywhere;
    crawl  - the body lies on the floor, or the centre of mass sank (collapsed);
    run    - short, repeated flight phases, or feet mostly off the floor (duty factor < 0.5);
    walk   - otherwise: always some foot on the floor, body up.
    """
    if abs(d.forward_distance) < t.stand_distance and d.airborne_fraction < t.run_airborne:
        return "stand"
    if d.pitch_max > t.tumble_pitch:
        return "tumble"
    h0 = d.com_height_mean / d.com_height_ratio if d.com_height_ratio > 0 else math.inf
    flies = d.airborne_fraction >= t.run_airborne
    if d.com_rise >= t.jump_rise * h0 or (flies and abs(d.forward_distance) < t.stand_distance):
        return "jump"
    if d.body_contact_fraction >= t.crawl_body_contact or d.com_height_ratio < t.crawl_height_ratio:
        return "crawl"
    if flies or d.mean_duty_factor < t.run_duty:
        return "run"
    return "walk"


def run_gait(d: Descriptors, t: Thresholds = THRESHOLDS) -> str:
    """ "skip" when front and rear legs move in phase (|phase lag| < `skip_lag`), else
    "gallop"; meaningful for runs."""
    return "skip" if abs(d.phase_lag) < t.skip_lag else "gallop"


def champion_behaviour(
    morphology: Morphology, params: Parameters, settings: TrialSettings
) -> dict[str, Any]:
    """{"class", "descriptors"} of one parameter set, from a trial recorded at 30 Hz
    (`trial.record_trial`) with `settings`; class "blowup" when fewer than two samples are
    finite (it blew up at once)."""
    trial = record_trial(morphology, params, settings)
    try:
        d = describe(morphology, trial)
    except ValueError:
        return {"class": "blowup", "descriptors": {}}
    return {"class": classify(d), "descriptors": d.as_dict()}
