"""A linear trend of a binary outcome's rate over ordered groups, tested within blocks (Mantel's trend test).

The paper's training-composition claim "success falls as the natural sim ratio falls" orders its configurations
(A1 → B1 → B2 → B3: less and less target-task data); this is the test of such an ordering. Pure numpy / scipy.
"""

from __future__ import annotations

import math

import numpy as np

from scipy import stats

from handprior.metrics.significance import Z_90, Z_95, TestResult


def trend_coefficients(ranks: np.ndarray) -> np.ndarray:
    """c with slope = Σ c_k r_k: the least-squares slope of K group rates on their ranks (each group weighs the
    same)."""
    x = np.asarray(ranks, dtype=np.float64)
    centred = x - x.mean()
    return centred / float(centred @ centred)


def ordered_trend_test(outcome, rank, block) -> TestResult:
    """Does the rate of a binary ``outcome`` change linearly with the groups' ``rank`` (0, 1, …, K−1)?

    ``estimate``: the least-squares slope of the K group rates on their ranks (rate units per step; the groups
    weigh the same), a linear statistic Σ a_i y_i of the outcomes. The test is Mantel's stratified trend test:
    under "the group does not matter" the outcomes are exchangeable within each ``block`` (episodes that share a
    seed and placement: pose × apple location × episode index), which gives the statistic's exact permutation
    mean Σ_b m_b ā_b ȳ_b and variance Σ_b S_aa,b S_yy,b / (m_b − 1); p (two-sided) is the normal tail of
    (estimate − mean) / sd. With fewer than :data:`FEW_EVENTS` successes (or failures) that normal tail is
    anti-conservative, so p is then the within-block permutation p of the same statistic
    (:func:`_permutation_p`, :data:`PERMUTATIONS` draws from a fixed seed: the same data give the same p).
    ``ci95`` / ``ci90``: Wald intervals from the groups' binomial variances (groups taken
    as independent). ``n``: episodes; ``se``: the Wald standard error (``df`` infinite), for the MDE.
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
    weights = (c / sizes)[group]  # slope = Σ_i weights_i · outcome_i
    m = np.bincount(block).astype(np.float64)
    mean_w, mean_y = np.bincount(block, weights) / m, np.bincount(block, outcome) / m
    s_ww = np.bincount(block, (weights - mean_w[block]) ** 2)
    s_yy = np.bincount(block, (outcome - mean_y[block]) ** 2)
    expected = float(np.sum(m * mean_w * mean_y))
    variance = float(np.sum(np.where(m > 1, s_ww * s_yy / np.maximum(m - 1, 1), 0.0)))
    if variance <= 1e-15:  # no block can change the statistic
        return TestResult(slope, ci95, ci90, 1.0, len(outcome), se, math.inf)
    events = min(outcome.sum(), len(outcome) - outcome.sum())
    if events < FEW_EVENTS:
        p = _permutation_p(outcome, weights, block, abs(slope - expected), expected)
    else:
        p = float(2 * stats.norm.sf(abs(slope - expected) / math.sqrt(variance)))
    return TestResult(slope, ci95, ci90, p, len(outcome), se, math.inf)


FEW_EVENTS = 20
"""Below this many successes (or failures) the trend test's p comes from permutations, not the normal tail."""
PERMUTATIONS = 9999
"""Draws of the within-block permutation p (its resolution is 1 / (PERMUTATIONS + 1))."""


def _permutation_p(outcome: np.ndarray, weights: np.ndarray, block: np.ndarray, observed: float, expected: float,
                   seed: int = 0, chunk: int = 500) -> float:
    """(1 + #{|T* − E| ≥ |T − E|}) / (1 + draws) for T* = Σ_i weights_i · outcome_π(i), π shuffling the outcomes
    within each block; ``observed`` is |T − E|."""
    rng = np.random.default_rng(seed)
    grouped = np.argsort(block, kind="stable")  # positions, block by block
    sorted_blocks, sorted_weights = block[grouped], weights[grouped]
    exceed, drawn = 0, 0
    while drawn < PERMUTATIONS:
        draws = min(chunk, PERMUTATIONS - drawn)
        # Row r orders the positions by block (the integer part), then by a random key (the fraction in [0, 1)):
        # a uniform shuffle within every block.
        shuffled = np.argsort(sorted_blocks + rng.random((draws, len(outcome))), axis=-1)
        statistics = outcome[grouped][shuffled] @ sorted_weights
        exceed += int(np.sum(np.abs(statistics - expected) >= observed - 1e-12))
        drawn += draws
    return (1 + exceed) / (1 + PERMUTATIONS)
