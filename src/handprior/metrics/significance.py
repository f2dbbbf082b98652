"""Pre-specified tests for the study's findings: paired proportions, contrasts of group means, omnibus tests,
equivalence by interval inclusion, and Holm's family-wise correction.

Pure numpy/scipy over arrays, no I/O. Every test returns its estimate, a 95 % interval, a 90 % interval (the
two one-sided tests of an equivalence margin m at 5 % both reject exactly when the 90 % interval lies inside
(−m, m)), a two-sided p-value and its n. Two-sided at 5 % means at most 5 % of studies without an effect claim
one, in either direction.

* :func:`paired_proportions` — matched binary outcomes (success, a hand's attempt): exact McNemar p, the
  Agresti–Min adjusted interval of the paired difference.
* :func:`contrast_test` — Σ c_g · mean_g of independent groups (H_target and its mean over poses): Welch's t with
  the Welch–Satterthwaite degrees of freedom.
* :func:`mirror_rank_test` — H_prior of a cell: Welch's estimate and interval, p from the exact rank test of
  left-target H against minus right-target H.
* :func:`homogeneity_permutation_test` — do success rates differ between groups (poses)? χ² statistic, p from
  permutations within blocks (episodes that share a seed), so it is exact whatever the counts.
* :func:`interaction_test` — does the pose effect differ between policies? Weighted two-way additive fit of the
  variance-stabilised (Anscombe arcsine) rates; the residual χ² with (P−1)(S−1) degrees of freedom.
* :func:`holm` — Holm's step-down adjusted p-values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import special, stats

from handprior.metrics.paired import mcnemar_exact

Z_95 = stats.norm.ppf(0.975)
Z_90 = stats.norm.ppf(0.95)


@dataclass(frozen=True)
class TestResult:
    """One test. ``ci95``/``ci90`` are ``None`` for an omnibus test (no signed effect); NaN fields mean the data
    cannot support the test (e.g. a group with fewer than two values).

    Attributes:
        estimate: the effect in its own units (a difference of rates, an H, a spread of rates).
        ci95, ci90: intervals of the estimate.
        p_value: two-sided (omnibus: the upper tail).
        n: the independent units behind it (pairs, episodes).
        se: standard error of the estimate (NaN for exact or permutation tests that have none).
        df: degrees of freedom of the reference distribution (t or χ²; NaN for exact tests).
    """

    estimate: float
    ci95: tuple[float, float] | None
    ci90: tuple[float, float] | None
    p_value: float
    n: int
    se: float = math.nan
    df: float = math.nan


def holm(p_values) -> np.ndarray:
    """Holm's step-down adjusted p-values (same order as given; NaN stays NaN and does not count in the family)."""
    p = np.asarray(p_values, dtype=np.float64)
    out = np.full(p.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(p))
    if not len(finite):
        return out
    order = finite[np.argsort(p[finite], kind="stable")]
    m = len(order)
    stepped = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out[order] = np.minimum(stepped, 1.0)
    return out


def paired_proportions(baseline, treatment) -> TestResult:
    """Paired difference of binary outcomes, treatment − baseline (``baseline[i]`` pairs ``treatment[i]``).

    p: exact McNemar (:func:`~handprior.metrics.paired.mcnemar_exact`). Interval: Agresti & Min (2005), the Wald
    interval after adding ½ to each of the four cells of the paired table (good coverage down to ~10 pairs).
    """
    baseline, treatment = np.asarray(baseline, dtype=bool), np.asarray(treatment, dtype=bool)
    n = len(baseline)
    if n == 0:
        return TestResult(math.nan, (math.nan, math.nan), (math.nan, math.nan), math.nan, 0)
    test = mcnemar_exact(baseline, treatment)
    b, c = test.baseline_only + 0.5, test.treatment_only + 0.5
    n_adj = n + 2.0
    centre = (c - b) / n_adj
    se = math.sqrt(max((b + c) - (c - b) ** 2 / n_adj, 0.0)) / n_adj
    return TestResult(
        estimate=(test.treatment_only - test.baseline_only) / n,
        ci95=_clipped(centre, Z_95 * se),
        ci90=_clipped(centre, Z_90 * se),
        p_value=test.p_value,
        n=n,
        se=se,
    )


def _clipped(centre: float, half: float) -> tuple[float, float]:
    return (max(-1.0, centre - half), min(1.0, centre + half))


