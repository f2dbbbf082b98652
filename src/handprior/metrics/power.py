"""Power, sample size and minimum detectable effect (MDE) of the tests in :mod:`.significance`.

All at a two-sided level α (default 5 %; a family of m tests corrected by Holm needs α/m for its first step, so
pass ``alpha / m`` to plan for the worst case) and power 1 − β (default 80 %).

* Paired success or hand-attempt difference (exact McNemar): :func:`mcnemar_power` is exact — the sum over the
  number of discordant pairs of the probability that the exact binomial test rejects. The pair members are
  assumed independent given their rates (p₁₀ = p_b (1 − p_t), p₀₁ = (1 − p_b) p_t), the worst case for a
  paired design: positively correlated pairs (shared seeds) need fewer.
* Unpaired success difference: the two-proportion test on Cohen's h = 2 asin √p_t − 2 asin √p_b.
* A contrast of mean H (H_prior of a cell, or the difference of two cells' H_prior): Welch's t, MDE = (t_{1−α/2}
  + t_{1−β}) · se.
* An omnibus homogeneity χ² over S groups: the noncentral χ²(S − 1, λ = N · sd² / (p̄ (1 − p̄))).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from handprior.errors import InputError

# scipy is imported in the functions that use it: the CLI imports this module for its option defaults at every
# start-up, and scipy.stats and scipy.optimize take 0.5 s to import.

DEFAULT_ALPHA = 0.05
DEFAULT_POWER = 0.80
DEFAULT_H_SD = 0.38
"""Per-episode H standard deviation within a cell × apple side assumed when none is given: a policy that picks
either hand at random, with H ≈ ±0.35 by hand and 0.15 of noise (the calibration's episode model)."""


@lru_cache(maxsize=64)
def _mcnemar_rejections(n: int, alpha: float) -> np.ndarray:
    """(n+1, n+1) boolean: for m discordant pairs (row), does b = column (≤ m) reject at ``alpha``?"""
    from scipy import stats
    m = np.arange(n + 1)[:, None]
    b = np.arange(n + 1)[None, :]
    tail = stats.binom.cdf(np.minimum(b, m - b), m, 0.5)
    return (b <= m) & (np.minimum(1.0, 2 * tail) < alpha)


def mcnemar_power(n: int, p10: float, p01: float, alpha: float = DEFAULT_ALPHA) -> float:
    """Exact power of the two-sided exact McNemar test with n pairs; p10 (p01): probability that only the
    baseline (only the treatment) has the outcome."""
    from scipy import stats
    psi = p10 + p01
    if n < 1 or psi <= 0:
        return 0.0
    m = np.arange(n + 1)
    reject = _mcnemar_rejections(int(n), float(alpha))
    within = stats.binom.pmf(np.arange(n + 1)[None, :], m[:, None], p10 / psi) * reject
    return float(stats.binom.pmf(m, n, psi) @ within.sum(axis=1))


def independent_pair_rates(baseline: float, treatment: float) -> tuple[float, float]:
    """(p10, p01) of pairs whose members succeed independently with the given rates."""
    return baseline * (1 - treatment), (1 - baseline) * treatment


def paired_power(n: int, baseline: float, difference: float, alpha: float = DEFAULT_ALPHA) -> float:
    """Exact McNemar power for a paired difference of rates (treatment = baseline + difference)."""
    return mcnemar_power(n, *independent_pair_rates(baseline, baseline + difference), alpha)


def _treatment_rate(baseline: float, difference: float) -> float:
    treatment = baseline + difference
    if not (0 <= baseline <= 1 and 0 <= treatment <= 1) or difference == 0:
        raise InputError(f"baseline {baseline} and baseline + difference {treatment} must be rates in [0, 1], "
                         "and the difference non-zero")
    return treatment


def paired_sample_size(difference: float, baseline: float, alpha: float = DEFAULT_ALPHA,
                       power: float = DEFAULT_POWER, limit: int = 5000) -> int | None:
    """Smallest number of pairs whose exact power reaches ``power`` (``None``: not within ``limit``)."""
    from scipy import stats
    treatment = _treatment_rate(baseline, difference)
    p10, p01 = independent_pair_rates(baseline, treatment)
    psi = p10 + p01
    za, zb = stats.norm.ppf(1 - alpha / 2), stats.norm.ppf(power)
    guess = (za * math.sqrt(psi) + zb * math.sqrt(max(psi - difference**2, 0.0))) ** 2 / difference**2
    n = max(1, int(0.7 * guess))
    while n <= limit:
        if mcnemar_power(n, p10, p01, alpha) >= power:
            return n
        n += 1
    return None


def paired_mde(n: int, baseline: float, direction: int = 1, alpha: float = DEFAULT_ALPHA,
               power: float = DEFAULT_POWER) -> float | None:
    """The smallest |difference| in ``direction`` (+1: the treatment rate higher) detectable with ``power`` by
    n pairs at this baseline rate; ``None`` when no reachable rate is detectable."""
    room = (1 - baseline) if direction > 0 else baseline
    if n < 1 or room <= 0 or paired_power(n, baseline, direction * room, alpha) < power:
        return None
    lo, hi = 0.0, room
    for _ in range(14):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if paired_power(n, baseline, direction * mid, alpha) >= power else (mid, hi)
    return hi


def cohens_h(baseline: float, treatment: float) -> float:
    return 2 * math.asin(math.sqrt(treatment)) - 2 * math.asin(math.sqrt(baseline))


def unpaired_sample_size(difference: float, baseline: float, alpha: float = DEFAULT_ALPHA,
                         power: float = DEFAULT_POWER) -> int:
    """Episodes per group for two independent groups (two-proportion test on Cohen's h: 2 asin √p̂ has variance
    1/n per group, so the difference has 2/n)."""
    from scipy import stats
    treatment = _treatment_rate(baseline, difference)
    h = abs(cohens_h(baseline, treatment))
    return math.ceil(2 * ((stats.norm.ppf(1 - alpha / 2) + stats.norm.ppf(power)) / h) ** 2)


def contrast_mde(se: float, df: float, alpha: float = DEFAULT_ALPHA, power: float = DEFAULT_POWER) -> float:
    """MDE of a Welch t contrast with standard error ``se``."""
    from scipy import stats
    if not (math.isfinite(se) and df > 0):
        return math.nan
    return float((stats.t.ppf(1 - alpha / 2, df) + stats.t.ppf(power, df)) * se)


def h_sample_size(difference: float, sd: float, against_zero: bool = False, alpha: float = DEFAULT_ALPHA,
                  power: float = DEFAULT_POWER) -> int:
    """Episodes per apple side (left and right) of each cell to detect an H_prior difference.

    ``against_zero``: one cell's H_prior against 0 (se = sd / √(2n)); otherwise two cells' H_prior against each
    other (se = sd / √n). ``sd``: the standard deviation of per-episode H within a cell × apple side.
    """
    if not (math.isfinite(difference) and 0 < difference <= 2):
        raise InputError(f"--h-difference {difference:g}: an H_prior difference lies in (0, 2] (H_prior is in "
                         "[-1, 1]); give its size, e.g. 0.10")
    if not (math.isfinite(sd) and sd > 0):
        raise InputError(f"--h-sd {sd:g}: the per-episode H sd must be a positive number")
    groups = 2 if against_zero else 4
    for n in range(2, 100_000):
        se = sd / math.sqrt(2 * n) if against_zero else sd / math.sqrt(n)
        if contrast_mde(se, groups * (n - 1), alpha, power) <= abs(difference):
            return n
    raise InputError("no sample size up to 100000 episodes reaches that power")


def omnibus_mde(n_total: int, n_groups: int, pooled: float, alpha: float = DEFAULT_ALPHA,
                power: float = DEFAULT_POWER) -> float:
    """The standard deviation of group rates that a homogeneity χ² over ``n_groups`` equal groups of
    ``n_total`` episodes in all detects with ``power``."""
    from scipy import optimize, stats
    df = n_groups - 1
    if df < 1 or n_total < 1:
        return math.nan
    pooled = min(max(pooled, 0.05), 0.95) if math.isfinite(pooled) else 0.5
    critical = stats.chi2.ppf(1 - alpha, df)
    lam = optimize.brentq(lambda x: stats.ncx2.sf(critical, df, x) - power, 1e-6, 1e4)
    return math.sqrt(lam * pooled * (1 - pooled) / n_total)


@dataclass(frozen=True)
class Plan:
    """How many episodes a comparison needs.

    Attributes:
        units: what the test counts (pairs, episodes per group, episodes per apple side).
        needed: that many in all, at the given level and power.
        per_pose_side: episodes per pose × apple side (``needed`` spread over the poses and sides compared).
        power: the exact (paired) or approximate power at ``needed``.
        assumptions: what the computation assumes, in words.
    """

    units: str
    needed: int
    per_pose_side: int
    power: float
    assumptions: str


def plan_success(difference: float, baseline: float, paired: bool = True, poses: int = 1, sides: int = 2,
                 alpha: float = DEFAULT_ALPHA, power: float = DEFAULT_POWER) -> Plan:
    """Episodes to detect a success difference (after − before = ``difference``) from ``baseline``."""
    if paired:
        n = paired_sample_size(difference, baseline, alpha, power)
        if n is None:
            raise InputError("more than 5000 pairs would be needed")
        return Plan("pairs (episode k of both conditions)", n, math.ceil(n / (poses * sides)),
                    paired_power(n, baseline, difference, alpha),
                    f"exact McNemar, two-sided α = {alpha:g}; the members of a pair succeed independently (the worst "
                    "case: pairs that share a seed are usually positively correlated and need fewer)")
    n = unpaired_sample_size(difference, baseline, alpha, power)
    return Plan("episodes per group", n, math.ceil(n / (poses * sides)), power,
                f"two-proportion test on Cohen's h (normal approximation), two-sided α = {alpha:g}")


def plan_h(difference: float, sd: float, against_zero: bool = False, alpha: float = DEFAULT_ALPHA,
           power: float = DEFAULT_POWER) -> Plan:
    """Episodes per apple side (left and right) of each cell to detect an H_prior difference (or H_prior ≠ 0)."""
    n = h_sample_size(difference, sd, against_zero, alpha, power)
    what = "one cell's H_prior against 0" if against_zero else "two cells' H_prior against each other"
    return Plan("episodes per apple side and cell", n, n, power,
                f"Welch t of {what}, two-sided α = {alpha:g}; per-episode H sd {sd:g} within a cell × apple side")


def interaction_mde(total_weight: float, df: int, pooled: float, alpha: float = DEFAULT_ALPHA,
                    power: float = DEFAULT_POWER) -> float:
    """The RMS interaction (rate units, at the pooled rate) that the arcsine interaction χ² with ``df`` degrees of
    freedom detects with ``power``: λ = Σw · δ_y², δ_rate ≈ 2 √(p̄(1−p̄)) · δ_y (Σw: the fit's total weight)."""
    from scipy import optimize, stats
    if df < 1 or total_weight <= 0:
        return math.nan
    pooled = min(max(pooled, 0.05), 0.95) if math.isfinite(pooled) else 0.5
    critical = stats.chi2.ppf(1 - alpha, df)
    lam = optimize.brentq(lambda x: stats.ncx2.sf(critical, df, x) - power, 1e-6, 1e5)
    return 2 * math.sqrt(pooled * (1 - pooled)) * math.sqrt(lam / total_weight)


DEFAULT_BETWEEN_CHECKPOINT_SD = 0.05
"""Between-checkpoint SD of a success rate (5 points) assumed until a study measures one (the report's recipe
findings print the measured one): issue 27 saw checkpoint differences of this size between two trainings that
differed only in float rounding."""

DEFAULT_POSE_SD = 0.10
"""SD of a checkpoint's success at one pose beyond its overall offset (10 points, the recipe calibration's world):
a checkpoint mean over P poses carries pose_sd² / P of it. Leaving it out made ``plan --seeds`` put K = 4 enough for
the paper's wrist benefit at the full demo's sizes, where the calibration measured 75 % power."""


def recipe_power(k: int, episodes: int, difference: float, baseline: float,
                 between_sd: float = DEFAULT_BETWEEN_CHECKPOINT_SD, alpha: float = DEFAULT_ALPHA, *,
                 pose_sd: float = DEFAULT_POSE_SD, poses: int = 1) -> float:
    """Power of the recipe test (t on K checkpoint means per recipe, df 2K − 2: Student's, which Welch's
    approximates at equal K) for a success difference between two recipes, each checkpoint evaluated on
    ``episodes`` episodes spread over ``poses`` poses: a checkpoint mean varies by between_sd² + pose_sd²/poses +
    p̄(1 − p̄)/episodes."""
    from scipy import stats
    if k < 2 or episodes < 1:
        return 0.0
    mean = min(max(baseline + difference / 2, 0.0), 1.0)
    variance = between_sd**2 + pose_sd**2 / poses + mean * (1 - mean) / episodes
    df = 2 * k - 2
    ncp = abs(difference) / math.sqrt(2 * variance / k)
    critical = stats.t.ppf(1 - alpha / 2, df)
    result = float(stats.nct.sf(critical, df, ncp) + stats.nct.cdf(-critical, df, ncp))
    # scipy's noncentral t returns NaN far in the tail (ncp ≫ critical): the power there is 1.
    return result if math.isfinite(result) else float(ncp > critical)


@dataclass(frozen=True)
class SeedPlan:
    """Per number of checkpoints K per recipe: the episodes per checkpoint that reach the power (``None``: no
    number of episodes does, since the between-checkpoint SD alone is too large at that K)."""

    k: int
    episodes: int | None
    power: float


def plan_seeds(difference: float, baseline: float, max_k: int, between_sd: float = DEFAULT_BETWEEN_CHECKPOINT_SD,
               alpha: float = DEFAULT_ALPHA, power: float = DEFAULT_POWER, limit: int = 100_000, *,
               pose_sd: float = DEFAULT_POSE_SD, poses: int = 1) -> list[SeedPlan]:
    """For K = 1 … ``max_k``: the episodes per checkpoint the recipe test needs for ``power`` (bisection on the
    episodes: the power rises with them)."""
    _treatment_rate(baseline, difference)
    for flag, sd in (("--between-sd", between_sd), ("--pose-sd", pose_sd)):
        if not (math.isfinite(sd) and sd >= 0):
            raise InputError(f"{flag} {sd:g}: a checkpoint SD must be a number ≥ 0")

    def at(k: int, episodes: int) -> float:
        return recipe_power(k, episodes, difference, baseline, between_sd, alpha, pose_sd=pose_sd, poses=poses)

    out = [SeedPlan(1, None, 0.0)]
    for k in range(2, max_k + 1):
        if at(k, limit) < power:
            out.append(SeedPlan(k, None, at(k, limit)))
            continue
        lo, hi = 0, limit
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if at(k, mid) >= power else (mid, hi)
        out.append(SeedPlan(k, hi, at(k, hi)))
    return out


def seeds_needed(episodes: int, difference: float, baseline: float, between_sd: float = DEFAULT_BETWEEN_CHECKPOINT_SD,
                 alpha: float = DEFAULT_ALPHA, power: float = DEFAULT_POWER, max_k: int = 50, *,
                 pose_sd: float = DEFAULT_POSE_SD, poses: int = 1) -> int | None:
    """The fewest checkpoints per recipe at which ``episodes`` per checkpoint reach ``power`` (``None``: above
    ``max_k``)."""
    difference = math.copysign(min(abs(difference), 1.0), difference) if difference else difference
    return next((k for k in range(2, max_k + 1)
                 if recipe_power(k, episodes, difference, baseline, between_sd, alpha, pose_sd=pose_sd,
                                 poses=poses) >= power), None)
