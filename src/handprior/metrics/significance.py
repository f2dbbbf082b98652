"""Pre-specified tests for the study's findings: paired proportions, contrasts of group means, omnibus tests,
equivalence by interval inclusion, and Holm's family-wise correction.

Pure numpy/scipy over arrays, no I/O. Every test returns its estimate, a 95 % interval, a 90 % interval (the
two one-sided tests of an equivalence margin m at 5 % both reject exactly when the 90 % interval lies inside
(−m, m)), a two-sided p-value and its n. Two-sided at 5 % means at most 5 % of studies without an effect claim
one, in either direction. Every signed test's p and intervals come from one statistic, and they agree: p < 0.05
exactly when its 95 % interval excludes 0.

* :func:`paired_proportions` — matched binary outcomes (success, a hand's attempt): exact McNemar p and the exact
  interval of the paired difference that agrees with it.
* :func:`contrast_test` — Σ c_g · mean_g of independent groups: Welch's t with the Welch–Satterthwaite degrees of
  freedom.
* :func:`contrast_bootstrap_test` — Σ c_g · mean_g of independent groups with few, bimodal values (H_target over
  poses): Welch's studentised contrast, its bootstrap-t p and the intervals that invert that test;
  :func:`mirror_bootstrap_test`, H_prior of a cell, is its (½, ½) contrast.
* :func:`interval_from_p` — the test-based interval of an estimate whose p and se come from different variances.
* :func:`homogeneity_permutation_test` — do success rates differ between groups (poses)? χ² statistic, p from
  permutations within blocks (episodes that share a seed), so it is exact whatever the counts.
* :func:`interaction_test` — does the pose effect differ between policies? Weighted two-way additive fit of the
  variance-stabilised (Anscombe arcsine) rates; its residual sum of squares, p by a parametric bootstrap from the
  additive fit (the χ² reference is anti-conservative at a few episodes per cell).
* :func:`holm` — Holm's step-down adjusted p-values.
"""

from __future__ import annotations

