"""The report's analyses: the metrics' cells regrouped for the paper's figures and tables, and the paired tests.

Every statistic comes from :mod:`handprior.metrics` (Wilson intervals of :class:`~handprior.metrics.rates.Rate`,
``match_pairs``, ``mcnemar_exact``, ``paired_difference``, ``masked_distances``, ``distance_curve``); what this
module adds is which cells and episodes are put side by side. Pairs are matched episodes: same pose, apple
location and episode index (episode k of every cell shares its seed and placement), within the selections the
caller makes (same policy for an intervention or a mask; two policies for before/after comparisons).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from handprior.errors import InputError
from handprior.metrics.cells import CellStats, EpisodeLabels, MetricsResult, common_indices
from handprior.metrics.paired import McNemarResult, PairedDifference, match_pairs, mcnemar_exact, paired_difference
from handprior.metrics.rates import Rate
from handprior.metrics.representation import distance_curve, masked_distances
from handprior.report.runs import EpisodeRepresentations, RunRecords
from handprior.vocabulary import (
    APPLE_LOCATIONS,
    HAND_ATTEMPTS,
    NO_CONDITION,
    OK,
    REPRESENTATION_NAMES,
    WRIST_MASK_CONDITIONS,
    WRIST_MASKS,
)

MEASURES = {
    "right_hand_left_target": ("right", "left"),
    "left_hand_right_target": ("left", "right"),
}
"""Hand-attempt measure → (hand, apple side), as in the paper's intervention tables."""
MASK_CONDITIONS = (NO_CONDITION, *WRIST_MASK_CONDITIONS)
SWAP_SOURCE_MARK = "<-"
"""Swap poses are named ``<base>+swap[R3,R5]<-<source>`` (``handprior.interventions.pose_swap``)."""


def pooled(rates: list[Rate]) -> Rate:
    """One rate over the episodes of several cells."""
    return Rate(k=int(sum(int(r.k) for r in rates)), n=int(sum(int(r.n) for r in rates)))


class Cells:
    """The metrics' cells and pose-group summaries, looked up by key."""

    def __init__(self, result: MetricsResult, pose_order: list[str]):
        self.stats = {(c.policy, c.pose, c.condition): c.stats for c in result.cells}
        self.groups = {(g.policy, g.condition, g.group): g for g in result.groups}
        known = {pose for _, pose, _ in self.stats}
        self.pose_order = [p for p in pose_order if p in known] + sorted(known - set(pose_order))

    def policies(self, condition: str = NO_CONDITION) -> list[str]:
        return sorted({p for p, _, c in self.stats if c == condition})

    def poses(self, condition: str = NO_CONDITION) -> list[str]:
        present = {s for _, s, c in self.stats if c == condition}
        return [p for p in self.pose_order if p in present]

    def get(self, policy: str, pose: str, condition: str = NO_CONDITION) -> CellStats | None:
        return self.stats.get((policy, pose, condition))

    def intervention_conditions(self) -> list[str]:
        """Pose-intervention conditions: everything but the full observation and the wrist masks."""
        return sorted({c for _, _, c in self.stats} - set(MASK_CONDITIONS))


# --- paired tests ----------------------------------------------------------------------------------------------


def select(labels: EpisodeLabels, policy: str | None = None, pose: str | None = None,
           condition: str | None = None) -> np.ndarray:
    """Ok episodes of the given policy, pose and condition (``None``: any)."""
    chosen = labels.ok.copy()
    for column, value in ((labels.policy, policy), (labels.pose, pose), (labels.condition, condition)):
        if value is not None:
            chosen &= column == value
    return chosen


def paired_test(labels: EpisodeLabels, baseline: np.ndarray, treatment: np.ndarray,
                outcome: np.ndarray) -> McNemarResult | None:
    """Exact McNemar test of ``outcome`` between the selected baseline and treatment episodes; ``None`` without
    a pair."""
    b, t = matched(labels, baseline, treatment)
    return mcnemar_exact(outcome[b], outcome[t]) if len(b) else None


def paired_success_difference(labels: EpisodeLabels, baseline: np.ndarray,
                              treatment: np.ndarray) -> PairedDifference | None:
    """Mean paired difference of success (treatment − baseline) with its bootstrap interval over pairs."""
    b, t = matched(labels, baseline, treatment)
    return paired_difference(labels.success[b], labels.success[t]) if len(b) else None


