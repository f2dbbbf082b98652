"""Matched pairs, exact McNemar test, paired difference."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binomtest

from handprior.metrics.paired import match_pairs, mcnemar_exact, paired_difference


def test_mcnemar_known_values():
    baseline = np.array([False] * 5 + [True] * 3)
    treatment = np.array([True] * 5 + [True] * 3)
    result = mcnemar_exact(baseline, treatment)
    assert (result.n_pairs, result.baseline_only, result.treatment_only) == (8, 0, 5)
    assert result.p_value == pytest.approx(2 / 32)
    assert mcnemar_exact(np.array([True, False]), np.array([False, True])).p_value == 1.0
    assert mcnemar_exact(np.array([True, True]), np.array([True, True])).p_value == 1.0


@pytest.mark.parametrize(("b", "c"), [(1, 9), (7, 3), (12, 30), (0, 1)])
def test_mcnemar_equals_the_two_sided_binomial_test(b, c):
    baseline = np.array([True] * b + [False] * c + [True] * 4)
    treatment = np.array([False] * b + [True] * c + [True] * 4)
    expected = binomtest(min(b, c), b + c, 0.5).pvalue
    assert mcnemar_exact(baseline, treatment).p_value == pytest.approx(expected, rel=1e-12)


def test_match_pairs_by_seed_pose_and_location():
    seeds_b = np.array([3, 1, 2, 1])
    locs_b = np.array(["left", "left", "left", "right"])
    seeds_t = np.array([1, 2, 9, 1])
    locs_t = np.array(["right", "left", "left", "left"])
    ib, it = match_pairs([seeds_b, locs_b], [seeds_t, locs_t])
    pairs = sorted(zip(seeds_b[ib].tolist(), locs_b[ib].tolist(), seeds_t[it].tolist(), locs_t[it].tolist()))
    assert pairs == [(1, "left", 1, "left"), (1, "right", 1, "right"), (2, "left", 2, "left")]
    with pytest.raises(ValueError, match="repeat"):
        match_pairs([np.array([1, 1])], [np.array([1, 2])])


def test_paired_difference():
    base = np.linspace(-0.5, 0.5, 30)
    shifted = paired_difference(base, base + 0.3, n_boot=200)
    assert shifted.mean == pytest.approx(0.3) and shifted.ci95 == pytest.approx((0.3, 0.3))
    rng = np.random.default_rng(0)
    noisy = paired_difference(base, base + 0.2 + rng.normal(0, 0.1, 30), n_boot=2000, seed=1)
    assert noisy.ci95[0] < noisy.mean < noisy.ci95[1] and noisy.ci95[0] > 0.1
    with_nan = paired_difference(np.array([0.0, np.nan, 1.0]), np.array([1.0, 1.0, 2.0]), n_boot=10)
    assert with_nan.n_pairs == 2 and with_nan.mean == 1.0