import functools
import itertools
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

    p: exact McNemar (:func:`~handprior.metrics.paired.mcnemar_exact`), the binomial test of the direction of the
    D = b + c discordant pairs. The difference is (c − b)/n = δ · (2π − 1), δ = D/n the discordant share and π the
    share of discordant pairs that favour the treatment; its interval is the range of δ · (2π − 1) over the exact
    (Clopper–Pearson) intervals of π and of δ at the same level. The sign of that range is the sign of 2π − 1, so
    0 lies in the 95 % interval exactly when the exact McNemar p ≥ 0.05 (the doubled binomial tail at ½ is the
    Clopper–Pearson bound's), and the interval contains the estimate.
    """
    baseline, treatment = np.asarray(baseline, dtype=bool), np.asarray(treatment, dtype=bool)
    n = len(baseline)
    if n == 0:
        return TestResult(math.nan, (math.nan, math.nan), (math.nan, math.nan), math.nan, 0)
    test = mcnemar_exact(baseline, treatment)
    b, c = test.baseline_only, test.treatment_only
    estimate = (c - b) / n
    se = math.sqrt(max((b + c) / n - estimate**2, 0.0) / n)
    return TestResult(estimate=estimate, ci95=_paired_interval(b, c, n, 0.05), ci90=_paired_interval(b, c, n, 0.10),
                      p_value=test.p_value, n=n, se=se)


def clopper_pearson(k: int, n: int, alpha: float) -> tuple[float, float]:
    """The exact two-sided (1 − alpha) interval of a binomial rate k/n ([0, 1] when n = 0)."""
    if n == 0:
        return (0.0, 1.0)
    lo = 0.0 if k == 0 else float(special.betaincinv(k, n - k + 1, alpha / 2))
    hi = 1.0 if k == n else float(special.betaincinv(k + 1, n - k, 1 - alpha / 2))
    return (lo, hi)


def _paired_interval(b: int, c: int, n: int, alpha: float) -> tuple[float, float]:
    direction_lo, direction_hi = (2 * x - 1 for x in clopper_pearson(c, b + c, alpha))
    share_lo, share_hi = clopper_pearson(b + c, n, alpha)
    lo = direction_lo * (share_hi if direction_lo < 0 else share_lo)
    hi = direction_hi * (share_hi if direction_hi > 0 else share_lo)
    return (lo, hi)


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


MIRROR_RESAMPLES = 9999
"""Bootstrap resamples of :func:`mirror_bootstrap_test` (p resolution 1e-4: a Holm family of ~50 poses needs
p < 0.001 at its first step)."""
MIRROR_SEED = 0
H_RESOLUTION = 1e-6
"""A cell whose left-target H and minus right-target H all lie within this of each other is a mirror (p = 1): H
lies in [−1, 1], and below 1e-6 its differences are the score's float rounding (the scripted expert's ±1 − ε),
not an effect."""
_T_DECIMALS = 9
"""Resampled and observed t are compared rounded to this many decimals: equal draws of equal values give t equal
up to float summation order, and must count as ties."""


@functools.lru_cache(maxsize=64)
def _resample_counts(n: int, n_boot: int, seed: int) -> np.ndarray:
    """(B, n) multinomial counts of B bootstrap resamples of n values (each row sums to n): a resample's sum is
    ``counts @ values``, one matrix-vector product for all B (the same draws for every side of that size)."""
    return np.random.default_rng(seed).multinomial(n, np.full(n, 1.0 / n), size=n_boot).astype(np.float64)


def _resampled_mean_and_variance(values: np.ndarray, seed: int, n_boot: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sample variance of every bootstrap resample of ``values`` (centred first, for accuracy)."""
    n = len(values)
    counts = _resample_counts(n, n_boot, seed)
    centred = values - values.mean()
    mean = counts @ centred / n
    variance = np.maximum(counts @ centred**2 / n - mean**2, 0.0) * n / (n - 1)
    return mean + values.mean(), variance


def mirror_bootstrap_test(left, right, n_boot: int = MIRROR_RESAMPLES, seed: int = MIRROR_SEED) -> TestResult:
    """H_prior = ½ mean(left) + ½ mean(right) against 0, where ``left`` / ``right`` are the per-episode H of the
    left- and right-target episodes of one cell: :func:`contrast_bootstrap_test` with coefficients (½, ½).

    A test that pools left-target H with minus right-target H (a permutation or rank test of the mirror null)
    conditions on the pooled values and so also sees the small gap between the arms' modes (0.79 vs 0.77) — a
    difference of shape, not of mean; the bootstrap-t resamples each side within itself. A cell whose left H and
    minus right H all lie within :data:`H_RESOLUTION` of each other is a mirror (p = 1).
    """
    left, right = np.asarray(left, dtype=np.float64), np.asarray(right, dtype=np.float64)
    left, right = left[np.isfinite(left)], right[np.isfinite(right)]
    if len(left) >= 2 and len(right) >= 2 and np.ptp(np.concatenate([left, -right])) <= H_RESOLUTION:
        welch = contrast_test([left, right], [0.5, 0.5])
        return TestResult(welch.estimate, welch.ci95, welch.ci90, 1.0, welch.n, welch.se, welch.df)
    return contrast_bootstrap_test([left, right], [0.5, 0.5], n_boot, seed)


