"""Behaviour rates and Wilson intervals."""

from __future__ import annotations

import numpy as np
import pytest

from handprior.metrics.rates import (
    Rate,
    bimanual_indecision_rate,
    contralateral_hand,
    grouped_rate,
    hand_attempt_rate,
    success_rate,
    wilson_interval,
    wrong_hand_rate,
)

NAN = np.nan


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [(5, 10, 0.2366, 0.7634), (0, 10, 0.0, 0.2775), (10, 10, 0.7225, 1.0), (1, 1, 0.2065, 1.0)],
)
def test_wilson_interval_known_values(k, n, lo, hi):
    got_lo, got_hi = wilson_interval(k, n)
    assert float(got_lo) == pytest.approx(lo, abs=1e-4)
    assert float(got_hi) == pytest.approx(hi, abs=1e-4)


def test_wilson_interval_is_vectorised_and_nan_without_trials():
    lo, hi = wilson_interval(np.array([0, 3]), np.array([0, 4]))
    assert np.isnan(lo[0]) and np.isnan(hi[0])
    assert 0 < lo[1] < 0.75 < hi[1] < 1


def test_grouped_rate_skips_unknown_outcomes_and_ineligible_episodes():
    rate = grouped_rate(
        outcome=np.array([1, 0, NAN, 1, 1]),
        eligible=np.array([True, True, True, True, False]),
        group=np.array([0, 0, 0, 1, 1]),
        n_groups=3,
    )
    assert rate.k.tolist() == [1, 1, 0] and rate.n.tolist() == [2, 1, 0]
    assert rate.value[0] == 0.5 and np.isnan(rate.value[2])
    pooled = rate.sum(np.array([0, 1]))
    assert (int(pooled.k), int(pooled.n)) == (2, 3)
    assert isinstance(rate[1], Rate) and float(rate[1].value) == 1.0


def test_success_rate_counts_reported_episodes():
    rate = success_rate(np.array([1.0, 0.0, NAN, 1.0]), np.zeros(4, dtype=int), 1)
    assert (rate.k[0], rate.n[0]) == (2, 3)


def test_hand_attempt_rates_use_episodes_where_a_hand_attempted():
    hand = np.array(["right", "right", "left", "none", "bimanual", "", "left", "right"])
    location = np.array(["left", "left", "left", "left", "left", "left", "right", "right"])
    group = np.zeros(8, dtype=int)
    right_on_left = hand_attempt_rate(hand, location, hand_side="right", apple_side="left", group=group, n_groups=1)
    assert (right_on_left.k[0], right_on_left.n[0]) == (2, 4)  # "none" and unknown leave the denominator
    left_on_right = hand_attempt_rate(hand, location, hand_side="left", apple_side="right", group=group, n_groups=1)
    assert (left_on_right.k[0], left_on_right.n[0]) == (1, 2)


def test_wrong_hand_rate_is_over_lateral_targets():
    wrong = np.array([1.0, 0.0, 1.0, NAN])
    location = np.array(["left", "right", "center", "left"])
    rate = wrong_hand_rate(wrong, location, np.zeros(4, dtype=int), 1)
    assert (rate.k[0], rate.n[0]) == (1, 2)


def test_bimanual_indecision_rate():
    rate = bimanual_indecision_rate(np.array([1.0, 0.0, 0.0, NAN]), np.array([0, 0, 1, 1]), 2)
    assert rate.k.tolist() == [1, 0] and rate.n.tolist() == [2, 1]


def test_contralateral_hand_derives_wrong_hand():
    hand = np.array(["right", "left", "left", "right", "bimanual", "", "none"])
    location = np.array(["left", "left", "right", "center", "left", "left", "right"])
    got = contralateral_hand(hand, location)
    assert got[:3].tolist() == [1.0, 0.0, 1.0]
    assert np.isnan(got[3]) and got[4] == 0.0 and np.isnan(got[5]) and got[6] == 0.0


@pytest.mark.parametrize("n", range(1, 60))
def test_wilson_bounds_contain_the_estimate_exactly(n):
    for k in (0, n // 2, n):
        lo, hi = wilson_interval(k, n)
        assert lo <= k / n <= hi
