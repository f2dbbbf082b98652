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

import math
from dataclasses import replace

import numpy as np

from handprior.metrics.cells import DIVERSIFIED_POSES
from handprior.metrics.power import contrast_mde
from handprior.metrics.replicates import checkpoint_contrast
from handprior.metrics.significance import TestResult, contrast_test, interval_from_p
from handprior.metrics.trend import ordered_trend_test
from handprior.report.analyses import matched
from handprior.report.evidence import Episodes, Evidence
from handprior.report.evidence import points_text
from handprior.report.recipes import (
    one_checkpoint_text,
    recipe_comparisons,
    replicated_text,
    seed_effect,
    seed_pairs,
    shared_success,
)
from handprior.report.seed_records import RECIPE, RecipeDetail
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
    # A recipe (study.json seeds) is there when every one of its checkpoints is.
    return [n if n and set(e.study.checkpoints(n)) <= known else None for n in names]


def _labelled(e: Episodes, configurations) -> str:
    return " → ".join(f"{c}" if p == c else f"{c} ({p})" for c, p in zip(configurations, _policies(e, configurations))
                      if p)


def _trend(e: Episodes, ranked: list[tuple[int, str]]) -> tuple[TestResult, str]:
    """Mantel's trend test of success over the ranked policies' main episodes, and their rates in words."""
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
    return result, rates


def natural_ratio_trend(e: Episodes) -> list[Evidence]:
    finding = "auxiliary_natural_ratio"
    policies = _policies(e, NATURAL_RATIO_ORDER)
    ranked = [(rank, p) for rank, p in enumerate(policies) if p]
    if len(ranked) < 3:
        return []
    groups = [(p, e.study.checkpoints(p)) for _, p in ranked]
    seeds = []
    for i in range(max(len(c) for _, c in groups)):
        mine = [(r, e.study.checkpoints(p)[i % len(e.study.checkpoints(p))]) for r, p in ranked]
        seeds.append(seed_effect(finding, " → ".join(c for _, c in mine), _trend(e, mine)[0]))
    subject = _labelled(e, NATURAL_RATIO_ORDER)
    if all(len(c) == 1 for _, c in groups):
        result, rates = _trend(e, ranked)
        detail = (f"{subject}: success {rates}; linear trend {100 * result.estimate:+.1f} points per step "
                  f"[{100 * result.ci95[0]:+.1f}, {100 * result.ci95[1]:+.1f}] over {result.n} episodes. "
                  + one_checkpoint_text(None, "episodes"))
        record = RecipeDetail(tuple(groups), tuple((math.nan,) for _ in groups), 1, "Mantel's trend test on one "
                              "checkpoint per configuration", tuple(seeds))
        return [Evidence(finding, subject, [result], detail, mde=lambda alpha: contrast_mde(result.se, result.df,
                                                                                          alpha),
                         scope=RECIPE, recipe=record)]
    ranks = np.array([r for r, _ in ranked], dtype=np.float64)
    coefficients = (ranks - ranks.mean()) / np.sum((ranks - ranks.mean()) ** 2)
    members = tuple(c for _, cs in groups for c in cs)
    poses = sorted(set.intersection(*(set(e.poses(c)) for c in members)))
    rates, noise, n = shared_success(e, members, poses, e.main)
    cuts = np.cumsum([0, *(len(cs) for _, cs in groups)])
    values = [rates[a:b] for a, b in zip(cuts[:-1], cuts[1:])]
    rt = checkpoint_contrast(values, coefficients, [noise[a:b] for a, b in zip(cuts[:-1], cuts[1:])])
    means = ", ".join(f"{NATURAL_RATIO_ORDER[r]} {100 * v.mean():.0f}%" for (r, _), v in zip(ranked, values))
    detail = (f"{subject}: checkpoint-mean success {means} over {n} shared episodes each; linear trend "
              f"{points_text(rt.test)} per step. " + replicated_text(rt, tuple(len(v) for v in values), 100,
                                                                      " points", seeds))
    record = RecipeDetail(tuple(groups), tuple(tuple(v) for v in values), min(len(v) for v in values), rt.method,
                          tuple(seeds), rt.between_sd, rt.prediction, (rt.test.estimate, rt.test.ci95))
    return [Evidence(finding, subject, [rt.test], detail, mde=lambda alpha: contrast_mde(rt.test.se, rt.test.df, alpha),
                     scope=RECIPE, recipe=record)]


