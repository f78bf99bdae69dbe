"""What a compiled engine needs to run the trial monitor inside its kernel: `Watch`, the
monitor's settings and state for a batch as arrays (robot first), filled in place.

`morpho.trial.TrialMonitor` makes one from its robots (`TrialMonitor.watch`) and reads the
outcome back (`TrialMonitor.take`); `_monitor_kernel.sample` is the compiled sample and
`_monitor_kernel.check` the compiled periodicity check of the periodic shortcut
(docs/physics.md, "The periodic shortcut").
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["BLOWUPS", "KNOT_COLUMNS", "Watch"]

#: Blow-up reason of each code of `Watch.blowup` (0: none).
BLOWUPS = ("", "non_finite", "left_field", "stretch")
#: Columns of a knot of `Watch.knots`: time [outer steps], centre of mass x, y [m], bounding
#: box x0, y0, x1, y1 [m] of the masses.
KNOT_COLUMNS = ("step", "cx", "cy", "x0", "y0", "x1", "y1")


class Watch(NamedTuple):
    """The trial monitor of B robots of n masses and e edges as arrays (SI units)."""

    weights: np.ndarray  # (B, n) centre-of-mass weights m_i / sum m
    bounds: np.ndarray  # (B, 4) field box lo_x, lo_y, hi_x, hi_y [m]
    goal: np.ndarray  # (B, 4) goal box x_min, x_max, y_min, y_max [m]
    edge_i: np.ndarray  # (e,) int64: edge e joins masses edge_i[e] -> edge_j[e]
    edge_j: np.ndarray  # (e,) int64
    stretch_sq: np.ndarray  # (B, e) squared length [m^2] beyond which an edge has blown up
    box_limit_sq: np.ndarray  # (B,) squared bounding-box diagonal below which no edge can
    running: np.ndarray  # (B,) bool: the trial goes on
    steps: np.ndarray  # (B,) int64: steps taken at the last sample
    com: np.ndarray  # (B, 2) centre of mass at the last sample [m]
    max_height: np.ndarray  # (B,) highest centre of mass [m]
    min_distance: np.ndarray  # (B,) least distance to the goal [m]
    goal_step: np.ndarray  # (B,) int64: step of goal entry, -1 before
    blowup: np.ndarray  # (B,) int64: index into BLOWUPS
    frames: np.ndarray  # (S, B, n, 2) recorded positions [m] after each sample; S = 0: none
    n_frames: np.ndarray  # (B,) int64: frames recorded per robot
    # The periodic shortcut (check_period 0: off for that robot).
    check_period: np.ndarray  # (B,) outer steps between two checks (T / dt), 0: no check
    tolerance: np.ndarray  # (3,) position [m], velocity [m/s], translation drift [m] (check)
    checks: np.ndarray  # (B,) int64: checks done (k: the last one at k check_period)
    next_check: np.ndarray  # (B,) int64: outer step of the next state read, -1: none
    pre_x: np.ndarray  # (B, n, 2) positions [m] at the step before a check between steps
    pre_v: np.ndarray  # (B, n, 2) velocities [m/s] at that step
    snap_x: np.ndarray  # (B, n, 2) positions [m] at the last check (interpolated to its time)
    snap_v: np.ndarray  # (B, n, 2) velocities [m/s] at the last check
    snap_contact: np.ndarray  # (B, n) bool: contact modes at the last check
    snap_slide: np.ndarray  # (B, n): slide modes at the last check
    knots: np.ndarray  # (B, K, 7) the last check and the samples since (KNOT_COLUMNS)
    n_knots: np.ndarray  # (B,) int64: knots held
    repeat_step: np.ndarray  # (B,) int64: outer step of the check that found a repeat, -1
    shift: np.ndarray  # (B,) translation along x [m] over the last check period
