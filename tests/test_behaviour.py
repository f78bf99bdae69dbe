"""Behaviour descriptors and the classifier, on the hand-picked examples of docs/behaviour.md.

`python tests/test_behaviour.py` prints the examples' descriptor table of docs/behaviour.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import morpho
from morpho import behaviour
from morpho.engines import Box2D3Numerics
from morpho.genome import Parameters
from morpho.trial import TrialSettings, record_trial, run_trial

PI = math.pi
LEG = [0, PI, PI, 0]  # per leg: straight muscles in phase, diagonal ones opposite
EXAMPLE_TIME = 20.0  # [s] trial time of every example
#: The engine setting the examples are classified at, pinned whatever the default: the bound is a
#: Box2D gait, not one of the model (the reference runs it as a crawl; with the default's 4
#: substeps Box2D 3.1 no longer runs it either), so its class depends on the setting. Measured
#: here with the fixed Box2D mappings: every example as documented.
EXAMPLE_NUMERICS = Box2D3Numerics(dt=1 / 120, substeps=2)

#: name -> (parameters, expected class). Sources in docs/behaviour.md.
EXAMPLES = {
    "stand": (Parameters(np.zeros(8), np.zeros(8), 125.0, 6.0, 0.3), "stand"),
    "pronk": (Parameters(np.zeros(8), np.ones(8), 125.0, 0.5, 0.3), "jump"),
    "tumble": (Parameters(np.array(LEG + LEG), np.ones(8), 125.0, 1.0, 0.3), "tumble"),
    "kneel": (
        Parameters(
            np.array([3.028, 2.873, 2.689, 1.648, 6.283, 2.707, 6.145, 0.111]),
            np.array([0.802, 1.0, 0.0, 0.475, 0.634, 0.399, 0.369, 0.623]),
            125.0,
            6.0,
            0.3,
        ),
        "crawl",
    ),
    "walk": (
        Parameters(
            np.array([3.216, 5.972, 0.906, 5.961, 1.959, 2.66, 5.201, 2.571]),
            np.array([0.55, 0.028, 0.754, 0.538, 0.33, 0.788, 0.303, 0.453]),
            68.713,
            1.448,
            0.181,
        ),
        "walk",
    ),
    "bound": (
        Parameters(
            np.array([6.125, 4.04, 2.775, 4.539, 2.408, 6.283, 2.79, 4.164]),
            np.array([0.233, 0.378, 0.673, 0.813, 0.962, 0.0, 0.66, 0.0]),
            117.069,
            0.4,
            0.313,
        ),
        "run",
    ),
}


def example(quadruped, name: str) -> behaviour.Descriptors:
    params, _ = EXAMPLES[name]
    return behaviour.describe(
        quadruped,
        record_trial(
            quadruped,
            params,
            TrialSettings(engine="box2d3", numerics=EXAMPLE_NUMERICS, trial_time=EXAMPLE_TIME),
        ),
    )


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_examples_are_classified_as_documented(quadruped, name):
    assert behaviour.classify(example(quadruped, name)) == EXAMPLES[name][1]


def test_feet_and_front_feet_of_the_quadruped(quadruped):
    d = example(quadruped, "stand")
    assert d.feet == (1, 2, 3, 4)
    assert d.front_feet == (1, 2)  # the goal lies towards +x


def test_a_standing_robot_never_flies_and_keeps_its_feet_down(quadruped):
    d = example(quadruped, "stand")
    assert d.airborne_fraction == 0.0
    assert d.duty_factors == (1.0, 1.0, 1.0, 1.0)
    assert d.body_contact_fraction == 0.0
    assert d.stride_frequency == 0.0
    assert abs(d.pitch_max) < 1e-3


def test_the_stride_is_at_the_oscillator_frequency(quadruped):
    """The pronk's stride frequency is its oscillator's 1/T = 2 Hz (measured 2.0 Hz at the
    default, on Box2D 2.3 at 1/60 s and on the reference). (This was checked on the bound,
    whose stride was 2.44 Hz with version 0.1's Box2D mapping; with the damping compensated
    its stride is 0.78 Hz at the default and the reference runs it as a 2.36 Hz gallop: that
    fast contact-rich gait depends on the engine, the pronk's frequency does not.)"""
    d = example(quadruped, "pronk")
    T = EXAMPLES["pronk"][0].T
    # The spectral peak is quantised to 1 / duration.
    assert abs(d.stride_frequency - 1 / T) <= 1.5 / d.duration


def test_bound_is_a_skip(quadruped):
    d = example(quadruped, "bound")
    assert behaviour.run_gait(d) == "skip"
    assert d.airborne_fraction > 0.2  # measured 0.34 at the default (0.395, version 0.1)


def test_as_dict_is_flat(quadruped):
    row = example(quadruped, "walk").as_dict()
    assert all(isinstance(v, float | str) for v in row.values())
    assert {"duty_1", "duty_4", "mean_duty_factor", "phase_lag"} <= set(row)


def test_describe_needs_a_recorded_trial(quadruped):
    trial = run_trial(quadruped, None, TrialSettings(trial_time=1.0))
    with pytest.raises(ValueError, match="recorded"):
        behaviour.describe(quadruped, trial)


if __name__ == "__main__":
    robot = morpho.load("quadruped")
    cols = [
        "forward_distance",
        "mean_speed",
        "airborne_fraction",
        "body_contact_fraction",
        "com_height_ratio",
        "com_rise",
        "pitch_max",
        "stride_frequency",
        "phase_lag",
        "mean_duty_factor",
    ]
    print("| example | " + " | ".join(cols) + " | class |")
    print("|---" * (len(cols) + 2) + "|")
    for name in EXAMPLES:
        d = example(robot, name)
        row = d.as_dict()
        label = behaviour.classify(d)
        label += f" ({behaviour.run_gait(d)})" if label == "run" else ""
        print(f"| {name} | " + " | ".join(f"{row[c]:.3f}" for c in cols) + f" | {label} |")
