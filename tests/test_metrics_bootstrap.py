"""Stratified bootstrap replicates and percentile intervals."""

from __future__ import annotations

import numpy as np
import pytest

from handprior.metrics.bootstrap import percentile_interval, resample_stratum_means, target_mean_replicates
from handprior.metrics.handprior_score import h_prior, h_target, target_means


def test_resampling_stays_within_strata_and_is_seeded():
    values = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 5.0])
    stratum = np.array([2, 2, 2, 0, 0, 3])
    reps = resample_stratum_means(values, stratum, 5, 300, np.random.default_rng(7))
    assert reps.shape == (300, 5)
    assert (reps[:, 0] == 0).all() and (reps[:, 2] == 1).all() and (reps[:, 3] == 5).all()
    assert np.isnan(reps[:, 1]).all() and np.isnan(reps[:, 4]).all()
    again = resample_stratum_means(values, stratum, 5, 300, np.random.default_rng(7))
    np.testing.assert_array_equal(reps, again)


def test_replicate_spread_matches_the_standard_error():
    rng = np.random.default_rng(0)
    values = rng.normal(size=400)
    stratum = np.repeat([0, 1], 200)
    reps = resample_stratum_means(values, stratum, 2, 4000, np.random.default_rng(1))
    for s in (0, 1):
        sample = values[stratum == s]
        assert reps[:, s].mean() == pytest.approx(sample.mean(), abs=0.01)
        assert reps[:, s].std() == pytest.approx(sample.std() / np.sqrt(len(sample)), rel=0.1)


def test_replicates_in_blocks_equal_one_block(monkeypatch):
    import handprior.metrics.bootstrap as bootstrap

    values = np.arange(50, dtype=float)
    stratum = np.arange(50) % 3
    whole = resample_stratum_means(values, stratum, 3, 64, np.random.default_rng(3))
    monkeypatch.setattr(bootstrap, "_BLOCK_ELEMENTS", 50 * 8)
    blocked = resample_stratum_means(values, stratum, 3, 64, np.random.default_rng(3))
    np.testing.assert_array_equal(whole, blocked)


def test_target_intervals_contain_the_estimates():
    rng = np.random.default_rng(4)
    n = 60
    location = np.tile(["left", "center", "right"], n)
    cell = np.repeat([0, 1], 3 * n // 2)
    h = rng.normal(0.2, 0.3, size=3 * n) + np.where(location == "right", 0.4, 0.0)
    mu = target_means(h, location, cell, 2)
    reps = target_mean_replicates(h, location, cell, 2, n_boot=1000, seed=0)
    assert reps.shape == (1000, 2, 3)
    for estimate, replicates in ((mu, reps), (h_prior(mu), h_prior(reps)), (h_target(mu), h_target(reps))):
        lo, hi = percentile_interval(replicates)
        assert (lo <= estimate).all() and (estimate <= hi).all()
    lo, hi = percentile_interval(h_target(reps))
    assert (lo > 0).all()  # the right target shifts H by +0.4, so H_target ≈ 0.2 > 0


def test_nan_scores_are_left_out():
    h = np.array([0.5, np.nan, 0.1])
    reps = target_mean_replicates(h, np.array(["left", "left", "right"]), np.zeros(3, dtype=int), 1, n_boot=50)
    assert (reps[:, 0, 0] == 0.5).all() and (reps[:, 0, 2] == 0.1).all() and np.isnan(reps[:, 0, 1]).all()


def test_rank_correlation_tests_give_a_perfect_order_their_smallest_p():
    from handprior.metrics.significance import spearman_exact_test, spearman_permutation_test

    x = np.arange(5.0)
    exact = spearman_exact_test(x, x ** 2)
    assert exact.rho == pytest.approx(1.0) and exact.p == pytest.approx(1 / 120) == exact.p_min
    assert spearman_exact_test(x, np.array([0.0, 3, 1, 4, 2])).p > 0.1
    many = np.arange(8.0)  # 8! orders: a random permutation is rarely the reversed one
    falling = spearman_permutation_test(many, -many, n_permutations=999, seed=0)
    assert falling.rho == pytest.approx(-1.0) and falling.p_min <= falling.p < 3 / 1000
    assert spearman_permutation_test(many, many, n_permutations=999, seed=0).p == pytest.approx(1.0)


def test_equal_strata_draws_start_with_the_estimate_and_stay_in_their_stratum():
    from handprior.metrics.bootstrap import equal_strata_draws

    index = equal_strata_draws(50, 2, 4, np.random.default_rng(0))
    assert index.shape == (51, 2, 4) and (index[0] == np.arange(4)).all()
    assert index.min() >= 0 and index.max() < 4 and len(np.unique(index[1:])) == 4