def contrast_bootstrap_test(groups: list[np.ndarray], coefficients, n_boot: int = MIRROR_RESAMPLES,
                            seed: int = MIRROR_SEED) -> TestResult:
    """L = Σ c_g · mean(groups[g]) against 0, the groups independent (H_prior of a cell, H_target over poses).

    The statistic is the one the finding reports, L, studentised by Welch's standard error: t = L / se (NaN
    values dropped; a group of fewer than two values makes the result NaN). Its null distribution is the
    bootstrap-t: each group is resampled within itself (B draws, group g with seed ``seed + g``), and
    t* = (L* − L) / se* — the spread of L under the groups' own shapes, whatever they are (bimodal by the arm that
    moves). Welch's t distribution assumes near-normal group means, which a few bimodal episodes are not: when the
    left-target episodes of a pose all fall in one arm's mode and the right-target ones in the other's, a group's
    variance collapses and |t| is large under the null (measured: target_responsiveness claimed in 9 % of mirror
    studies of the full demo's design, 5.5 % from the one-pose checkpoints at 4 episodes a side). Resamples whose
    se* collapses give large |t*| as well, which keeps the bootstrap conservative far in the tail (measured:
    :mod:`tests.test_verdicts`). p = (1 + #{|t*| ≥ |t|}) / (1 + B). The intervals are L ± q · se, q the bootstrap
    critical |t*| at that level: 0 lies in the 95 % interval exactly when p ≥ 0.05, and the 90 % interval is the
    equivalence test's.
    """
    values = [np.asarray(g, dtype=np.float64) for g in groups]
    values = [v[np.isfinite(v)] for v in values]
    c = np.asarray(coefficients, dtype=np.float64)
    welch = contrast_test(values, c)
    if not math.isfinite(welch.p_value):
        return welch
    estimate, se = welch.estimate, welch.se
    shift = np.zeros(int(n_boot))
    variance = np.zeros(int(n_boot))
    for g, (v, weight) in enumerate(zip(values, c)):
        mean, var = _resampled_mean_and_variance(v, int(seed) + g, int(n_boot))
        shift += weight * (mean - v.mean())
        variance += weight**2 * var / len(v)
    se_star = np.sqrt(variance)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_star = np.where(se_star > 0, shift / se_star, np.where(np.abs(shift) > 1e-12, np.inf, 0.0))
        t_obs = abs(estimate) / se if se > 0 else (math.inf if estimate != 0 else 0.0)
    t_star, t_obs = np.round(np.abs(t_star), _T_DECIMALS), round(t_obs, _T_DECIMALS)
    p = (1 + int(np.sum(t_star >= t_obs))) / (1 + len(t_star))
    ascending = np.sort(t_star)
    ci95 = _inverted(estimate, se, ascending, 0.05, p)
    ci90 = _inverted(estimate, se, ascending, 0.10, p)
    return TestResult(estimate, ci95, ci90, p, welch.n, se, welch.df)


def _inverted(estimate: float, se: float, ascending: np.ndarray, alpha: float, p: float) -> tuple[float, float]:
    """estimate ± q · se, q the critical |t*| at two-sided level ``alpha``: with p = (1 + #{|t*| ≥ |t|}) / (1 + B),
    p < alpha exactly when |t| > q = the (K + 1)-th largest |t*|, K the largest count below alpha (1 + B) − 1. The
    rule at the end only absorbs float rounding at |t| = q."""
    b = len(ascending)
    k = math.ceil(alpha * (1 + b) - 1) - 1
    half = float(ascending[b - k - 1]) * se if 0 <= k < b else math.inf
    if p < alpha:
        half = min(half, abs(estimate) * (1 - 1e-12))
    else:
        half = max(half, abs(estimate))
    return (estimate - half, estimate + half)


def interval_from_p(result: TestResult) -> TestResult:
    """The test-based intervals of a normal-theory estimate whose p comes from another variance than its se
    (Altman & Bland 2011): se = |estimate| / z_p with z_p = Φ⁻¹(1 − p/2), so 0 lies in the 95 % interval exactly
    when p ≥ 0.05. Without an effect (estimate 0, or p = 1) the result's own intervals are kept."""
    p, estimate = result.p_value, result.estimate
    if not (math.isfinite(p) and math.isfinite(estimate)) or estimate == 0 or p >= 1:
        return result
    z = float(stats.norm.isf(p / 2))
    if not math.isfinite(z) or z <= 0:
        return result
    se = abs(estimate) / z
    return TestResult(estimate, (estimate - Z_95 * se, estimate + Z_95 * se),
                      (estimate - Z_90 * se, estimate + Z_90 * se), p, result.n, result.se, result.df)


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
    permuted = outcome[_within_block_orders(block.astype(np.int64).tobytes(), n_permutations, seed)]
    onehot = np.zeros((len(group), n_groups))
    onehot[np.arange(len(group)), group] = 1.0
    observed = _chi2(np.bincount(group, weights=outcome, minlength=n_groups), sizes, pooled)
    replicates = _chi2(permuted @ onehot, sizes, pooled)
    p = (1 + int(np.sum(replicates >= observed - 1e-9))) / (1 + n_permutations)
    return TestResult(spread, None, ci90, p, len(outcome), df=n_groups - 1)


