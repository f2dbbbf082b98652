"""The evidence behind each pre-specified finding: which episodes enter which test (:mod:`handprior.metrics`).

Input is per-episode: the metrics' :class:`~handprior.metrics.cells.EpisodeLabels` and HandPriorScore H (NaN where
the episode is not scored), and the study file. Nothing here reads files or draws, so the calibration benchmark
runs exactly this code on simulated studies. Pairs are matched episodes (same pose, apple location and episode
index: episode k of every cell shares its seed and placement). Where the study names episode ranges, a pose
chosen from the data is tested on its confirmation episodes only (:mod:`handprior.report.study`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from handprior.vocabulary import NO_CONDITION, WRIST_MASK_CONDITIONS
from handprior.metrics.cells import EpisodeLabels
from handprior.metrics.power import contrast_mde, interaction_mde, omnibus_mde, paired_mde
from handprior.metrics.significance import (
    TestResult,
    contrast_test,
    homogeneity_permutation_test,
    interaction_test,
    mirror_rank_test,
    paired_proportions,
)
from handprior.report.analyses import MEASURES, hand_outcome, matched, select
from handprior.report.study import EpisodeRange, Study, in_range

MASK_CONDITION = {condition.rsplit("_", 1)[1]: condition for condition in WRIST_MASK_CONDITIONS}
"""Wrist mask (``left`` / ``right`` / ``both``) → its condition name."""
PAPER_BIAS_POSE = "teleop_default"
"""The pose at which the paper found its strongest residual right-hand bias."""


@dataclass(frozen=True)
class Evidence:
    """The tests behind one finding about one ``subject`` (a policy, a pair of policies, a policy at a pose).

    ``tests`` usually holds one test; ``residual_bias`` holds one per pose (``labels`` names them). ``mde`` maps
    the test's significance level to its minimum detectable effect (computed once the family is known).
    """

    id: str
    subject: str
    tests: list[TestResult]
    detail: str
    labels: list[str] = field(default_factory=list)
    mde: Callable[[float], float | None] | None = None


@dataclass(frozen=True)
class Episodes:
    """The per-episode inputs of the findings."""

    labels: EpisodeLabels
    h: np.ndarray
    study: Study

    def chosen(self, policy: str | None = None, pose: str | None = None, condition: str | None = NO_CONDITION,
               episodes: EpisodeRange | None = None) -> np.ndarray:
        return select(self.labels, policy, pose, condition) & in_range(self.labels.episode_index, episodes)

    @property
    def main(self) -> EpisodeRange | None:
        return self.study.main_episodes

    def policies(self) -> list[str]:
        return sorted(set(self.labels.policy[self.chosen()].tolist()))

    def poses(self, policy: str | None = None) -> list[str]:
        return sorted(set(self.labels.pose[self.chosen(policy, episodes=self.main)].tolist()))


# --- success over poses ----------------------------------------------------------------------------------------


def pose_dependence(e: Episodes) -> list[Evidence]:
    out = []
    known = np.isfinite(e.labels.success)
    for policy in e.policies():
        chosen = e.chosen(policy, episodes=e.main) & known
        poses = e.labels.pose[chosen]
        if len(set(poses.tolist())) < 2:
            continue
        success = e.labels.success[chosen]
        # Episodes that share a seed and placement: same apple location and episode index.
        block = np.char.add(np.char.add(e.labels.apple_location[chosen], "|"),
                            e.labels.episode_index[chosen].astype(str))
        result = homogeneity_permutation_test(success, poses, block)
        names = sorted(set(poses.tolist()))
        rates = {s: float(success[poses == s].mean()) for s in names}
        pooled = float(success.mean())
        worst, best = min(names, key=rates.get), max(names, key=rates.get)
        detail = (f"{policy}: success {_pct(rates[worst])} at {worst} to {_pct(rates[best])} at {best} over "
                  f"{len(names)} poses (SD across poses {100 * result.estimate:.1f} points, {result.n} episodes)")
        out.append(Evidence("pose_dependence", policy, [result], detail,
                            mde=partial(omnibus_mde, result.n, len(names), pooled)))
    return out


def pose_policy_interaction(e: Episodes) -> list[Evidence]:
    # The policies of the all-pose evaluation (a policy evaluated at one probe pose has no pose effect to compare).
    coverage = {p: set(e.poses(p)) for p in e.policies()}
    widest = max((len(poses) for poses in coverage.values()), default=0)
    policies = [p for p, poses in coverage.items() if len(poses) == widest]
    known = np.isfinite(e.labels.success)
    common = sorted(set.intersection(*(coverage[p] for p in policies))) if policies else []
    if len(policies) < 2 or len(common) < 2:
        return []
    k = np.zeros((len(common), len(policies)))
    n = np.zeros_like(k)
    for j, policy in enumerate(policies):
        for i, pose in enumerate(common):
            chosen = e.chosen(policy, pose, episodes=e.main) & known
            k[i, j], n[i, j] = e.labels.success[chosen].sum(), chosen.sum()
    result = interaction_test(k, n)
    detail = (f"{len(common)} poses × {len(policies)} policies ({', '.join(policies)}): RMS interaction "
              f"{100 * result.estimate:.1f} points over {result.n} episodes (χ², {result.df:g} df)")
    pooled = float(k.sum() / n.sum())
    return [Evidence("pose_policy_interaction", "all policies", [result], detail,
                     mde=partial(interaction_mde, float(np.sum(4 * n + 2)), int(result.df), pooled))]


# --- hand prior --------------------------------------------------------------------------------------------------


def _h_at(e: Episodes, policy: str, pose: str, side: str, episodes: EpisodeRange | None) -> np.ndarray:
    chosen = e.chosen(policy, pose, episodes=episodes) & (e.labels.apple_location == side)
    values = e.h[chosen]
    return values[np.isfinite(values)]


def h_prior_test(e: Episodes, policy: str, pose: str, episodes: EpisodeRange | None) -> TestResult:
    """H_prior = ½ μ_left + ½ μ_right of one cell (:func:`~handprior.metrics.significance.mirror_rank_test`)."""
    return mirror_rank_test(_h_at(e, policy, pose, "left", episodes), _h_at(e, policy, pose, "right", episodes))


def _contrast_mde(result: TestResult) -> Callable[[float], float]:
    return lambda alpha: contrast_mde(result.se, result.df, alpha)


def residual_bias(e: Episodes) -> list[Evidence]:
    out = []
    for policy in e.policies():
        poses = e.poses(policy)
        tests = [h_prior_test(e, policy, pose, e.main) for pose in poses]
        kept = [(p, t) for p, t in zip(poses, tests) if math.isfinite(t.p_value)]
        if not kept:
            continue
        strongest = max(kept, key=lambda pt: abs(pt[1].estimate))
        detail = (f"{policy}: {len(kept)} poses tested; strongest |H_prior| at {strongest[0]}, "
                  f"{_signed(strongest[1])}")
        out.append(Evidence("residual_bias", policy, [t for _, t in kept], detail, [p for p, _ in kept],
                            mde=_contrast_mde(max((t for _, t in kept), key=lambda t: t.se))))
    return out


def teleop_default_bias(e: Episodes) -> list[Evidence]:
    out = []
    for policy in e.policies():
        if PAPER_BIAS_POSE not in e.poses(policy):
            continue
        result = h_prior_test(e, policy, PAPER_BIAS_POSE, e.main)
        out.append(Evidence("teleop_default_bias", policy, [result],
                            f"{policy}: H_prior at {PAPER_BIAS_POSE} = {_signed(result)}", mde=_contrast_mde(result)))
    return out


def target_responsiveness(e: Episodes) -> list[Evidence]:
    out = []
    for policy in e.policies():
        groups, weights = [], []
        poses = [s for s in e.poses(policy) if all(len(_h_at(e, policy, s, side, e.main)) for side in
                                                   ("left", "right"))]
        for pose in poses:
            for side, sign in (("left", -1.0), ("right", 1.0)):
                groups.append(_h_at(e, policy, pose, side, e.main))
                weights.append(sign / (2 * len(poses)))
        if not poses:
            continue
        result = contrast_test(groups, weights)
        out.append(Evidence("target_responsiveness", policy, [result],
                            f"{policy}: H_target over {len(poses)} poses = {_signed(result)}",
                            mde=_contrast_mde(result)))
    return out


# --- paired comparisons ----------------------------------------------------------------------------------------


def _paired(e: Episodes, baseline: np.ndarray, treatment: np.ndarray, outcome: np.ndarray,
            direction: int) -> tuple[TestResult, Callable[[float], float | None]]:
    b, t = matched(e.labels, baseline, treatment)
    result = paired_proportions(outcome[b], outcome[t])
    rate = float(np.mean(outcome[b])) if len(b) else math.nan
    return result, (lambda alpha: paired_mde(result.n, rate, direction, alpha) if result.n else None)


def _success_comparison(e: Episodes, finding: str, before: str, after: str, poses, episodes: EpisodeRange | None,
                        direction: int) -> Evidence:
    known = np.isfinite(e.labels.success)
    where = np.isin(e.labels.pose, list(poses))
    result, mde = _paired(e, e.chosen(before, episodes=episodes) & known & where,
                          e.chosen(after, episodes=episodes) & known & where, e.labels.success == 1, direction)
    place = f"at {poses[0]}" if len(poses) == 1 else f"over {len(poses)} poses"
    return Evidence(finding, f"{before} → {after}", [result],
                    f"{before} → {after} {place}{_range_text(episodes)}: paired success difference "
                    f"{_points(result)} over {result.n} pairs", mde=mde)


def policy_comparisons(e: Episodes, finding: str, comparison, direction: int) -> list[Evidence]:
    """``diversification`` / ``wrist``: ``before[i]`` against ``after[i]`` over the poses both ran."""
    if comparison is None:
        return []
    out = []
    for before, after in zip(comparison.before, comparison.after):
        poses = list(comparison.poses or sorted(set(e.poses(before)) & set(e.poses(after))))
        if poses:
            out.append(_success_comparison(e, finding, before, after, poses, e.main, direction))
    return out


def augmentation(e: Episodes) -> list[Evidence]:
    a = e.study.augmentation
    if a is None:
        return []
    out = [_success_comparison(e, "augmentation", a.before, a.after, [a.pose], a.confirmation_episodes, 1)]
    if a.selection_episodes:
        chosen = e.chosen(a.before, a.pose, episodes=a.selection_episodes) & np.isfinite(e.labels.success)
        k, n = int(e.labels.success[chosen].sum()), int(chosen.sum())
        out.append(Evidence("selection_episodes", f"{a.before} at {a.pose}", [],
                            f"{a.before} at {a.pose}, the episodes that chose this pose as the weakest"
                            f"{_range_text(a.selection_episodes)}: success {k}/{n}"))
    return out


def bias_hand_measure(e: Episodes, policy: str, pose: str, episodes: EpisodeRange | None) -> str:
    """The measure that shows a pose's residual bias, from the sign of its H_prior on ``episodes`` (left-handed:
    the left-hand rate on right-target episodes; else the paper's right-hand rate on left-target episodes)."""
    result = h_prior_test(e, policy, pose, episodes)
    if math.isfinite(result.estimate) and result.estimate < 0:
        return "left_hand_right_target"
    return "right_hand_left_target"


