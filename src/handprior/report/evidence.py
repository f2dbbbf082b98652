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

from handprior.metrics.cells import EpisodeLabels, SigmaPool
from handprior.metrics.hand_modes import activity_bias_without_hand_bias
from handprior.metrics.power import contrast_mde, interaction_mde, omnibus_mde, paired_mde
from handprior.metrics.significance import (
    TestResult,
    contrast_bootstrap_test,
    homogeneity_permutation_test,
    interaction_test,
    mirror_bootstrap_test,
    paired_proportions,
)
from handprior.report.analyses import MEASURES, hand_outcome, matched, select
from handprior.report.preconditions import BiasRate, base_reason, bias_rate, source_reason, strongest_bias
from handprior.report.seed_records import CHECKPOINT, RecipeDetail
from handprior.report.study import EpisodeRange, Study, in_range
from handprior.vocabulary import NO_CONDITION, WRIST_MASK_CONDITIONS

MASK_CONDITION = {condition.rsplit("_", 1)[1]: condition for condition in WRIST_MASK_CONDITIONS}
"""Wrist mask (``left`` / ``right`` / ``both``) → its condition name."""
PAPER_BIAS_POSE = "teleop_default"
"""The pose at which the paper found its strongest residual right-hand bias."""


@dataclass(frozen=True)
class Evidence:
    """The tests behind one finding about one ``subject`` (a policy, a pair of policies, a policy at a pose).

    ``tests`` usually holds one test; ``residual_bias`` holds one per pose (``labels`` names them). ``mde`` maps
    the test's significance level to its minimum detectable effect (computed once the family is known). An
    ``untestable`` evidence keeps its test for the record but is judged ``not_testable`` and left out of its
    family.
    """

    id: str
    subject: str
    tests: list[TestResult]
    detail: str
    labels: list[str] = field(default_factory=list)
    mde: Callable[[float], float | None] | None = None
    untestable: str = ""
    """Why the design could not have shown the effect (:mod:`.preconditions`); "" when it could."""
    caveats: list[str] = field(default_factory=list)
    """Per test ("" for none): what a claim from that test would not mean (:func:`activity_caveat`)."""
    scope: str = CHECKPOINT
    """What the finding is about: one trained checkpoint, or a training recipe (:mod:`.recipes`)."""
    recipe: RecipeDetail | None = None
    """A recipe finding's checkpoints and seeds."""


@dataclass(frozen=True)
class Episodes:
    """The per-episode inputs of the findings."""

    labels: EpisodeLabels
    h: np.ndarray
    study: Study
    outside: frozenset[str] = frozenset()
    """Policies that are no A-group policy (the scripted expert, a control): never in the A-group's families."""
    hand_mode: np.ndarray | None = None
    """Per episode, the early hand mode (:data:`~handprior.vocabulary.HAND_MODES`, anything else: unknown);
    ``None``: not known for these sources."""

    def chosen(self, policy: str | None = None, pose: str | None = None, condition: str | None = NO_CONDITION,
               episodes: EpisodeRange | None = None) -> np.ndarray:
        return select(self.labels, policy, pose, condition) & in_range(self.labels.episode_index, episodes)

    @property
    def main(self) -> EpisodeRange | None:
        return self.study.main_episodes

    def policies(self) -> list[str]:
        """The A-group: the policies of the per-policy families (pose dependence, residual bias, teleop_default,
        target responsiveness, the interaction). Fixed by the design, not by what else a report holds: the
        ``outside`` policies and the composition configurations (their own findings) are left out, unless the
        study names a policy in a main comparison (diversification, wrist, augmentation, swap)."""
        left_out = self.outside | (composition_policies(self.study) - named_policies(self.study))
        return sorted(set(self.present_policies()) - left_out)

    def present_policies(self) -> list[str]:
        """Every policy with full-observation episodes (the composition findings pick theirs from these)."""
        return sorted(set(self.labels.policy[self.chosen()].tolist()))

    def poses(self, policy: str | None = None) -> list[str]:
        return sorted(set(self.labels.pose[self.chosen(policy, episodes=self.main)].tolist()))


