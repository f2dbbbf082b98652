"""The evidence behind the recipe findings: claims about a training recipe (diversifying poses, wrist cameras,
targeted augmentation, the composition configurations, "policies trained on X are biased at teleop_default"),
whose unit is the trained checkpoint when the study names K ≥ 2 checkpoints per recipe (study.json ``seeds``).

Each checkpoint is summarised by one number over the episodes every compared checkpoint shares (same pose, apple
location and episode index): its success rate, or its H_prior at teleop_default. The recipes' checkpoint means
are compared by :func:`handprior.metrics.replicates.checkpoint_contrast` (a t test on checkpoint means:
Student's at equal K, Welch's otherwise; p and the intervals from that one t), which also gives the between-seed
SD and a 95 % prediction interval for the effect a new training run would show. Per seed, the one-checkpoint
test (exact McNemar on episode pairs, or the H_prior bootstrap-t) gives that seed's effect and the verdict it
would get alone (level α, no family): the strip of the report's seeds section
(:mod:`handprior.report.sections.seeds`). Seeds pair by position in the ``seeds`` lists
(a recipe of one checkpoint pairs with each of the other's).

At K = 1 (a name that is no key of ``seeds``) the test is the one-checkpoint test, and the finding says that it
describes one checkpoint per recipe and how many checkpoints a recipe claim would need
(:func:`handprior.metrics.power.seeds_needed`, at the default between-checkpoint SD).
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import reduce

import numpy as np

from handprior.metrics.power import DEFAULT_BETWEEN_CHECKPOINT_SD, contrast_mde, seeds_needed
from handprior.metrics.replicates import ReplicateTest, checkpoint_contrast, permutation_floor
from handprior.metrics.significance import TestResult
from handprior.report.evidence import (
    PAPER_BIAS_POSE,
    Episodes,
    Evidence,
    activity_caveat,
    h_prior_test,
    points_text,
    range_text,
    signed_text,
    success_comparison,
)
from handprior.report.seed_records import RECIPE, RecipeDetail, SeedEffect
from handprior.report.study import Diversification, EpisodeRange
from handprior.report.verdicts import FINDINGS, decide


def seed_pairs(before: tuple[str, ...], after: tuple[str, ...]) -> list[tuple[str, str]]:
    """Seed i's checkpoints, by position in the seeds lists: a recipe of one checkpoint is reused against each of
    the other's; otherwise as many pairs as the shorter list has (the full demo's diversified_H has one seed more
    than diversified_W: wrapping round would put diversified_W@seed0 in two pairs)."""
    if min(len(before), len(after)) == 1:
        return [(before[i % len(before)], after[i % len(after)]) for i in range(max(len(before), len(after)))]
    return list(zip(before, after))


def seed_effect(finding: str, label: str, test: TestResult) -> SeedEffect:
    """One seed's test and the verdict it gets alone (level α, a family of one)."""
    verdict = decide(FINDINGS[finding], test.estimate, test.p_value, test.ci90)
    return SeedEffect(label, test.estimate, test.ci95, test.p_value, test.n, verdict)


def shared_success(e: Episodes, checkpoints: tuple[str, ...], poses, episodes: EpisodeRange | None
                   ) -> tuple[np.ndarray, np.ndarray, int]:
    """Per checkpoint, its success rate over the (pose, location, episode index) keys every one of them ran, the
    binomial variance of that rate, and the number of shared keys."""
    known = np.isfinite(e.labels.success) & np.isin(e.labels.pose, list(poses))
    key = np.char.add(np.char.add(np.char.add(e.labels.pose, "|"), e.labels.apple_location),
                      np.char.add("|", e.labels.episode_index.astype(str)))
    masks = [e.chosen(c, episodes=episodes) & known for c in checkpoints]
    shared = reduce(np.intersect1d, [key[m] for m in masks])
    rates = np.array([e.labels.success[m][np.isin(key[m], shared)].mean() if len(shared) else math.nan
                      for m in masks])
    return rates, rates * (1 - rates) / max(len(shared), 1), len(shared)


def one_checkpoint_text(needed: int | None, unit: str) -> str:
    need = (f"at its n per checkpoint and a between-checkpoint SD of {100 * DEFAULT_BETWEEN_CHECKPOINT_SD:.0f} "
            f"points, the paper's effect needs K ≥ {needed} checkpoints per recipe (80 % power; `handprior plan "
            "--seeds`)" if needed else "a recipe claim needs K ≥ 2 checkpoints per recipe (`handprior plan --seeds` "
            "sizes a success difference)")
    return (f"This describes one checkpoint per recipe: its interval holds the {unit}' variation only, not that of "
            f"retraining the recipe with another seed; {need}")