def _hand_comparison(e: Episodes, finding: str, policy: str, pose: str, baseline: str, treatment: str,
                     measure: str, episodes: EpisodeRange | None, direction: int) -> Evidence:
    eligible, outcome = hand_outcome(e.labels, measure)
    result, mde = _paired(e, e.chosen(policy, pose, baseline, episodes) & eligible,
                          e.chosen(policy, pose, treatment, episodes) & eligible, outcome, direction)
    hand, side = MEASURES[measure]
    return Evidence(finding, f"{policy} at {pose}", [result],
                    f"{policy} at {pose}{_range_text(episodes)}: {hand}-hand rate on {side}-target episodes, "
                    f"{treatment} − {baseline} = {_points(result)} over {result.n} pairs", mde=mde)


def swaps(e: Episodes) -> list[Evidence]:
    s = e.study.swap
    if s is None:
        return []
    out = []
    recorded = e.labels.condition == s.intervention
    for policy in sorted(set(e.labels.policy[recorded].tolist())):
        if s.policy and policy != s.policy:
            continue
        base = s.base or str(e.labels.pose[recorded & (e.labels.policy == policy)][0])
        measure = bias_hand_measure(e, policy, base, s.selection_episodes)
        conf = s.confirmation_episodes
        out.append(_hand_comparison(e, "swap_intervention", policy, base, NO_CONDITION, s.intervention, measure,
                                    conf, -1))
        if s.control:
            out.append(_hand_comparison(e, "swap_contrast", policy, base, s.control, s.intervention, measure, conf, -1))
        if s.reverse and s.source:
            out.append(_hand_comparison(e, "swap_reverse", policy, s.source, NO_CONDITION, s.reverse, measure,
                                        conf, 1))
        if s.selection_episodes:
            out.append(_selection_rate(e, policy, base, measure, s.selection_episodes))
    return out