@functools.lru_cache(maxsize=8)
def _within_block_orders(sorted_blocks: bytes, n_permutations: int, seed: int) -> np.ndarray:
    """(B, n) positions, each row a uniform shuffle within every block of the sorted block codes (the integer part
    of the key orders the blocks, the random fraction shuffles within one); cached, since a report (and the
    calibration) asks for the same blocks again and again."""
    block = np.frombuffer(sorted_blocks, dtype=np.int64)
    rng = np.random.default_rng(seed)
    return np.argsort(block + rng.random((n_permutations, len(block))), axis=1)


def _chi2(successes: np.ndarray, sizes: np.ndarray, pooled: float) -> np.ndarray:
    """Pearson χ² of a groups × {0, 1} table with fixed margins (``successes``: (..., groups))."""
    expected = sizes * pooled
    return np.sum((successes - expected) ** 2 / (expected * (1 - pooled)), axis=-1)


def anscombe_arcsine(k, n) -> np.ndarray:
    """asin √((k + 3/8) / (n + 3/4)): a rate on a scale where its variance is ≈ 1 / (4n + 2) whatever the rate."""
    k, n = np.asarray(k, dtype=np.float64), np.asarray(n, dtype=np.float64)
    return np.arcsin(np.sqrt((k + 0.375) / (n + 0.75)))


INTERACTION_RESAMPLES = 999
INTERACTION_SEED = 0


def interaction_test(k: np.ndarray, n: np.ndarray, n_boot: int = INTERACTION_RESAMPLES,
                     seed: int = INTERACTION_SEED) -> TestResult:
    """Row × column interaction of a (rows, columns) table of rates k/n (e.g. poses × policies), every cell filled.

    The rates are variance-stabilised (:func:`anscombe_arcsine`), fitted by weighted least squares with row and
    column effects only (weights 4n + 2); the statistic is the weighted residual sum of squares. Its χ² reference
    with (R−1)(C−1) degrees of freedom assumes each transformed rate's variance is 1 / (4n + 2); at a few episodes
    per cell (the demo's 12 per checkpoint × pose, 17 checkpoints) the true variance of the discrete transform at
    rates near ½ is larger, and the χ² test claims in ~7 % of null tables (measured: tests/test_verdicts.py). So p
    comes from a parametric bootstrap of the same statistic under the null model: B tables drawn cell by cell as
    Binomial(n, p̂), p̂ the rate whose transformed count has the additive fit's value as its expectation
    (:func:`_rate_with_mean_transform`), p = (1 + #{T* ≥ T}) / (1 + B). The
    cells are drawn independently; episodes that share a seed across the columns (same pose, location and index)
    are positively correlated in a real study, which shrinks the interaction's variance, so this errs
    conservative. ``estimate``: the root-mean-square residual, converted back to rate units at the pooled rate;
    ``df``: (R−1)(C−1) (for the MDE's χ² approximation). Omnibus: no signed effect, no interval.
    """
    k, n = np.asarray(k, dtype=np.float64), np.asarray(n, dtype=np.float64)
    rows, cols = k.shape
    df = (rows - 1) * (cols - 1)
    if df < 1 or np.any(n < 1):
        return TestResult(math.nan, None, None, math.nan, int(n.sum()), df=max(df, 0))
    w = (4 * n + 2).ravel()
    design = np.hstack([np.kron(np.eye(rows), np.ones((cols, 1))), np.kron(np.ones((rows, 1)), np.eye(cols))[:, 1:]])
    root = np.sqrt(w)
    # The weights depend on n only, so one residual-maker matrix serves the observed and every resampled table.
    hat = design @ np.linalg.pinv(design * root[:, None]) * root[None, :]
    residual_maker = np.eye(len(w)) - hat
    y = anscombe_arcsine(k, n).ravel()
    residual = residual_maker @ y
    statistic = float(np.sum(w * residual**2))
    flat_n = n.ravel()
    p_null = _rate_with_mean_transform(hat @ y, flat_n)
    drawn = np.random.default_rng(seed).binomial(flat_n.astype(np.int64), p_null, size=(int(n_boot), len(w)))
    replicates = np.sum(w * (anscombe_arcsine(drawn, flat_n) @ residual_maker.T) ** 2, axis=1)
    p = (1 + int(np.sum(replicates >= statistic - 1e-9))) / (1 + int(n_boot))
    pooled = float(k.sum() / n.sum())
    rms = float(np.sqrt(np.mean(residual**2))) * 2 * math.sqrt(max(pooled * (1 - pooled), 1e-12))
    return TestResult(rms, None, None, p, int(n.sum()), df=df)


