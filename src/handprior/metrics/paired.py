"""Paired comparison of an intervention with its baseline on matched episodes.

Episode k of every cell shares its seed and object placement, so an intervention episode is matched to the
baseline episode with the same key (seed, pose, apple location — or whatever columns the caller passes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Sequence

import numpy as np

from handprior.metrics.bootstrap import DEFAULT_N_BOOT, DEFAULT_SEED, percentile_interval, resample_stratum_means
from handprior.metrics.grouping import group_codes


def match_pairs(
    baseline_keys: Sequence[np.ndarray], treatment_keys: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(ib, it)`` of baseline and treatment rows with equal key tuples, in key order.

    Each key must occur at most once per side (``ValueError`` otherwise); unmatched rows are dropped.
    """
    n_baseline = len(baseline_keys[0])
    columns = [np.concatenate([np.asarray(b), np.asarray(t)]) for b, t in zip(baseline_keys, treatment_keys)]
    codes, _ = group_codes(columns)
    baseline_codes, treatment_codes = codes[:n_baseline], codes[n_baseline:]
    for side, side_codes in (("baseline", baseline_codes), ("treatment", treatment_codes)):
        if len(np.unique(side_codes)) != len(side_codes):
            raise ValueError(f"the {side} episodes repeat a matching key; pairs must be unique")
    _, ib, it = np.intersect1d(baseline_codes, treatment_codes, assume_unique=True, return_indices=True)
    return ib, it


@dataclass(frozen=True)
class McNemarResult:
    """Exact McNemar test on matched binary outcomes.

    Attributes:
        n_pairs: matched pairs.
        baseline_only: b, pairs where only the baseline episode has the outcome.
        treatment_only: c, pairs where only the treatment episode has it.
        p_value: two-sided exact p = min(1, 2 · P[Bin(b + c, ½) ≤ min(b, c)]); 1 when b + c = 0.
    """

    n_pairs: int
    baseline_only: int
    treatment_only: int
    p_value: float


def mcnemar_exact(baseline: np.ndarray, treatment: np.ndarray) -> McNemarResult:
    """Exact (binomial) McNemar test on paired booleans ``baseline[i]``, ``treatment[i]``."""
    baseline = np.asarray(baseline, dtype=bool)
    treatment = np.asarray(treatment, dtype=bool)
    if baseline.shape != treatment.shape:
        raise ValueError("baseline and treatment outcomes must be paired (same length)")
    b = int(np.sum(baseline & ~treatment))
    c = int(np.sum(~baseline & treatment))
    discordant = b + c
    tail = Fraction(sum(math.comb(discordant, i) for i in range(min(b, c) + 1)), 2**discordant)
    return McNemarResult(
        n_pairs=len(baseline), baseline_only=b, treatment_only=c, p_value=float(min(Fraction(1), 2 * tail))
    )


@dataclass(frozen=True)
class PairedDifference:
    """Mean paired difference d̄ = mean(treatment − baseline) with a bootstrap 95 % interval over pairs."""

    mean: float
    ci95: tuple[float, float]
    n_pairs: int


def paired_difference(
    baseline: np.ndarray, treatment: np.ndarray, n_boot: int = DEFAULT_N_BOOT, seed: int = DEFAULT_SEED
) -> PairedDifference:
    """Paired difference of a per-episode score (e.g. H^(T)); pairs with a NaN on either side are dropped."""
    d = np.asarray(treatment, dtype=np.float64) - np.asarray(baseline, dtype=np.float64)
    d = d[np.isfinite(d)]
    replicates = resample_stratum_means(d, np.zeros(len(d), dtype=np.int64), 1, n_boot, np.random.default_rng(seed))
    lo, hi = percentile_interval(replicates[:, 0])
    return PairedDifference(mean=float(d.mean()) if len(d) else math.nan, ci95=(float(lo), float(hi)), n_pairs=len(d))
