"""The evidence behind the training-composition findings (the paper's "Effects of Auxiliary Data, Wrist
Observations, and Simulation Ratio"): which configurations' episodes enter which pre-specified test.

The configurations are the study's ``composition.configurations`` (Table II ID → policy). Every test uses the
main evaluation's episodes only (``main_episodes``) and pairs episode k of two configurations by pose, apple
location and episode index (they share seed and placement):

* ``auxiliary_natural_ratio`` — A1 → B1 → B2 → B3 (more auxiliary data, a falling natural sim ratio): the linear
  trend of success over that order, permuted within pose × location × episode index
  (:func:`handprior.metrics.trend.ordered_trend_test`), with the test-based interval of that p
  (:func:`handprior.metrics.significance.interval_from_p`); the paper's direction is a fall;
* ``sim_ratio_reweighting`` — B2 → D (the same data, the sim ratio reweighted to 45.5 %): paired success;
* ``wrist_zero_fill`` — B1 → C1 and D → E (wrist streams where recorded, zero-filled elsewhere): paired success;
* ``diagnostic_robustness`` — D → E: the paired success difference at the diagnostic poses minus that at the
  diversified poses, per pose (Welch t over the poses' mean differences, so a pose is the unit): "similar
  diversified-pose means can hide different diagnostic-pose robustness".

Nothing here reads files or draws, so the calibration (:mod:`handprior.report.composition_calibration`) runs
exactly this code.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from handprior.metrics.cells import DIVERSIFIED_POSES
from handprior.metrics.power import contrast_mde
from handprior.metrics.significance import contrast_test, interval_from_p
from handprior.metrics.trend import ordered_trend_test
from handprior.report.analyses import matched
from handprior.report.evidence import Episodes, Evidence, policy_comparisons
from handprior.report.study import Diversification

NATURAL_RATIO_ORDER = ("A1", "B1", "B2", "B3")
"""Configurations with ever more auxiliary data under natural sampling (sim ratio 100 → 45 → 9.4 → 4.6 % in the
paper)."""
REWEIGHTING = ("B2", "D")
ZERO_FILL = (("B1", "C1"), ("D", "E"))
HIDING = ("D", "E")
"""The pair whose diversified-pose means the paper found similar (74.4 %) and its overall success not (61.5 vs
72.4 %)."""


def _policies(e: Episodes, configurations) -> list[str | None]:
    composition = e.study.composition
    known = set(e.present_policies())
    names = [composition.policy(c) if composition else None for c in configurations]
    return [n if n in known else None for n in names]


def _labelled(e: Episodes, configurations) -> str:
    return " → ".join(f"{c}" if p == c else f"{c} ({p})" for c, p in zip(configurations, _policies(e, configurations))
                      if p)


def natural_ratio_trend(e: Episodes) -> list[Evidence]:
    policies = _policies(e, NATURAL_RATIO_ORDER)
    ranked = [(rank, p) for rank, p in enumerate(policies) if p]
    if len(ranked) < 3:
        return []
    chosen = np.zeros(len(e.labels), dtype=bool)
    rank = np.zeros(len(e.labels))
    for r, policy in ranked:
        mine = e.chosen(policy, episodes=e.main) & np.isfinite(e.labels.success)
        chosen |= mine
        rank[mine] = r
    labels = e.labels
    block = np.char.add(np.char.add(np.char.add(labels.pose, "|"), labels.apple_location), "|")
    block = np.char.add(block, labels.episode_index.astype(str))
    # Mantel's p comes from the permutation variance, its Wald interval from the binomial one: the interval is
    # the test-based one, so that it holds 0 exactly when p ≥ 0.05.
    result = interval_from_p(ordered_trend_test(labels.success[chosen], rank[chosen], block[chosen]))
    rates = ", ".join(f"{NATURAL_RATIO_ORDER[r]} {100 * labels.success[chosen & (rank == r)].mean():.0f}%"
                      for r, _ in ranked)
    detail = (f"{_labelled(e, NATURAL_RATIO_ORDER)}: success {rates}; linear trend "
              f"{100 * result.estimate:+.1f} points per step [{100 * result.ci95[0]:+.1f}, {100 * result.ci95[1]:+.1f}]"
              f" over {result.n} episodes")
    return [Evidence("auxiliary_natural_ratio", _labelled(e, NATURAL_RATIO_ORDER), [result], detail,
                     mde=lambda alpha: contrast_mde(result.se, result.df, alpha))]


def _pairs(e: Episodes, finding: str, pairs) -> list[Evidence]:
    named = [_policies(e, pair) for pair in pairs]
    kept = [(b, a) for b, a in named if b and a]
    if not kept:
        return []
    comparison = Diversification(before=tuple(b for b, _ in kept), after=tuple(a for _, a in kept))
    return policy_comparisons(e, finding, comparison, 1)


def diagnostic_hiding(e: Episodes) -> list[Evidence]:
    before, after = _policies(e, HIDING)
    if not (before and after):
        return []
    known = np.isfinite(e.labels.success)
    b, a = matched(e.labels, e.chosen(before, episodes=e.main) & known, e.chosen(after, episodes=e.main) & known)
    difference = e.labels.success[a] - e.labels.success[b]
    poses = e.labels.pose[b]
    per_pose = {s: float(difference[poses == s].mean()) for s in sorted(set(poses.tolist()))}
    diversified = np.array([d for s, d in per_pose.items() if s in DIVERSIFIED_POSES])
    diagnostic = np.array([d for s, d in per_pose.items() if s not in DIVERSIFIED_POSES])
    result = contrast_test([diagnostic, diversified], [1.0, -1.0])
    result = replace(result, n=len(b))  # n: the pairs behind the poses' means

    def mean(values: np.ndarray) -> str:
        return f"{100 * values.mean():+.1f}" if len(values) else "—"

    detail = (f"{_labelled(e, HIDING)}: paired success difference {mean(diversified)} points over "
              f"{len(diversified)} diversified poses, {mean(diagnostic)} points over {len(diagnostic)} diagnostic "
              f"poses; diagnostic − diversified {100 * result.estimate:+.1f} points over {len(b)} pairs")
    return [Evidence("diagnostic_robustness", _labelled(e, HIDING), [result], detail,
                     mde=lambda alpha: contrast_mde(result.se, result.df, alpha))]


def composition_evidence(e: Episodes) -> list[Evidence]:
    """Every composition finding's evidence, in report order (none without ``composition`` in the study)."""
    if e.study.composition is None:
        return []
    return [*natural_ratio_trend(e), *_pairs(e, "sim_ratio_reweighting", [REWEIGHTING]),
            *_pairs(e, "wrist_zero_fill", ZERO_FILL), *diagnostic_hiding(e)]