def _selection_rate(e: Episodes, policy: str, pose: str, measure: str, episodes: EpisodeRange) -> Evidence:
    eligible, outcome = hand_outcome(e.labels, measure)
    chosen = e.chosen(policy, pose, episodes=episodes) & eligible
    hand, side = MEASURES[measure]
    k, n = int(outcome[chosen].sum()), int(chosen.sum())
    return Evidence("selection_episodes", f"{policy} at {pose}", [],
                    f"{policy} at {pose}, the episodes that chose this pose{_range_text(episodes)}: {hand}-hand rate "
                    f"on {side}-target episodes {k}/{n}, H_prior {_signed(h_prior_test(e, policy, pose, episodes))}")


def masks(e: Episodes) -> list[Evidence]:
    ranges = e.study.wrist_masks
    selection = ranges.selection_episodes if ranges else None
    conf = ranges.confirmation_episodes if ranges else None
    out = []
    both = MASK_CONDITION["both"]
    masked = e.labels.condition == both
    units = sorted({(p, s) for p, s in zip(e.labels.policy[masked].tolist(), e.labels.pose[masked].tolist())})
    known = np.isfinite(e.labels.success)
    for policy, pose in units:
        result, mde = _paired(e, e.chosen(policy, pose, NO_CONDITION, conf) & known,
                              e.chosen(policy, pose, both, conf) & known, e.labels.success == 1, -1)
        out.append(Evidence("wrist_mask_both_success", f"{policy} at {pose}", [result],
                            f"{policy} at {pose}{_range_text(conf)}: success, {both} − none = "
                            f"{_points(result)} over {result.n} pairs", mde=mde))
        measure = bias_hand_measure(e, policy, pose, selection)
        same_side = MASK_CONDITION[MEASURES[measure][0]]
        if np.any(e.chosen(policy, pose, same_side)):
            out.append(_hand_comparison(e, "wrist_mask_same_side", policy, pose, NO_CONDITION, same_side, measure,
                                        conf, -1))
    return out


def collect(e: Episodes) -> list[Evidence]:
    """Every tested finding's evidence, in report order."""
    return [*pose_dependence(e), *pose_policy_interaction(e), *residual_bias(e), *teleop_default_bias(e),
            *target_responsiveness(e), *policy_comparisons(e, "diversification", e.study.diversification, 1),
            *augmentation(e), *policy_comparisons(e, "wrist_benefit", e.study.wrist, 1), *swaps(e), *masks(e)]


# --- numbers in text -------------------------------------------------------------------------------------------


def _pct(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{100 * x:.0f}%"


def _signed(result: TestResult) -> str:
    if not math.isfinite(result.estimate):
        return "— (too few episodes)"
    lo, hi = result.ci95
    return f"{result.estimate:+.3f} [{lo:+.2f}, {hi:+.2f}]"


def _points(result: TestResult) -> str:
    if not math.isfinite(result.estimate):
        return "— (no pairs)"
    lo, hi = result.ci95
    return f"{100 * result.estimate:+.1f} pts [{100 * lo:+.1f}, {100 * hi:+.1f}]"


def _range_text(episodes: EpisodeRange | None) -> str:
    return "" if episodes is None else f" (episodes {episodes[0]}–{episodes[1] - 1})"