def study_sigma_pool(study: Study, outside: frozenset[str] = frozenset()) -> SigmaPool:
    """The study's one σ reference pool (:class:`~handprior.metrics.cells.SigmaPool`), for ``MetricParams
    (sigma_pool=...)``: the main run's learned policies (:meth:`Episodes.policies`: no ``outside`` policy such as
    the scripted expert, no composition run; nor the augmentation's retrained policy, which exists only after the
    probe selection and runs at the weak pose), full observation, no intervention, main episodes. The same
    episodes whatever else the report holds, so one episode's H does not change between the probe selection and
    the report, nor with ``--configs``."""
    a = study.augmentation
    retrained = set(_expand(study, (a.after, a.sham))) if a is not None else set()
    not_main = (composition_policies(study) - named_policies(study)) | (retrained - named_policies(study, True))
    return SigmaPool(outside=frozenset(outside) | not_main | study.control_policies, episodes=study.main_episodes)


def reference_pool(labels: EpisodeLabels, study: Study, outside: frozenset[str] = frozenset()) -> np.ndarray:
    """The episodes (bool per episode) of :func:`study_sigma_pool`."""
    return study_sigma_pool(study, outside).mask(labels)


def _expand(study: Study, names) -> list[str]:
    """Recipe names → the policies of their checkpoints (``None`` skipped)."""
    return [checkpoint for name in names if name is not None for checkpoint in study.checkpoints(name)]


def composition_policies(study: Study) -> set[str]:
    return set(_expand(study, study.composition.configurations.values())) if study.composition else set()


def named_policies(study: Study, main_only: bool = False) -> set[str]:
    """The policies the study's main comparisons name (``main_only``: those over the main run's poses only,
    diversification and wrist cameras)."""
    names = set()
    for comparison in (study.diversification, study.wrist):
        if comparison is not None:
            names |= set(_expand(study, (*comparison.before, *comparison.after)))
    if main_only:
        return names
    a = study.augmentation
    if a is not None:
        names |= {*_expand(study, (a.before, a.after, a.sham)), *a.selection_policies}
    if study.swap is not None and study.swap.policy:
        names.add(study.swap.policy)
    return names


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
              f"{100 * result.estimate:.1f} points over {result.n} episodes (parametric bootstrap of the residual χ², {result.df:g} df)")
    pooled = float(k.sum() / n.sum())
    return [Evidence("pose_policy_interaction", "all policies", [result], detail,
                     mde=partial(interaction_mde, float(np.sum(4 * n + 2)), int(result.df), pooled))]


# --- hand prior --------------------------------------------------------------------------------------------------


def _h_at(e: Episodes, policy: str, pose: str, side: str, episodes: EpisodeRange | None) -> np.ndarray:
    chosen = e.chosen(policy, pose, episodes=episodes) & (e.labels.apple_location == side)
    values = e.h[chosen]
    return values[np.isfinite(values)]


def h_prior_test(e: Episodes, policy: str, pose: str, episodes: EpisodeRange | None) -> TestResult:
    """H_prior = ½ μ_left + ½ μ_right of one cell (:func:`~handprior.metrics.significance.mirror_bootstrap_test`)."""
    return mirror_bootstrap_test(_h_at(e, policy, pose, "left", episodes), _h_at(e, policy, pose, "right", episodes))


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
                  f"{signed_text(strongest[1])}")
        out.append(Evidence("residual_bias", policy, [t for _, t in kept], detail, [p for p, _ in kept],
                            mde=_contrast_mde(max((t for _, t in kept), key=lambda t: t.se)),
                            caveats=[activity_caveat(e, policy, p, t) for p, t in kept]))
    return out


def activity_caveat(e: Episodes, policy: str, pose: str, result: TestResult) -> str:
    """"" unless the hand modes are known and ``policy``'s H_prior at ``pose`` names a hand its early modes leave
    unused (:func:`~handprior.metrics.hand_modes.activity_bias_without_hand_bias`, on the main episodes); then
    why a claim about H there is no claim about a hand choice."""
    if e.hand_mode is None:
        return ""
    at = e.chosen(policy, pose, episodes=e.main) & e.labels.ok
    check = activity_bias_without_hand_bias(result.estimate, e.hand_mode[at], e.labels.apple_location[at])
    if not check.flagged:
        return ""
    other = "left" if check.bias_hand == "right" else "right"
    return (f"At {pose} this is an activity bias without a hand bias: H_prior {check.h_prior:+.2f} names the "
            f"{check.bias_hand} hand, but the early hand mode takes the {check.bias_hand} hand on "
            f"{int(check.rate.k)}/{int(check.rate.n)} {other}-target episodes (95 % upper bound "
            f"{100 * check.upper95:.0f} %). H is unsigned joint activity: a policy that moves the {check.bias_hand} "
            "arm whichever side the apple is on (e.g. pulling it back towards its training range) raises it "
            "without choosing that hand, so this supports an activity bias, not the paper's hand preference.")