def _pairs(e: Episodes, finding: str, pairs) -> list[Evidence]:
    named = [_policies(e, pair) for pair in pairs]
    kept = [(b, a) for b, a in named if b and a]
    if not kept:
        return []
    comparison = Diversification(before=tuple(b for b, _ in kept), after=tuple(a for _, a in kept))
    return recipe_comparisons(e, finding, comparison, 1)


def _hiding(e: Episodes, before: str, after: str) -> tuple[TestResult, str]:
    """One checkpoint pair's E − D difference, diagnostic − diversified poses (each pose's mean difference one
    value, Welch t), and the numbers in words."""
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

    return result, (f"paired success difference {mean(diversified)} points over {len(diversified)} diversified "
                    f"poses, {mean(diagnostic)} points over {len(diagnostic)} diagnostic poses; diagnostic − "
                    f"diversified {100 * result.estimate:+.1f} points over {len(b)} pairs")


def _robustness(e: Episodes, checkpoints: tuple[str, ...]) -> np.ndarray:
    """Per checkpoint: its mean success over the diagnostic poses minus that over the diversified poses (each pose
    weighing the same, on the keys every checkpoint shares)."""
    poses = sorted(set.intersection(*(set(e.poses(c)) for c in checkpoints)))
    per_pose = np.array([shared_success(e, checkpoints, [pose], e.main)[0] for pose in poses])  # (poses, checkpoints)
    diagnostic = np.array([pose not in DIVERSIFIED_POSES for pose in poses])
    if not diagnostic.any() or diagnostic.all():
        return np.full(len(checkpoints), math.nan)
    return per_pose[diagnostic].mean(axis=0) - per_pose[~diagnostic].mean(axis=0)


def diagnostic_hiding(e: Episodes) -> list[Evidence]:
    finding = "diagnostic_robustness"
    before, after = _policies(e, HIDING)
    if not (before and after):
        return []
    kb, ka = e.study.checkpoints(before), e.study.checkpoints(after)
    seeds = [seed_effect(finding, f"{b} → {a}", _hiding(e, b, a)[0]) for b, a in seed_pairs(kb, ka)]
    subject, groups = _labelled(e, HIDING), ((before, kb), (after, ka))
    if len(kb) == len(ka) == 1:
        result, words = _hiding(e, kb[0], ka[0])
        record = RecipeDetail(groups, ((math.nan,), (math.nan,)), 1, "Welch t over the poses of one checkpoint per "
                              "configuration", tuple(seeds))
        return [Evidence(finding, subject, [result], f"{subject}: {words}. " + one_checkpoint_text(None, "poses"),
                         mde=lambda alpha: contrast_mde(result.se, result.df, alpha), scope=RECIPE, recipe=record)]
    values = _robustness(e, (*kb, *ka))
    rt = checkpoint_contrast([values[len(kb):], values[:len(kb)]], [1.0, -1.0])
    detail = (f"{subject}: per checkpoint, diagnostic − diversified mean success; {after} − {before} "
              f"{points_text(rt.test)}. " + replicated_text(rt, (len(kb), len(ka)), 100, " points", seeds))
    record = RecipeDetail(groups, (tuple(values[:len(kb)]), tuple(values[len(kb):])), min(len(kb), len(ka)),
                          rt.method, tuple(seeds), rt.between_sd, rt.prediction, (rt.test.estimate, rt.test.ci95))
    return [Evidence(finding, subject, [rt.test], detail, mde=lambda alpha: contrast_mde(rt.test.se, rt.test.df, alpha),
                     scope=RECIPE, recipe=record)]


def composition_evidence(e: Episodes) -> list[Evidence]:
    """Every composition finding's evidence, in report order (none without ``composition`` in the study)."""
    if e.study.composition is None:
        return []
    return [*natural_ratio_trend(e), *_pairs(e, "sim_ratio_reweighting", [REWEIGHTING]),
            *_pairs(e, "wrist_zero_fill", ZERO_FILL), *diagnostic_hiding(e)]