def contrast_test(groups: list[np.ndarray], coefficients) -> TestResult:
    """Welch t-test of L = Σ c_g · mean(groups[g]) against 0, the groups independent.

    var(L) = Σ c_g² s_g² / n_g; df = var(L)² / Σ (c_g² s_g² / n_g)² / (n_g − 1). NaN values are dropped; a group
    with fewer than two values makes the result NaN (its variance is unknown). When every group is constant the
    variance is 0: p = 1 if L = 0, else 0.
    """
    values = [np.asarray(g, dtype=np.float64) for g in groups]
    values = [v[np.isfinite(v)] for v in values]
    c = np.asarray(coefficients, dtype=np.float64)
    n_total = int(sum(len(v) for v in values))
    if any(len(v) < 2 for v in values):
        nan = (math.nan, math.nan)
        return TestResult(math.nan, nan, nan, math.nan, n_total)
    n = np.array([len(v) for v in values], dtype=np.float64)
    means = np.array([v.mean() for v in values])
    parts = c**2 * np.array([v.var(ddof=1) for v in values]) / n
    estimate, variance = float(c @ means), float(parts.sum())
    if variance <= 0:
        p = 1.0 if estimate == 0 else 0.0
        return TestResult(estimate, (estimate, estimate), (estimate, estimate), p, n_total, 0.0, math.inf)
    df = variance**2 / float(np.sum(parts**2 / (n - 1)))
    se = math.sqrt(variance)
    # scipy.special's t functions: the same distribution as scipy.stats.t without its per-call overhead.
    t95, t90 = special.stdtrit(df, 0.975), special.stdtrit(df, 0.95)
    return TestResult(
        estimate=estimate,
        ci95=(estimate - t95 * se, estimate + t95 * se),
        ci90=(estimate - t90 * se, estimate + t90 * se),
        p_value=float(2 * special.stdtr(df, -abs(estimate) / se)),
        n=n_total,
        se=se,
        df=df,
    )


H_DECIMALS = 6
"""Decimals at which :func:`mirror_rank_test` ranks per-episode H (H lies in [−1, 1]; differences below 1e-6 are
float rounding)."""
EXACT_RANK_LIMIT = 50
"""Groups up to this size without ties get the exact Mann–Whitney distribution; larger or tied, the normal one."""


def mirror_rank_test(left, right) -> TestResult:
    """H_prior = ½ mean(left) + ½ mean(right) against 0, where ``left`` / ``right`` are the per-episode H of the
    left- and right-target episodes of one cell.

    No residual bias means the policy treats the two sides as mirrors: left-target H is distributed as minus
    right-target H. p: the two-sided Mann–Whitney rank test of ``left`` against ``−right`` (exact under that null,
    so it keeps its level far in the tail, where a family of 50 poses needs it; Welch's t there rejects ~1.5× too
    often on the bimodal H of a policy that picks a hand). Estimate and intervals: Welch's (:func:`contrast_test`).
    """
    left, right = np.asarray(left, dtype=np.float64), np.asarray(right, dtype=np.float64)
    left, right = left[np.isfinite(left)], right[np.isfinite(right)]
    welch = contrast_test([left, right], [0.5, 0.5])
    if not math.isfinite(welch.p_value):
        return welch
    # Ranks see any difference, however small: H values equal up to float rounding (the scripted expert's ±1 − ε
    # on both sides) would be "significantly" different, so they are ranked rounded to H_DECIMALS decimals.
    left, mirrored = np.round(left, H_DECIMALS), np.round(-right, H_DECIMALS)
    pooled = np.concatenate([left, mirrored])
    if np.all(pooled == pooled[0]):
        return TestResult(welch.estimate, welch.ci95, welch.ci90, 1.0, welch.n, welch.se, welch.df)
    exact = len(np.unique(pooled)) == len(pooled) and max(len(left), len(mirrored)) <= EXACT_RANK_LIMIT
    p = stats.mannwhitneyu(left, mirrored, method="exact" if exact else "asymptotic").pvalue
    return TestResult(welch.estimate, welch.ci95, welch.ci90, float(p), welch.n, welch.se, welch.df)


DEFAULT_PERMUTATIONS = 1000
DEFAULT_PERMUTATION_SEED = 0