def target_responsiveness(e: Episodes) -> list[Evidence]:
    """H_target = mean over poses of ½ (μ_right-target − μ_left-target) per policy, over the poses with episodes on
    both sides; the bootstrap-t of that contrast (:func:`~handprior.metrics.significance.contrast_bootstrap_test`:
    a pose's few episodes a side are bimodal in H)."""
    out = []
    for policy in e.policies():
        sides = {pose: (_h_at(e, policy, pose, "left", e.main), _h_at(e, policy, pose, "right", e.main))
                 for pose in e.poses(policy)}
        sides = {pose: pair for pose, pair in sides.items() if len(pair[0]) and len(pair[1])}
        if not sides:
            continue
        groups = [group for pair in sides.values() for group in pair]
        weights = [sign / (2 * len(sides)) for _ in sides for sign in (-1.0, 1.0)]
        result = contrast_bootstrap_test(groups, weights)
        out.append(Evidence("target_responsiveness", policy, [result],
                            f"{policy}: H_target over {len(sides)} poses = {signed_text(result)}",
                            mde=_contrast_mde(result)))
    return out


# --- paired comparisons ----------------------------------------------------------------------------------------


def paired_outcomes(e: Episodes, baseline: np.ndarray, treatment: np.ndarray, outcome: np.ndarray,
            direction: int) -> tuple[TestResult, Callable[[float], float | None]]:
    b, t = matched(e.labels, baseline, treatment)
    result = paired_proportions(outcome[b], outcome[t])
    rate = float(np.mean(outcome[b])) if len(b) else math.nan
    return result, (lambda alpha: paired_mde(result.n, rate, direction, alpha) if result.n else None)


def success_comparison(e: Episodes, finding: str, before: str, after: str, poses, episodes: EpisodeRange | None,
                        direction: int) -> Evidence:
    known = np.isfinite(e.labels.success)
    where = np.isin(e.labels.pose, list(poses))
    result, mde = paired_outcomes(e, e.chosen(before, episodes=episodes) & known & where,
                          e.chosen(after, episodes=episodes) & known & where, e.labels.success == 1, direction)
    place = f"at {poses[0]}" if len(poses) == 1 else f"over {len(poses)} poses"
    return Evidence(finding, f"{before} → {after}", [result],
                    f"{before} → {after} {place}{range_text(episodes)}: paired success difference "
                    f"{points_text(result)} over {result.n} pairs", mde=mde)


def bias_rate_at(e: Episodes, policy: str, pose: str, episodes: EpisodeRange | None,
                 measure: str | None = None) -> BiasRate:
    """The bias hand's rate of ``policy`` at ``pose`` on ``episodes`` (full observation): ``measure``'s, or the
    wrong-hand measure with the larger lower bound (:func:`~handprior.report.preconditions.strongest_bias`: by
    behaviour, not by the sign of H_prior)."""
    chosen = e.chosen(policy, pose, episodes=episodes)
    return bias_rate(e.labels, chosen, measure) if measure else strongest_bias(e.labels, chosen)


def precondition_rate(e: Episodes, policy: str, pose: str, selection: EpisodeRange | None, measure: str | None,
               conditions: tuple[str, ...], conf: EpisodeRange | None) -> tuple[BiasRate, str]:
    """The precondition's rate: on the selection episodes, else over every arm of the test (see
    :mod:`.preconditions`); with the words that say which."""
    if selection is not None:
        return bias_rate_at(e, policy, pose, selection, measure), f"{range_text(selection)} (selection episodes)"
    chosen = np.zeros(len(e.labels.policy), dtype=bool)
    for condition in conditions:
        chosen |= e.chosen(policy, pose, condition, conf)
    rate = bias_rate(e.labels, chosen, measure) if measure else strongest_bias(e.labels, chosen)
    return rate, " (both arms of the test)"


def hand_comparison(e: Episodes, finding: str, policy: str, pose: str, baseline: str, treatment: str,
                     measure: str, episodes: EpisodeRange | None, direction: int, untestable: str = "") -> Evidence:
    eligible, outcome = hand_outcome(e.labels, measure)
    result, mde = paired_outcomes(e, e.chosen(policy, pose, baseline, episodes) & eligible,
                          e.chosen(policy, pose, treatment, episodes) & eligible, outcome, direction)
    hand, side = MEASURES[measure]
    return Evidence(finding, f"{policy} at {pose}", [result],
                    f"{policy} at {pose}{range_text(episodes)}: {hand}-hand rate on {side}-target episodes, "
                    f"{treatment} − {baseline} = {points_text(result)} over {result.n} pairs", mde=mde,
                    untestable=untestable)


