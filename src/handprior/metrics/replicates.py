"""Tests whose unit is the trained checkpoint: claims about a training recipe from K independently trained
checkpoints per recipe.

A recipe finding summarises each checkpoint by one number over the episodes every compared checkpoint shares
(its success rate, its H_prior) and compares the recipes' checkpoint means. :func:`checkpoint_contrast` tests
L = Σ c_g · mean_g over groups of checkpoint values by a t test: Student's (pooled variance, df = Σ (K_g − 1)) when
every group has the same K — with equal group sizes the t statistic is Welch's and Student's t keeps its level
under unequal variances, while Welch's df, estimated from K = 3 values a side, is noisy and costs power (measured:
0.65 against Student's 0.75 for a 15-point difference at K = 3, SD 5 points) —, Welch's (Welch–Satterthwaite df)
when the K differ, and when some group has one checkpoint, Student's with the replicated groups' pooled variance
standing in for all. p and both intervals come from that one t, so they agree.

Why a t test and not a permutation of checkpoint labels: the permutation's p has a floor, 2 / C(K_a + K_b, K_a) for
two recipes (:func:`permutation_floor`): 0.33 at K = 2 per recipe, 0.10 at K = 3, 0.029 at K = 4, 0.0079 at K = 5, so
it cannot claim anything at 5 % below K = 4. The t test's p has no floor (it falls towards 0 as the checkpoints
agree), but with few df it needs a large t: the two-sided 5 % critical t is 4.30 at K = 2 per recipe (df 2), 2.78
at K = 3 (df 4), 2.45 at K = 4 (df 6), 2.31 at K = 5 (df 8) (Student's df; Welch's can be lower, down to K − 1).

Also: the between-checkpoint SD (the SD of the checkpoint values beyond their sampling noise) and the 95 %
prediction interval of the effect one new training run per recipe would show.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import special

from handprior.metrics.significance import TestResult, contrast_test


@dataclass(frozen=True)
class ReplicateTest:
    """A contrast of checkpoint means.

    Attributes:
        test: L, its intervals and p (``n``: the number of checkpoints).
        between_sd: the checkpoints' SD beyond their own sampling noise (pooled over the groups; NaN with no
            replicated group).
        prediction: 95 % prediction interval of L for one new checkpoint per group.
        method: the test in words.
    """

    test: TestResult
    between_sd: float
    prediction: tuple[float, float]
    method: str


def permutation_floor(k_a: int, k_b: int) -> float:
    """The smallest two-sided p a permutation of checkpoint labels between two recipes can reach."""
    return min(1.0, 2 / math.comb(k_a + k_b, k_a))


def checkpoint_contrast(values: list, coefficients, sampling_variance: list | None = None) -> ReplicateTest:
    """L = Σ c_g · mean(values[g]) (``values[g]``: the checkpoint summaries of group g) against 0.

    ``sampling_variance[g]``: per checkpoint, the variance of its summary from its episodes alone (for the
    between-checkpoint SD; ``None``: taken as 0)."""
    groups = [np.asarray(v, dtype=np.float64) for v in values]
    c = np.asarray(coefficients, dtype=np.float64)
    k = np.array([len(g) for g in groups], dtype=np.float64)
    noise = [np.zeros(len(g)) if sampling_variance is None else np.asarray(sampling_variance[i], dtype=np.float64)
             for i, g in enumerate(groups)]
    replicated = [i for i, g in enumerate(groups) if len(g) >= 2]
    nan = (math.nan, math.nan)
    if not replicated:
        return ReplicateTest(TestResult(math.nan, nan, nan, math.nan, int(k.sum())), math.nan, nan,
                             "no recipe has two checkpoints")
    df_pooled = float(sum(k[i] - 1 for i in replicated))
    pooled = float(sum((k[i] - 1) * groups[i].var(ddof=1) for i in replicated) / df_pooled)
    mean_noise = float(np.mean(np.concatenate([noise[i] for i in replicated])))
    between = math.sqrt(max(pooled - mean_noise, 0.0))
    if len(replicated) == len(groups) and len(set(k.tolist())) > 1:
        test = contrast_test(groups, c)
        method = "Welch t on checkpoint means"
        variances = np.array([g.var(ddof=1) for g in groups])
    else:
        estimate = float(c @ np.array([g.mean() for g in groups]))
        se = math.sqrt(pooled * float(np.sum(c**2 / k)))
        test = _t_result(estimate, se, df_pooled, int(k.sum()))
        method = ("Student t on checkpoint means, pooled variance" if len(replicated) == len(groups) else
                  "Student t on checkpoint means, the replicated recipes' pooled variance standing in for all")
        variances = np.full(len(groups), pooled)
    test = TestResult(test.estimate, test.ci95, test.ci90, test.p_value, int(k.sum()), test.se, test.df)
    if not math.isfinite(test.se):
        return ReplicateTest(test, between, nan, method)
    spread = math.sqrt(float(np.sum(c**2 * variances)) + test.se**2)
    t95 = float(special.stdtrit(test.df, 0.975)) if math.isfinite(test.df) else 1.959963984540054
    return ReplicateTest(test, between, (test.estimate - t95 * spread, test.estimate + t95 * spread), method)


def _t_result(estimate: float, se: float, df: float, n: int) -> TestResult:
    if se <= 0:
        p = 1.0 if estimate == 0 else 0.0
        return TestResult(estimate, (estimate, estimate), (estimate, estimate), p, n, 0.0, math.inf)
    t95, t90 = special.stdtrit(df, 0.975), special.stdtrit(df, 0.95)
    return TestResult(estimate, (estimate - t95 * se, estimate + t95 * se), (estimate - t90 * se, estimate + t90 * se),
                      float(2 * special.stdtr(df, -abs(estimate) / se)), n, se, df)
