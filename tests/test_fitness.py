"""The fitness terms of section 3.3 on hand-built trial results."""

from __future__ import annotations

import math

import pytest

from morpho import fitness
from morpho.trial import TrialResult


def track(**kw) -> TrialResult:
    base = dict(
        trial_time=100.0,
        duration=100.0,
        steps=6000,
        start_com=(0.0, 0.5),
        final_com=(1.0, 0.5),
        max_com_height=0.5,
        start_goal_distance=3.0,
        min_goal_distance=3.0,
        goal_time=None,
        blowup=None,
        blowup_time=None,
        aliased=False,
    )
    base.update(kw)
    return TrialResult(**base)


def test_distance_is_the_fraction_of_the_way_to_the_goal():
    assert fitness.distance(track(min_goal_distance=3.0)) == 0.0
    assert fitness.distance(track(min_goal_distance=0.75)) == pytest.approx(0.75)
    assert fitness.distance(track(min_goal_distance=0.0, goal_time=40.0)) == 1.0


def test_a_crawler_scores_altitude_exactly_one():
    assert fitness.altitude(track(max_com_height=0.5)) == 1.0  # never above the start height
    assert fitness.altitude(track(max_com_height=0.6)) == pytest.approx(0.8)
    assert fitness.altitude(track(max_com_height=1.0)) == 0.0  # doubled its height
    assert fitness.altitude(track(max_com_height=5.0)) == 0.0  # clipped at 0


def test_time_rewards_arriving_early():
    assert fitness.time(track()) == 0.0
    assert fitness.time(track(goal_time=25.0, min_goal_distance=0.0)) == pytest.approx(0.75)


def test_fitness_is_the_product_of_the_named_terms():
    r = track(min_goal_distance=1.0, max_com_height=0.55)
    values = fitness.terms(r, ["distance", "altitude"])
    assert list(values) == ["distance", "altitude"]
    assert fitness.fitness(values) == pytest.approx((2 / 3) * 0.9)


def test_blowup_scores_zero_on_every_term():
    r = track(
        blowup="non_finite",
        blowup_time=3.0,
        final_com=(math.nan, math.nan),
        min_goal_distance=0.0,
        goal_time=None,
    )
    assert fitness.terms(r, ["distance", "altitude", "time"]) == dict.fromkeys(
        ["distance", "altitude", "time"], 0.0
    )


@pytest.mark.parametrize("name", ["distance", "altitude", "time"])
def test_terms_stay_in_unit_interval(name):
    for r in [
        track(),
        track(min_goal_distance=5.0),
        track(max_com_height=0.1),
        track(goal_time=100.0, min_goal_distance=0.0),
    ]:
        assert 0.0 <= fitness.TERMS[name](r) <= 1.0
