"""Findings written from the measurements: what the runs show, with intervals, checked against the paper's claims.

Nothing here knows an outcome in advance. Each finding states its numbers and gets a verdict by one rule
(:func:`verdict`): an effect is *resolved* when its 95 % interval excludes zero, two Wilson intervals do not
overlap, or a paired test has p < :data:`~handprior.report.analyses.ALPHA`; a resolved effect in the paper's
direction is ``reproduced``, in the other direction ``not reproduced``; an unresolved one is ``noise-level``
when the sample is small (see below) and ``not reproduced`` otherwise. Findings that the paper makes no claim about are ``measured``.

"Small" means fewer than :data:`SMALL_SAMPLE` episodes behind one of the rates compared (a hand rate counts only the
attempts at its apple side), or a study marked ``quick``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handprior.metrics.rates import Rate
from handprior.report.analyses import (
    ALPHA,
    Cells,
    Comparison,
    DistanceCurve,
    MEASURES,
    InterventionRow,
    MaskRow,
    SuccessMatrix,
    mean_distance,
    measured_rate,
)
from handprior.report.tables import (
    MEASURE_LABELS,
    difference_text,
    fraction,
    p_text,
    rate_with_interval,
    signed_interval,
)

SMALL_SAMPLE = 20
"""Episodes behind a rate below which an unresolved effect is called noise-level (the paper ran 20 per pose)."""
REPRODUCED, NOT_REPRODUCED, NOISE, MEASURED = "reproduced", "not reproduced", "noise-level", "measured"
PAPER_BIAS_POSE = "teleop_default"
"""The pose at which the paper found its strongest residual right-hand bias."""


@dataclass(frozen=True)
class Finding:
    topic: str
    verdict: str
    text: str


def verdict(resolved: bool, paper_direction: bool, small: bool) -> str:
    if resolved:
        return REPRODUCED if paper_direction else NOT_REPRODUCED
    return NOISE if small else NOT_REPRODUCED


ZERO_TOLERANCE = 1e-6
"""Interval bounds within this of 0 count as 0 (an H that is exactly 0 up to rounding resolves nothing)."""


def excludes_zero(ci: tuple[float, float]) -> bool:
    lo, hi = ci
    return bool(np.isfinite(lo) and np.isfinite(hi) and (lo > ZERO_TOLERANCE or hi < -ZERO_TOLERANCE))


def intervals_overlap(a: Rate, b: Rate) -> bool:
    (a_lo, a_hi), (b_lo, b_hi) = a.ci95, b.ci95
    return bool(a_lo <= b_hi and b_lo <= a_hi)


def significant(test) -> bool:
    return test is not None and test.p_value < ALPHA


BOOTSTRAP_NOTE = (" With so few episodes the bootstrap interval is not to be trusted (one episode per apple side"
                  " gives it no width): this is noise-level.")


def unresolved_note(small: bool) -> str:
    return (" The sample is small: this is noise-level." if small
            else " With this sample size that is a measured absence of the effect.")


# --- sample size -----------------------------------------------------------------------------------------------


def sample_finding(cells: Cells, quick: bool) -> Finding:
    n = np.array([s.n_episodes for s in cells.stats.values()])
    text = (f"{len(cells.stats)} cells (policy × pose × condition), {int(n.sum())} scored episodes; episodes per "
            f"cell: median {np.median(n):g}, range {n.min()}–{n.max()} (the paper ran 20 rollouts per pose).")
    small = quick or n.min() < SMALL_SAMPLE
    if quick:
        text += " This is a quick-mode study: its policies may be weak and its picks are noise-level."
    elif small:
        text += f" Cells with fewer than {SMALL_SAMPLE} episodes give wide intervals: read their picks as noise-level."
    return Finding("sample size", NOISE if small else MEASURED, text)


def is_small(quick: bool, *rates: Rate) -> bool:
    return quick or any(int(r.n) < SMALL_SAMPLE for r in rates)


# --- success and hand prior ------------------------------------------------------------------------------------


def success_spread_findings(matrix: SuccessMatrix, quick: bool) -> list[Finding]:
    """Paper: success depends on the initial pose (policy-specific variation)."""
    out = []
    for policy in matrix.policies:
        rates = {s: matrix.cells[(s, policy)] for s in matrix.poses if (s, policy) in matrix.cells
                 and int(matrix.cells[(s, policy)].n)}
        if len(rates) < 2:
            continue
        worst = min(rates, key=lambda s: float(rates[s].value))
        best = max((s for s in rates if s != worst), key=lambda s: float(rates[s].value))
        resolved = not intervals_overlap(rates[worst], rates[best])
        small = is_small(quick, rates[worst], rates[best])
        text = (f"{policy}: success ranges from {rate_with_interval(rates[worst])} at {worst} to "
                f"{rate_with_interval(rates[best])} at {best} over {len(rates)} poses; the Wilson intervals "
                + ("do not overlap: the success depends on the initial pose, as in the paper." if resolved
                   else "overlap: no pose dependence is resolved." + unresolved_note(small)))
        out.append(Finding("pose-dependent success", verdict(resolved, True, small), text))
    return out


def residual_bias_findings(cells: Cells, quick: bool) -> list[Finding]:
    """Per policy: the pose with the strongest residual bias |H_prior| (measured)."""
    out = []
    for policy in cells.policies():
        scored = {s: cells.get(policy, s) for s in cells.poses() if cells.get(policy, s) is not None
                  and math.isfinite(cells.get(policy, s).h_prior)}
        if not scored:
            continue
        pose = max(scored, key=lambda s: abs(scored[s].h_prior))
        s = scored[pose]
        resolved = excludes_zero(s.h_prior_ci95)
        side = ", right-handed" if s.h_prior > ZERO_TOLERANCE else ", left-handed" if s.h_prior < -ZERO_TOLERANCE else ""
        text = (f"{policy}: the strongest residual bias is at {pose}, H_prior = "
                f"{signed_interval(s.h_prior, s.h_prior_ci95)} (n = {s.n_episodes}{side}). ")
        small = is_small(quick, s.success)
        if small:
            text += BOOTSTRAP_NOTE.strip()
        else:
            text += ("Its interval excludes 0." if resolved else
                     "Its interval includes 0: no residual bias is resolved at any pose." + unresolved_note(small))
        out.append(Finding("residual hand bias", NOISE if small else MEASURED, text))
    return out


def paper_bias_pose_finding(cells: Cells, quick: bool) -> Finding | None:
    """Paper: teleop_default shows a strong residual right-hand bias (H_prior > 0)."""
    scored = {p: cells.get(p, PAPER_BIAS_POSE) for p in cells.policies() if cells.get(p, PAPER_BIAS_POSE) is not None}
    if not scored:
        return None
    parts = [f"{p} {signed_interval(s.h_prior, s.h_prior_ci95)}" for p, s in scored.items()]
    small = is_small(quick, *(s.success for s in scored.values()))
    resolved = [] if small else [p for p, s in scored.items() if excludes_zero(s.h_prior_ci95)]
    right = [p for p in resolved if scored[p].h_prior > 0]
    text = (f"The paper found a strong residual right-hand bias at {PAPER_BIAS_POSE}. Here H_prior at "
            f"{PAPER_BIAS_POSE} is " + "; ".join(parts) + ". ")
    if right:
        text += f"A right-hand bias is resolved for {', '.join(right)}."
    elif resolved:
        text += f"The bias resolved for {', '.join(resolved)} is left-handed."
    elif small:
        text += BOOTSTRAP_NOTE.strip()
    else:
        text += "No interval excludes 0." + unresolved_note(small)
    return Finding("paper: bias at " + PAPER_BIAS_POSE, verdict(bool(resolved), bool(right), small), text)


def target_response_findings(cells: Cells, quick: bool) -> list[Finding]:
    """Per policy: H_target over all poses (measured) and the least responsive pose."""
    out = []
    for policy in cells.policies():
        group = cells.groups.get((policy, "none", "all"))
        if group is None or not math.isfinite(group.stats.h_target):
            continue
        s = group.stats
        text = f"{policy}: over all poses H_target = {signed_interval(s.h_target, s.h_target_ci95)}"
        text += (": the first hand follows the apple side." if excludes_zero(s.h_target_ci95) and s.h_target > 0
                 else ": no target responsiveness is resolved." if not excludes_zero(s.h_target_ci95)
                 else ": the first hand moves against the apple side.")
        scored = {x: cells.get(policy, x) for x in cells.poses() if cells.get(policy, x) is not None
                  and math.isfinite(cells.get(policy, x).h_target)}
        weakest = min(scored, key=lambda x: scored[x].h_target)
        w = scored[weakest]
        text += f" Least responsive pose: {weakest}, H_target = {signed_interval(w.h_target, w.h_target_ci95)}."
        small = is_small(quick, s.success)
        out.append(Finding("target responsiveness", NOISE if small else MEASURED, text + (BOOTSTRAP_NOTE if small else "")))
    return out


# --- interventions ---------------------------------------------------------------------------------------------


def intervention_findings(rows: list[InterventionRow], swap, quick: bool) -> list[Finding]:
    """One finding per intervention (measured); for the study's swap, the paper's claim that the intervention
    changes the hand rate while its control does not."""
    baselines = {(r.policy, r.base): r for r in rows if r.condition == "none"}
    out = []
    for r in rows:
        if r.condition == "none":
            continue
        base = baselines[(r.policy, r.base)]
        change = "changed" if significant(r.test) else "did not detectably change"
        small = is_small(quick, base.rate, r.rate)
        out.append(Finding("intervention", NOISE if small and not significant(r.test) else MEASURED,
                           f"{r.policy} at {r.base}: {r.condition} {change} the {MEASURE_LABELS[r.measure]} "
                           f"({fraction(base.rate)} → {fraction(r.rate)}, {p_text(r.test)}"
                           f"{'' if r.test is None else f' over {r.test.n_pairs} pairs'})."))
    if swap is not None:
        out.extend(_swap_findings(rows, swap, quick))
    return out


def _swap_findings(rows: list[InterventionRow], swap, quick: bool) -> list[Finding]:
    out = []
    for r in rows:
        if r.condition != swap.intervention or (swap.policy and r.policy != swap.policy):
            continue
        control = next((c for c in rows if (c.policy, c.base, c.condition) == (r.policy, r.base, swap.control)), None)
        small = is_small(quick, r.rate)
        text = (f"The paper found that swapping the most divergent joints changes the hand rate while a control swap "
                f"does not. {r.policy} at {r.base}" + (f" (joints from {swap.source})" if swap.source else "")
                + f": {r.condition} {fraction(r.rate)} ({p_text(r.test)} vs none)")
        text += (f"; control {control.condition} {fraction(control.rate)} ({p_text(control.test)} vs none)."
                 if control else "; no control was run.")
        control_quiet = control is None or not significant(control.test)
        if not significant(r.test):
            text += " The intervention's change is not resolved." + unresolved_note(small)
        elif not control_quiet:
            text += " The control changed the rate too, so the change is not specific to the swapped joints."
        out.append(Finding("paper: joint swap vs control", verdict(significant(r.test), control_quiet, small), text))
    return out


# --- wrist masks -----------------------------------------------------------------------------------------------


def mask_findings(rows: list[MaskRow], curves: list[DistanceCurve], quick: bool) -> list[Finding]:
    """Paper: masking both wrists lowers success, masking the wrist on the side of the bias lowers that hand's
    rate, and the action-delta representation moves more than the absolute action, most for both wrists, then
    the right, then the left."""
    baselines = {(b.policy, b.pose): b for b in rows if b.condition == "none"}
    out = []
    for r in rows:
        baseline = baselines.get((r.policy, r.pose))
        if baseline is None or r is baseline:
            continue
        if r.condition == "wrist_mask_both":
            out.append(_both_wrists_finding(r, baseline, quick))
        if r.condition == f"wrist_mask_{MEASURES[r.measure][0]}":
            out.append(_same_side_finding(r, baseline, quick))
    out.extend(_distance_findings(curves, quick))
    return out


def _both_wrists_finding(r: MaskRow, baseline: MaskRow, quick: bool) -> Finding:
    small = is_small(quick, r.stats.success)
    lower = _lower(r.stats.success, baseline.stats.success)
    text = (f"The paper found that masking both wrists lowers success. {r.policy} at {r.pose}: "
            f"{rate_with_interval(baseline.stats.success)} → {rate_with_interval(r.stats.success)} ({p_text(r.test)}).")
    if not significant(r.test):
        text += " Not resolved." + unresolved_note(small)
    return Finding("paper: both-wrist mask", verdict(significant(r.test), lower, small), text)


def _same_side_finding(r: MaskRow, baseline: MaskRow, quick: bool) -> Finding:
    before, after = measured_rate(baseline.stats, r.measure), measured_rate(r.stats, r.measure)
    small = is_small(quick, after)
    text = (f"The paper found that masking the wrist on the side of the bias lowers that hand's rate (the right wrist "
            f"and the right-hand rate on left targets at teleop_default). {r.policy} at {r.pose}, {r.condition}: "
            f"{MEASURE_LABELS[r.measure]} {fraction(before)} → {fraction(after)} ({p_text(r.hand_test)}).")
    if not significant(r.hand_test):
        text += " Not resolved." + unresolved_note(small)
    return Finding("paper: same-side wrist mask", verdict(significant(r.hand_test), _lower(after, before), small), text)


def _lower(rate: Rate, reference: Rate) -> bool:
    return bool(int(rate.n) and int(reference.n) and float(rate.value) < float(reference.value))


def _distance_findings(curves: list[DistanceCurve], quick: bool) -> list[Finding]:
    """Descriptive (the curves have no interval): an ordering seen on a small sample is noise-level."""
    out = []
    for policy, pose in sorted({(c.policy, c.pose) for c in curves}):
        episodes = sum(int(c.n.max(initial=0)) for c in curves
                       if (c.policy, c.pose, c.mask, c.name) == (policy, pose, "both", "action_delta"))
        small = quick or episodes < SMALL_SAMPLE
        mean = {}
        for mask in ("both", "right", "left"):
            for name in ("action", "action_delta"):
                chosen = [c for c in curves if (c.policy, c.pose, c.mask, c.name) == (policy, pose, mask, name)]
                if chosen:
                    mean[(mask, name)] = float(np.mean([mean_distance(c) for c in chosen]))
        deltas = {m: mean[(m, "action_delta")] for m in ("both", "right", "left") if (m, "action_delta") in mean}
        if len(deltas) == 3:
            order = sorted(deltas, key=deltas.get, reverse=True)
            text = (f"The paper found the action-delta chunk moves most when both wrists are masked, then the right, "
                    f"then the left. {policy} at {pose} (mean cosine distance): "
                    + ", ".join(f"{m} {deltas[m]:.4f}" for m in order) + f" over {episodes} episodes "
                    "(descriptive: no interval).")
            out.append(Finding("paper: mask ordering", verdict(not small, order == ["both", "right", "left"], small),
                               text))
        pairs = [m for m in deltas if (m, "action") in mean]
        if pairs:
            smaller = all(mean[(m, "action")] < mean[(m, "action_delta")] for m in pairs)
            text = ("The paper found the absolute action chunk moves less than the action-delta chunk under wrist "
                    f"masks. {policy} at {pose}: " + "; ".join(
                        f"{m}: action {mean[(m, 'action')]:.4f} vs action-delta {mean[(m, 'action_delta')]:.4f}"
                        for m in pairs) + f" over {episodes} episodes (descriptive: no interval).")
            out.append(Finding("paper: action vs action-delta", verdict(not small, smaller, small), text))
    return out


# --- before / after --------------------------------------------------------------------------------------------


def comparison_findings(comparisons: list[Comparison], topic: str, claim: str, quick: bool) -> list[Finding]:
    """Paper: ``claim`` (success rises from ``before`` to ``after``)."""
    out = []
    for c in comparisons:
        small = is_small(quick, *(x for pc in c.per_pose for x in (pc.before, pc.after)))
        poses = ", ".join(pc.pose for pc in c.per_pose)
        text = (f"{claim} {c.before} → {c.after} over {poses}: {rate_with_interval(c.before_mean)} → "
                f"{rate_with_interval(c.after_mean)}")
        if c.difference is not None:
            text += f", paired difference {difference_text(c.difference)}"
        text += f", McNemar {p_text(c.test)}" + (f" over {c.test.n_pairs} pairs." if c.test else ".")
        if not significant(c.test):
            text += " Not resolved." + unresolved_note(small)
        higher = _lower(c.before_mean, c.after_mean)
        out.append(Finding(topic, verdict(significant(c.test), higher, small), text))
    return out
