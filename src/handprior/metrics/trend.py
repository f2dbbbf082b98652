"""A linear trend of a binary outcome's rate over ordered groups, tested by permutation within blocks.

The paper's training-composition claim "success falls as the natural sim ratio falls" orders its configurations
(A1 → B1 → B2 → B3: less and less target-task data); this is the test of such an ordering. Pure numpy.
"""

from __future__ import annotations

import math

import numpy as np

from handprior.metrics.significance import (
    DEFAULT_PERMUTATION_SEED,
    DEFAULT_PERMUTATIONS,
    Z_90,
    Z_95,
    TestResult,
)


def trend_coefficients(ranks: np.ndarray) -> np.ndarray:
    """c with slope = Σ c_k r_k: the least-squares slope of K group rates on their ranks (each group weighs the
    same)."""
    x = np.asarray(ranks, dtype=np.float64)
    centred = x - x.mean()
    return centred / float(centred @ centred)


def ordered_trend_test(outcome, rank, block, n_permutations: int = DEFAULT_PERMUTATIONS,
                       seed: int = DEFAULT_PERMUTATION_SEED) -> TestResult:
    """Does the rate of a binary ``outcome`` change linearly with the groups' ``rank`` (0, 1, …, K−1)?

    ``estimate``: the least-squares slope of the K group rates on their ranks (rate units per step; the groups
    weigh the same). p (two-sided) = (1 + #{|permuted slope| ≥ |observed|}) / (1 + B): the outcomes permuted within
    each ``block`` (episodes that share a seed and placement: pose × apple location × episode index), so the test
    is exact under "the group does not matter" whatever the block sizes. ``ci95`` / ``ci90``: Wald intervals from
    the groups' binomial variances (groups taken as independent; pairing by seed usually makes them wider than
    needed). ``n``: episodes; ``se`` the Wald standard error (``df`` infinite) for the MDE.
    """
    outcome = np.asarray(outcome, dtype=np.float64)
    levels, group = np.unique(np.asarray(rank, dtype=np.float64), return_inverse=True)
    _, block = np.unique(np.asarray(block), return_inverse=True)
    k = len(levels)
    sizes = np.bincount(group, minlength=k).astype(np.float64) if k else np.zeros(0)
    if k < 3 or np.any(sizes < 1):
        nan = (math.nan, math.nan)
        return TestResult(math.nan, nan, nan, math.nan, len(outcome))
    c = trend_coefficients(levels)
    rates = np.bincount(group, weights=outcome, minlength=k) / sizes
    slope = float(c @ rates)
    se = math.sqrt(float(np.sum(c**2 * rates * (1 - rates) / sizes)))
    ci95, ci90 = (slope - Z_95 * se, slope + Z_95 * se), (slope - Z_90 * se, slope + Z_90 * se)
    if outcome.min() == outcome.max():  # every outcome equal: no permutation can differ
        return TestResult(slope, ci95, ci90, 1.0, len(outcome), se, math.inf)
    order = np.argsort(block, kind="stable")
    outcome, group, block = outcome[order], group[order], block[order]
    rng = np.random.default_rng(seed)
    permuted = outcome[np.argsort(block + rng.random((n_permutations, len(block))), axis=1)]
    weights = (c / sizes)[group]  # slope = Σ_i weights_i · outcome_i
    replicates = permuted @ weights
    p = (1 + int(np.sum(np.abs(replicates) >= abs(slope) - 1e-12))) / (1 + n_permutations)
    return TestResult(slope, ci95, ci90, p, len(outcome), se, math.inf)