def replicated_text(rt: ReplicateTest, k: tuple[int, ...], scale: float, unit: str, seeds: list[SeedEffect]) -> str:
    t = rt.test
    lo, hi = rt.prediction
    floor = f"; a permutation of checkpoint labels could reach no p below {permutation_floor(*k):.2g}" if len(k) == 2 \
        else ""
    d = 1 if scale == 100 else 3
    strip = ", ".join(f"{s.label} {scale * s.estimate:+.{d}f} {s.verdict}" for s in seeds)
    return (f"Unit: the checkpoint ({' + '.join(map(str, k))} checkpoints), {rt.method} (df {t.df:.1f}{floor}); "
            f"between-seed SD {scale * rt.between_sd:.{d}f}{unit}; 95 % prediction interval for a new training run "
            f"[{scale * lo:+.{d}f}, {scale * hi:+.{d}f}]; per seed (its own test alone): {strip}")


def recipe_success(e: Episodes, finding: str, before: str, after: str, poses, episodes: EpisodeRange | None,
                   direction: int, verdict_only: bool = False, label: str = "") -> Evidence:
    """Success of recipe ``after`` − recipe ``before`` over ``poses``; ``verdict_only``: without the
    augmentation's selection checkpoints."""
    study = e.study
    pick = study.verdict_checkpoints if verdict_only else study.checkpoints
    kb, ka = pick(before), pick(after)
    excluded = tuple(c for c in (*study.checkpoints(before), *study.checkpoints(after)) if c not in (*kb, *ka))
    seeds = [seed_effect(finding, f"{b} → {a}", success_comparison(e, finding, b, a, poses, episodes,
                                                                    direction).tests[0])
             for b, a in seed_pairs(kb, ka)]
    rates, noise, n = shared_success(e, (*kb, *ka), poses, episodes)
    groups = ((before, kb), (after, ka))
    values = (tuple(rates[:len(kb)]), tuple(rates[len(kb):]))
    left_out = f" (left out: {', '.join(excluded)}, the checkpoints the pose was chosen on)" if excluded else ""
    subject = label or f"{before} → {after}"
    spec = FINDINGS[finding]
    if min(len(kb), len(ka)) == 1:
        # The checkpoint-unit test needs two checkpoints a side (K ≥ 2): with one on either side the finding
        # describes one checkpoint per recipe, the first of each (the quick demo's diversified_H has a second
        # only for the augmentation's selection split).
        unused = (*kb[1:], *ka[1:])
        ev = success_comparison(e, finding, kb[0], ka[0], poses, episodes, direction)
        baseline = float(rates[0]) if math.isfinite(rates[0]) else 0.5
        needed = (seeds_needed(n, direction * spec.paper_effect, baseline, poses=len(poses))
                  if n and spec.paper_effect else None)
        not_compared = f" ({', '.join(unused)}: not in a one-checkpoint comparison)" if unused else ""
        detail = f"{ev.detail}{left_out}{not_compared}. {one_checkpoint_text(needed, 'episodes')}"
        return replace(ev, subject=subject, detail=detail, scope=RECIPE,
                       recipe=RecipeDetail(groups, values, 1, "exact McNemar on the episode pairs of one checkpoint "
                                           "per recipe", tuple(seeds), needed_k=needed, excluded=excluded))
    rt = checkpoint_contrast([rates[len(kb):], rates[:len(kb)]], [1.0, -1.0], [noise[len(kb):], noise[:len(kb)]])
    # A difference of two success rates lies in [−1, 1]: so does the effect of a new training run.
    rt = replace(rt, prediction=(max(rt.prediction[0], -1.0), min(rt.prediction[1], 1.0)))
    place = f"at {poses[0]}" if len(poses) == 1 else f"over {len(poses)} poses"
    detail = (f"{subject} {place}{range_text(episodes)}{left_out}: success {100 * np.mean(values[0]):.1f} → "
              f"{100 * np.mean(values[1]):.1f} % (checkpoint means over {n} shared episodes each), difference "
              f"{points_text(rt.test)}. " + replicated_text(rt, (len(kb), len(ka)), 100, " points", seeds))
    detail_record = RecipeDetail(groups, values, min(len(kb), len(ka)), rt.method, tuple(seeds), rt.between_sd,
                                 rt.prediction, (rt.test.estimate, rt.test.ci95), excluded=excluded)
    return Evidence(finding, subject, [rt.test], detail, mde=lambda alpha: contrast_mde(rt.test.se, rt.test.df, alpha),
                    scope=RECIPE, recipe=detail_record)