def homogeneity_permutation_test(outcome, group, block, n_permutations: int = DEFAULT_PERMUTATIONS,
                                 seed: int = DEFAULT_PERMUTATION_SEED) -> TestResult:
    """Do the rates of a binary ``outcome`` differ between ``group``s? (Omnibus: no signed effect.)

    Statistic: Pearson's χ² of the groups × {0, 1} table. p = (1 + #{permuted χ² ≥ observed}) / (1 + B) (B = 1000), the
    outcomes permuted within each ``block`` (e.g. apple location × episode index: episodes that share a seed and
    placement), which keeps the test exact under "the group does not matter" whatever the counts or correlations
    within a block. ``estimate``: the standard deviation of the group rates (unweighted), in rate units;
    ``ci90``: the range of every group's 90 % Wald interval minus the pooled rate (for an equivalence margin).
    """
    outcome = np.asarray(outcome, dtype=np.float64)
    _, group = np.unique(np.asarray(group), return_inverse=True)
    _, block = np.unique(np.asarray(block), return_inverse=True)
    n_groups = int(group.max()) + 1 if len(group) else 0
    sizes = np.bincount(group, minlength=n_groups).astype(np.float64)
    rates = np.bincount(group, weights=outcome, minlength=n_groups) / np.maximum(sizes, 1)
    spread = float(np.std(rates)) if n_groups else math.nan
    # Equivalence: every group's 90 % (Wald) interval within the margin of the pooled rate.
    half = Z_90 * np.sqrt(rates * (1 - rates) / np.maximum(sizes, 1))
    pooled = float(outcome.mean()) if len(outcome) else math.nan
    ci90 = (float(np.min(rates - half)) - pooled, float(np.max(rates + half)) - pooled) if n_groups else None
    if n_groups < 2 or pooled in (0.0, 1.0) or not math.isfinite(pooled):
        return TestResult(spread, None, ci90, 1.0 if n_groups >= 2 else math.nan, len(outcome), df=n_groups - 1)
    order = np.argsort(block, kind="stable")
    outcome, group, block = outcome[order], group[order], block[order]
    rng = np.random.default_rng(seed)
    keys = block + rng.random((n_permutations, len(block)))
    permuted = outcome[np.argsort(keys, axis=1)]
    onehot = np.zeros((len(group), n_groups))
    onehot[np.arange(len(group)), group] = 1.0
    observed = _chi2(np.bincount(group, weights=outcome, minlength=n_groups), sizes, pooled)
    replicates = _chi2(permuted @ onehot, sizes, pooled)
    p = (1 + int(np.sum(replicates >= observed - 1e-9))) / (1 + n_permutations)
    return TestResult(spread, None, ci90, p, len(outcome), df=n_groups - 1)


def _chi2(successes: np.ndarray, sizes: np.ndarray, pooled: float) -> np.ndarray:
    """Pearson χ² of a groups × {0, 1} table with fixed margins (``successes``: (..., groups))."""
    expected = sizes * pooled
    return np.sum((successes - expected) ** 2 / (expected * (1 - pooled)), axis=-1)


def anscombe_arcsine(k, n) -> np.ndarray:
    """asin √((k + 3/8) / (n + 3/4)): a rate on a scale where its variance is ≈ 1 / (4n + 2) whatever the rate."""
    k, n = np.asarray(k, dtype=np.float64), np.asarray(n, dtype=np.float64)
    return np.arcsin(np.sqrt((k + 0.375) / (n + 0.75)))


def interaction_test(k: np.ndarray, n: np.ndarray) -> TestResult:
    """Row × column interaction of a (rows, columns) table of rates k/n (e.g. poses × policies), every cell filled.

    The rates are variance-stabilised (:func:`anscombe_arcsine`), fitted by weighted least squares with row and
    column effects only (weights 4n + 2); the weighted residual sum of squares is χ² with (R−1)(C−1) degrees of
    freedom when the column effect is the same in every row. ``estimate``: the root-mean-square residual, converted
    back to rate units at the pooled rate.
    """
    k, n = np.asarray(k, dtype=np.float64), np.asarray(n, dtype=np.float64)
    rows, cols = k.shape
    df = (rows - 1) * (cols - 1)
    if df < 1 or np.any(n < 1):
        return TestResult(math.nan, None, None, math.nan, int(n.sum()), df=max(df, 0))
    y, w = anscombe_arcsine(k, n).ravel(), (4 * n + 2).ravel()
    design = np.hstack([np.kron(np.eye(rows), np.ones((cols, 1))), np.kron(np.ones((rows, 1)), np.eye(cols))[:, 1:]])
    root = np.sqrt(w)
    beta, *_ = np.linalg.lstsq(design * root[:, None], y * root, rcond=None)
    residual = y - design @ beta
    statistic = float(np.sum(w * residual**2))
    pooled = float(k.sum() / n.sum())
    rms = float(np.sqrt(np.mean(residual**2))) * 2 * math.sqrt(max(pooled * (1 - pooled), 1e-12))
    return TestResult(rms, None, None, float(stats.chi2.sf(statistic, df)), int(n.sum()), df=df)