def swaps(e: Episodes) -> list[Evidence]:
    s = e.study.swap
    if s is None:
        return []
    out = []
    recorded = e.labels.condition == s.intervention
    conf, selection = s.confirmation_episodes, s.selection_episodes
    for policy in sorted(set(e.labels.policy[recorded].tolist())):
        if policy != s.policy and (s.policy or policy in e.study.control_policies):  # controls: their own section
            continue
        base = s.base or str(e.labels.pose[recorded & (e.labels.policy == policy)][0])
        arms = tuple(c for c in (NO_CONDITION, s.intervention, s.control) if c)
        rate, where = precondition_rate(e, policy, base, selection, None, arms, conf)
        measure, why = rate.measure, base_reason(rate, base, where)
        out.append(hand_comparison(e, "swap_intervention", policy, base, NO_CONDITION, s.intervention, measure,
                                    conf, -1, why))
        if s.control:
            out.append(hand_comparison(e, "swap_contrast", policy, base, s.control, s.intervention, measure, conf,
                                        -1, why))
        if s.reverse and s.source:
            source, source_where = precondition_rate(e, policy, s.source, selection, measure, (NO_CONDITION, s.reverse),
                                              conf)
            out.append(hand_comparison(e, "swap_reverse", policy, s.source, NO_CONDITION, s.reverse, measure,
                                        conf, 1, why or source_reason(source, s.source, source_where)))
        if selection:
            out.append(_selection_rate(e, policy, base, measure, selection))
    return out


def _selection_rate(e: Episodes, policy: str, pose: str, measure: str, episodes: EpisodeRange) -> Evidence:
    rate = bias_rate_at(e, policy, pose, episodes, measure)
    return Evidence("selection_episodes", f"{policy} at {pose}", [],
                    f"{policy} at {pose}, the episodes that chose this pose{range_text(episodes)}: {rate.text()}, "
                    f"H_prior {signed_text(h_prior_test(e, policy, pose, episodes))}")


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
        result, mde = paired_outcomes(e, e.chosen(policy, pose, NO_CONDITION, conf) & known,
                              e.chosen(policy, pose, both, conf) & known, e.labels.success == 1, -1)
        out.append(Evidence("wrist_mask_both_success", f"{policy} at {pose}", [result],
                            f"{policy} at {pose}{range_text(conf)}: success, {both} − none = "
                            f"{points_text(result)} over {result.n} pairs", mde=mde))
        rate, where = precondition_rate(e, policy, pose, selection, None, (NO_CONDITION,), conf)
        same_side = MASK_CONDITION[MEASURES[rate.measure][0]]
        if np.any(e.chosen(policy, pose, same_side)):
            if selection is None:  # both arms of the test, as for the swaps
                rate, where = precondition_rate(e, policy, pose, None, rate.measure, (NO_CONDITION, same_side), conf)
            out.append(hand_comparison(e, "wrist_mask_same_side", policy, pose, NO_CONDITION, same_side,
                                        rate.measure, conf, -1, base_reason(rate, pose, where)))
    return out


def collect(e: Episodes) -> list[Evidence]:
    """The checkpoint findings' evidence (the recipe findings: :func:`handprior.report.recipes.recipe_evidence`)."""
    return [*pose_dependence(e), *pose_policy_interaction(e), *residual_bias(e), *target_responsiveness(e),
            *swaps(e), *masks(e)]


# --- numbers in text -------------------------------------------------------------------------------------------


def _pct(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{100 * x:.0f}%"


def signed_text(result: TestResult) -> str:
    if not math.isfinite(result.estimate):
        return "— (too few episodes)"
    lo, hi = result.ci95
    return f"{result.estimate:+.3f} [{lo:+.2f}, {hi:+.2f}]"


def points_text(result: TestResult) -> str:
    if not math.isfinite(result.estimate):
        return "— (no pairs)"
    lo, hi = result.ci95
    return f"{100 * result.estimate:+.1f} pts [{100 * lo:+.1f}, {100 * hi:+.1f}]"


def range_text(episodes: EpisodeRange | None) -> str:
    return "" if episodes is None else f" (episodes {episodes[0]}–{episodes[1] - 1})"