def recipe_comparisons(e: Episodes, finding: str, comparison: Diversification | None, direction: int
                       ) -> list[Evidence]:
    """``diversification`` / ``wrist`` / the composition pairs: recipe ``before[i]`` against ``after[i]`` over the
    poses every one of their checkpoints ran (or the study's ``poses``)."""
    if comparison is None:
        return []
    out = []
    for before, after in zip(comparison.before, comparison.after):
        members = (*e.study.checkpoints(before), *e.study.checkpoints(after))
        poses = list(comparison.poses or sorted(set.intersection(*(set(e.poses(c)) for c in members))))
        if poses:
            out.append(recipe_success(e, finding, before, after, poses, e.main, direction))
    return out


def augmentation(e: Episodes) -> list[Evidence]:
    """Augmented − sham when the study names a sham retrain (else augmented − before) at the weak pose, on the
    checkpoints the pose was not chosen on and the confirmation episodes."""
    a = e.study.augmentation
    if a is None:
        return []
    control = a.sham or a.before
    label = f"{control} (sham) → {a.after}" if a.sham else ""
    finding = recipe_success(e, "augmentation", control, a.after, [a.pose], a.confirmation_episodes, 1, True, label)
    if a.selection_policies:
        finding = replace(finding, detail=f"{finding.detail}. The weak pose was chosen on "
                          f"{', '.join(a.selection_policies)}; the verdict's checkpoints are others, trained "
                          "independently of that choice")
    out = [finding]
    shown = a.selection_policies or e.study.checkpoints(a.before)
    if a.selection_episodes or a.selection_policies:
        for policy in shown:
            chosen = e.chosen(policy, a.pose, episodes=a.selection_episodes) & np.isfinite(e.labels.success)
            k, n = int(e.labels.success[chosen].sum()), int(chosen.sum())
            out.append(Evidence("selection_episodes", f"{policy} at {a.pose}", [],
                                f"{policy} at {a.pose}, the episodes that chose this pose as the weakest"
                                f"{range_text(a.selection_episodes)}: success {k}/{n}"))
    return out


def teleop_default_bias(e: Episodes) -> list[Evidence]:
    """H_prior at teleop_default per recipe of the A-group: its checkpoints' H_prior values against 0 (one-sample
    t, df K − 1), or the one checkpoint's bootstrap-t."""
    finding = "teleop_default_bias"
    recipes: dict[str, list[str]] = {}
    for policy in e.policies():
        if PAPER_BIAS_POSE in e.poses(policy):
            recipes.setdefault(e.study.recipe_of(policy), []).append(policy)
    out = []
    for recipe, members in recipes.items():
        tests = [h_prior_test(e, c, PAPER_BIAS_POSE, e.main) for c in members]
        seeds = [seed_effect(finding, c, t) for c, t in zip(members, tests)]
        values = (tuple(t.estimate for t in tests),)
        if len(members) == 1:
            detail = (f"{members[0]}: H_prior at {PAPER_BIAS_POSE} = {signed_text(tests[0])}. "
                      + one_checkpoint_text(None, "episodes"))
            record = RecipeDetail(((recipe, tuple(members)),), values, 1, "bootstrap-t of one checkpoint's H_prior",
                                  tuple(seeds))
            out.append(Evidence(finding, recipe, tests, detail, mde=lambda alpha, t=tests[0]: contrast_mde(
                t.se, t.df, alpha), caveats=[activity_caveat(e, members[0], PAPER_BIAS_POSE, tests[0])], scope=RECIPE,
                recipe=record))
            continue
        rt = checkpoint_contrast([np.array(values[0])], [1.0], [np.array([t.se**2 for t in tests])])
        detail = (f"{recipe}: H_prior at {PAPER_BIAS_POSE} over {len(members)} checkpoints = {signed_text(rt.test)}. "
                  + replicated_text(rt, (len(members),), 1, "", seeds).replace(
                      rt.method, "one-sample t on the checkpoints' H_prior values"))
        record = RecipeDetail(((recipe, tuple(members)),), values, len(members),
                              "one-sample t on the checkpoints' H_prior values", tuple(seeds),
                              rt.between_sd, rt.prediction, (rt.test.estimate, rt.test.ci95))
        out.append(Evidence(finding, recipe, [rt.test], detail,
                            mde=lambda alpha, t=rt.test: contrast_mde(t.se, t.df, alpha), scope=RECIPE,
                            recipe=record))
    return out


def recipe_evidence(e: Episodes) -> list[Evidence]:
    """Every recipe finding's evidence but the composition ones (:mod:`.composition_findings`)."""
    return [*teleop_default_bias(e), *recipe_comparisons(e, "diversification", e.study.diversification, 1),
            *augmentation(e), *recipe_comparisons(e, "wrist_benefit", e.study.wrist, 1)]