def matched(labels: EpisodeLabels, baseline: np.ndarray, treatment: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Episode indices of the pairs: selected baseline and treatment episodes with the same pose, apple location
    and episode index."""
    b, t = np.flatnonzero(baseline), np.flatnonzero(treatment)
    try:
        ib, it = match_pairs(_pair_keys(labels, b), _pair_keys(labels, t))
    except ValueError:
        i = (b if _repeats(labels, b) else t)[0]
        raise InputError(f"episodes of policy {str(labels.policy[i])!r}, pose {str(labels.pose[i])!r}, condition "
                         f"{str(labels.condition[i])!r} repeat an (apple location, episode index): is a run given "
                         "twice, or do two runs use the same policy name?") from None
    return b[ib], t[it]


def _pair_keys(labels: EpisodeLabels, index: np.ndarray) -> list[np.ndarray]:
    return [labels.pose[index], labels.apple_location[index], labels.episode_index[index]]


def _repeats(labels: EpisodeLabels, index: np.ndarray) -> bool:
    keys = list(zip(*(column.tolist() for column in _pair_keys(labels, index))))
    return len(set(keys)) < len(keys)


def success_known(labels: EpisodeLabels) -> np.ndarray:
    return np.isfinite(labels.success)


def hand_outcome(labels: EpisodeLabels, measure: str) -> tuple[np.ndarray, np.ndarray]:
    """``(eligible, outcome)`` of a hand-attempt measure: episodes at its apple side in which a hand attempted,
    and whether that hand was the measure's hand (the metrics' denominator and numerator)."""
    hand, side = MEASURES[measure]
    eligible = (labels.apple_location == side) & np.isin(labels.hand, HAND_ATTEMPTS)
    return eligible, labels.hand == hand


# --- success and hand-prior matrices ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SuccessMatrix:
    """Fig. 2a: success per (pose, policy), the average row (per policy: the metrics' "all" group, which weighs
    every pose the same), the average column (per pose: pooled over the policies' episodes) and the overall rate
    (the policies' "all" groups pooled)."""

    poses: list[str]
    policies: list[str]
    cells: dict[tuple[str, str], Rate]
    pose_average: dict[str, Rate]
    policy_average: dict[str, Rate]
    overall: Rate


def success_matrix(cells: Cells, poses: list[str] | None = None, policies: list[str] | None = None) -> SuccessMatrix:
    """The matrix of ``poses`` × ``policies`` (default: every full-observation pose and policy)."""
    poses = cells.poses() if poses is None else poses
    policies = cells.policies() if policies is None else policies
    rates = {(s, p): cells.get(p, s).success for s in poses for p in policies if cells.get(p, s) is not None}
    policy_average = {p: cells.groups[(p, NO_CONDITION, "all")].stats.success for p in policies}
    return SuccessMatrix(
        poses=poses,
        policies=policies,
        cells=rates,
        pose_average={s: pooled([r for (pose, _), r in rates.items() if pose == s]) for s in poses},
        policy_average=policy_average,
        overall=pooled(list(policy_average.values())),
    )


def score_matrix(cells: Cells, field: str) -> np.ndarray:
    """(poses, policies) of a cell statistic (``h_prior`` or ``h_target``), NaN where no cell."""
    poses, policies = cells.poses(), cells.policies()
    return np.array([[getattr(cells.get(p, s), field) if cells.get(p, s) else np.nan for p in policies]
                     for s in poses]).reshape(len(poses), len(policies))


# --- interventions ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class InterventionRow:
    """One row of an intervention table: the hand-attempt measure of (policy, base pose, condition).

    ``condition`` is ``none`` for the base pose's own row; ``test`` compares the row with it (pairs of the
    measure's eligible episodes); ``measure`` follows the sign of the base pose's H_prior.
    """

    policy: str
    base: str
    condition: str
    source: str | None
    measure: str
    rate: Rate
    test: McNemarResult | None
    control: bool


def bias_measure(baseline: CellStats | None) -> str:
    """The measure that shows a base pose's residual bias: the left-hand rate on right-target episodes when its
    H_prior is negative (left-handed), else the right-hand rate on left-target episodes (the paper's default)."""
    if baseline is not None and baseline.h_prior < 0:
        return "left_hand_right_target"
    return "right_hand_left_target"


def measured_rate(stats: CellStats | None, measure: str) -> Rate:
    if stats is None:
        return Rate(k=0, n=0)
    return stats.right_hand_left_target if measure == "right_hand_left_target" else stats.left_hand_right_target


def swap_source(condition: str) -> str | None:
    """The source pose named in a swap condition (``base+swap[R3,R5]<-source``), else ``None``."""
    head, mark, source = condition.rpartition(SWAP_SOURCE_MARK)
    return source if mark and head else None


def intervention_rows(cells: Cells, labels: EpisodeLabels, controls: frozenset[str] = frozenset()) -> list[InterventionRow]:
    """Per (policy, base pose) that ran pose interventions: the base pose's row, then one row per intervention."""
    conditions = cells.intervention_conditions()
    units = sorted({(p, s) for p, s, c in cells.stats if c in conditions})
    rows = []
    for policy, base in units:
        baseline = cells.get(policy, base)
        measure = bias_measure(baseline)
        eligible, outcome = hand_outcome(labels, measure)
        rows.append(InterventionRow(policy, base, NO_CONDITION, None, measure, measured_rate(baseline, measure),
                                    None, False))
        for condition in conditions:
            stats = cells.get(policy, base, condition)
            if stats is None:
                continue
            test = paired_test(labels, select(labels, policy, base, NO_CONDITION) & eligible,
                               select(labels, policy, base, condition) & eligible, outcome)
            rows.append(InterventionRow(policy, base, condition, swap_source(condition), measure,
                                        measured_rate(stats, measure), test, condition in controls))
    return rows


@dataclass(frozen=True)
class TransferRow:
    """One policy's row of the cross-policy table: an intervention's measure before and after the swap."""

    original: InterventionRow
    after: InterventionRow


def transfer_rows(rows: list[InterventionRow]) -> list[TransferRow]:
    """The same intervention across policies, grouped by intervention."""
    baselines = {(r.policy, r.base): r for r in rows if r.condition == NO_CONDITION}
    swaps = sorted((r for r in rows if r.condition != NO_CONDITION), key=lambda r: (r.condition, r.policy))
    return [TransferRow(baselines[(r.policy, r.base)], r) for r in swaps]


# --- wrist masks -----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MaskRow:
    """Success and hand rates of (policy, pose) under one mask condition, with paired tests against the full
    observation: ``test`` on success, ``hand_test`` on the pose's bias measure (see :func:`bias_measure`)."""

    policy: str
    pose: str
    condition: str
    stats: CellStats
    measure: str
    test: McNemarResult | None
    hand_test: McNemarResult | None


def mask_rows(cells: Cells, labels: EpisodeLabels) -> list[MaskRow]:
    units = sorted({(p, s) for p, s, c in cells.stats if c in WRIST_MASK_CONDITIONS})
    known, won = success_known(labels), labels.success == 1
    rows = []
    for policy, pose in units:
        measure = bias_measure(cells.get(policy, pose))
        eligible, outcome = hand_outcome(labels, measure)
        baseline = select(labels, policy, pose, NO_CONDITION)
        for condition in MASK_CONDITIONS:
            stats = cells.get(policy, pose, condition)
            if stats is None:
                continue
            treatment = select(labels, policy, pose, condition)
            tests = (None, None) if condition == NO_CONDITION else (
                paired_test(labels, baseline & known, treatment & known, won),
                paired_test(labels, baseline & eligible, treatment & eligible, outcome))
            rows.append(MaskRow(policy, pose, condition, stats, measure, *tests))
    return rows


@dataclass(frozen=True)
class DistanceCurve:
    """Mean cosine distance between full and wrist-masked representations at each query step ``t``."""

    policy: str
    pose: str
    mask: str
    location: str
    name: str
    t: np.ndarray
    mean: np.ndarray
    n: np.ndarray


def distance_curves(episodes: list[EpisodeRepresentations]) -> list[DistanceCurve]:
    """Fig. 6: per (policy, pose), mask, apple location and representation name."""
    curves = []
    units = sorted({(e.policy, e.pose) for e in episodes})
    for policy, pose in units:
        unit = [e for e in episodes if (e.policy, e.pose) == (policy, pose)]
        location = np.array([e.apple_location for e in unit])
        for name in REPRESENTATION_NAMES:
            rows = [(i, e, np.flatnonzero(e.name == name)) for i, e in enumerate(unit)]
            rows = [(i, e, r) for i, e, r in rows if len(r)]
            if not rows:
                continue
            d = masked_distances(
                episode=np.concatenate([np.full(len(r), i) for i, _, r in rows]),
                t=np.concatenate([e.t[r] for _, e, r in rows]),
                mask=np.concatenate([e.mask[r] for _, e, r in rows]),
                values=np.stack([e.values[j] for _, e, r in rows for j in r]),
            )
            for mask in WRIST_MASKS:
                for side in APPLE_LOCATIONS:
                    chosen = (d.mask == mask) & (location[d.episode] == side)
                    if chosen.any():
                        t, mean, n = distance_curve(d.t[chosen], d.distance[chosen])
                        curves.append(DistanceCurve(policy, pose, mask, side, name, t, mean, n))
    return curves


def mean_distance(curve: DistanceCurve) -> float:
    """The curve's mean over all its queries (each query weighted by its number of episodes)."""
    return float(np.sum(curve.mean * curve.n) / np.sum(curve.n)) if np.sum(curve.n) else float("nan")


# --- before / after --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PoseComparison:
    pose: str
    before: Rate
    after: Rate
    test: McNemarResult | None


@dataclass(frozen=True)
class Comparison:
    """Success of policy ``before`` against ``after`` at each pose (every episode of its cells, and a paired test)
    and pooled over the poses (the episode indices every cell has, :func:`~handprior.metrics.cells.common_indices`),
    with a paired test."""

    before: str
    after: str
    per_pose: list[PoseComparison]
    before_mean: Rate
    after_mean: Rate
    test: McNemarResult | None
    difference: PairedDifference | None


def compare_policies(cells: Cells, labels: EpisodeLabels, before: str, after: str,
                     poses: list[str] | None = None) -> Comparison:
    """``poses``: default every pose both policies were evaluated on (full observation)."""
    if poses is None:
        poses = [s for s in cells.poses() if cells.get(before, s) and cells.get(after, s)]
    known = success_known(labels)
    won = labels.success == 1

    def episodes(policy: str, pose: str | None = None) -> np.ndarray:
        chosen = select(labels, policy, pose, NO_CONDITION) & known
        return chosen if pose is not None else chosen & np.isin(labels.pose, poses)

    per_pose = [
        PoseComparison(pose, _success(cells, before, pose), _success(cells, after, pose),
                       paired_test(labels, episodes(before, pose), episodes(after, pose), won))
        for pose in poses
    ]
    every_before, every_after = episodes(before), episodes(after)
    common = common_indices(labels, every_before | every_after)
    pooled_before, pooled_after = every_before & common, every_after & common
    return Comparison(
        before=before,
        after=after,
        per_pose=per_pose,
        before_mean=Rate(k=int(won[pooled_before].sum()), n=int(pooled_before.sum())),
        after_mean=Rate(k=int(won[pooled_after].sum()), n=int(pooled_after.sum())),
        test=paired_test(labels, pooled_before, pooled_after, won),
        difference=paired_success_difference(labels, pooled_before, pooled_after),
    )


def _success(cells: Cells, policy: str, pose: str) -> Rate:
    stats = cells.get(policy, pose)
    return stats.success if stats is not None else Rate(k=0, n=0)


# --- failure stages --------------------------------------------------------------------------------------------


def stage_counts(runs: list[RunRecords]) -> dict[str, Counter]:
    """Per policy: how many ok full-observation episodes ended at each stage."""
    counts: dict[str, Counter] = {}
    for run in runs:
        for e in run.episodes:
            if e.status == OK and e.condition == NO_CONDITION and e.stage:
                counts.setdefault(e.policy, Counter())[e.stage] += 1
    return dict(sorted(counts.items()))


def status_counts(runs: list[RunRecords]) -> dict[str, Counter]:
    """Per policy: episodes by status (every condition), so faults are visible next to the results."""
    counts: dict[str, Counter] = {}
    for run in runs:
        for e in run.episodes:
            counts.setdefault(e.policy, Counter())[e.status] += 1
    return dict(sorted(counts.items()))