def _rate_with_mean_transform(target: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Per cell, the rate p at which E[anscombe_arcsine(K, n)], K ~ Binomial(n, p), equals ``target`` (clipped to
    the transform's range). Not sin²(target): the transform's mean is biased at a few episodes (at n = 12 and
    p = 0.058, sin² of the mean transform is ≈ 0.07), and a bootstrap from a biased rate has the wrong spread."""
    grid = np.linspace(0.0, 1.0, 2001)
    out = np.empty(len(target))
    for size in np.unique(n):
        counts = np.arange(int(size) + 1)
        mean = stats.binom.pmf(counts[None, :], int(size), grid[:, None]) @ anscombe_arcsine(counts, size)
        at = n == size
        out[at] = np.interp(target[at], mean, grid)
    return out


@dataclass(frozen=True)
class RankCorrelationTest:
    """Spearman's ρ and a one-sided permutation p (the smallest attainable p is ``p_min``)."""

    rho: float
    p: float
    p_min: float
    n: int


def spearman_exact_test(x, y) -> RankCorrelationTest:
    """ρ(x, y) > 0, p exact over every permutation of ``y`` (n! of them: for a handful of points)."""
    rx, ry = stats.rankdata(x), stats.rankdata(y)
    n = len(rx)
    observed = float(np.corrcoef(rx, ry)[0, 1])
    null = np.array([np.corrcoef(rx, ry[list(p)])[0, 1] for p in itertools.permutations(range(n))])
    return RankCorrelationTest(observed, float(np.mean(null >= observed - 1e-12)), 1 / math.factorial(n), n)


def spearman_permutation_test(x, y, n_permutations: int, seed: int = 0) -> RankCorrelationTest:
    """ρ(x, y) < 0 (ties averaged), p = (1 + #{ρ* ≤ ρ}) / (1 + B) over B random permutations of ``y``."""
    zx, zy = (_standardized(stats.rankdata(v)) for v in (x, y))
    observed = float(np.mean(zx * zy))  # Pearson's r of the ranks: Spearman's ρ with ties averaged
    order = np.argsort(np.random.default_rng(seed).random((n_permutations, len(zy))), axis=1)
    null = (zy[order] * zx).mean(axis=1)
    p = (1 + int(np.sum(null <= observed + 1e-12))) / (1 + n_permutations)
    return RankCorrelationTest(observed, p, 1 / (1 + n_permutations), len(zy))


def _standardized(x: np.ndarray) -> np.ndarray:
    return (x - x.mean()) / x.std()
