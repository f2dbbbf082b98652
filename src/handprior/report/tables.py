"""The report's tables (HTML) and how numbers are written in them.

Rates are written as in the paper's intervention tables, ``k/n (x%)``, with the Wilson 95 % interval in the
text or in the cell's tooltip; scores as signed numbers with their bootstrap interval; paired tests as the exact
McNemar p-value and the number of matched pairs.
"""

from __future__ import annotations

import math
from collections import Counter

from handprior.metrics.cells import CellStats
from handprior.metrics.paired import McNemarResult, PairedDifference
from handprior.metrics.rates import Rate
from handprior.report.analyses import (
    Cells,
    Comparison,
    DistanceCurve,
    InterventionRow,
    MaskRow,
    SuccessMatrix,
    TransferRow,
    mean_distance,
    measured_rate,
)
from handprior.report.html import Cell, table

MEASURE_LABELS = {
    "right_hand_left_target": "right-hand rate on left-target episodes",
    "left_hand_right_target": "left-hand rate on right-target episodes",
}
SHORT_MEASURE = {"right_hand_left_target": "R-hand on L-target", "left_hand_right_target": "L-hand on R-target"}
GROUP_LABELS = {"all": "all poses", "diversified": "diversified", "diagnostic": "diagnostic"}
NONE = "—"


def percent(x: float, digits: int = 0) -> str:
    return NONE if x is None or math.isnan(x) else f"{100 * x:.{digits}f}%"


def fraction(rate: Rate) -> str:
    """``7/8 (87.5%)``, the paper's format."""
    return NONE if not int(rate.n) else f"{int(rate.k)}/{int(rate.n)} ({percent(float(rate.value), 1)})"


def interval(rate: Rate) -> str:
    if not int(rate.n):
        return ""
    lo, hi = rate.ci95
    return f"[{100 * float(lo):.0f}–{100 * float(hi):.0f}%]"


def rate_with_interval(rate: Rate) -> str:
    """``60% [31–83%] n=10``."""
    return NONE if not int(rate.n) else f"{percent(float(rate.value))} {interval(rate)} n={int(rate.n)}"


def rate_cell(rate: Rate) -> Cell:
    """``k/n (x%)`` with the Wilson interval as tooltip."""
    return Cell(fraction(rate), title=f"Wilson 95% interval {interval(rate)}" if int(rate.n) else "")


def signed(x: float) -> str:
    return NONE if x is None or math.isnan(x) else f"{x:+.3f}"


def signed_interval(x: float, ci: tuple[float, float]) -> str:
    lo, hi = ci
    if math.isnan(x):
        return NONE
    return signed(x) + ("" if math.isnan(lo) or math.isnan(hi) else f" [{lo:+.2f}, {hi:+.2f}]")


def p_text(test: McNemarResult | None) -> str:
    if test is None:
        return NONE
    return "p < 0.001" if test.p_value < 0.001 else f"p = {test.p_value:.3g}"


def pairs_text(test: McNemarResult | None) -> str:
    return NONE if test is None else f"{test.n_pairs} ({test.baseline_only} / {test.treatment_only})"


PAIRS_HEADER = "pairs (b / c)"
"""Matched pairs; b: pairs where only the baseline has the outcome, c: only the treatment (McNemar)."""


def success_table(matrix: SuccessMatrix) -> str:
    header = ["pose", *matrix.policies, "mean (pooled)"]
    rows = [[s, *(_success_cell(matrix.cells.get((s, p))) for p in matrix.policies),
             _success_cell(matrix.pose_average[s], "avg")] for s in matrix.poses]
    rows.append(["mean", *(_success_cell(matrix.policy_average[p], "avg") for p in matrix.policies),
                 _success_cell(matrix.overall, "avg")])
    return table(header, rows, "Success per pose and policy: rate, Wilson 95 % interval, episodes",
                 rules={len(rows) - 1})


def _success_cell(rate: Rate | None, css: str = "") -> Cell:
    return Cell(NONE if rate is None else rate_with_interval(rate), css=css)


def score_table(cells: Cells, field: str, title: str) -> str:
    policies = cells.policies()
    rows = []
    for s in cells.poses():
        row = [s]
        for p in policies:
            stats = cells.get(p, s)
            row.append(NONE if stats is None else signed_interval(getattr(stats, field), getattr(stats, f"{field}_ci95")))
        rows.append(row)
    return table(["pose", *policies], rows, f"{title} with bootstrap 95 % interval")


def groups_table(cells: Cells) -> str:
    header = ["policy", "pose group", "poses", "episodes", "success", "H_prior", "H_target", "R-hand on L-target",
              "L-hand on R-target", "wrong hand", "indecision"]
    rows, rules = [], set()
    for policy in cells.policies():
        rules.add(len(rows))
        for group in GROUP_LABELS:
            summary = cells.groups.get((policy, "none", group))
            if summary is None:
                continue
            s = summary.stats
            rows.append([policy, GROUP_LABELS[group], str(len(summary.poses)), _episodes(s),
                         rate_with_interval(s.success), signed_interval(s.h_prior, s.h_prior_ci95),
                         signed_interval(s.h_target, s.h_target_ci95), *_behaviour_cells(s)])
    return table(header, rows, "Full observation, by pose group", keys=2, rules=rules)


def _episodes(s: CellStats) -> str:
    return f"{s.n_episodes}" + (f" (+{s.n_excluded} excluded)" if s.n_excluded else "")


def _behaviour_cells(s: CellStats) -> list[Cell]:
    return [rate_cell(r) for r in (s.right_hand_left_target, s.left_hand_right_target, s.wrong_hand,
                                   s.bimanual_indecision)]


def behaviour_table(cells: Cells) -> str:
    header = ["pose", "policy", "episodes", "R-hand on L-target", "L-hand on R-target", "wrong-hand crossing",
              "bimanual indecision"]
    rows, rules = [], set()
    for s in cells.poses():
        rules.add(len(rows))
        for p in cells.policies():
            stats = cells.get(p, s)
            if stats is not None:
                rows.append([s, p, _episodes(stats), *_behaviour_cells(stats)])
    return table(header, rows, "Hand attempts, crossing and indecision per pose and policy (k/n; hover: Wilson "
                 "95 % interval)", keys=2, rules=rules)


def intervention_table(rows: list[InterventionRow], policy: str) -> str:
    """The paper's format: Base pose | Intervention | rate k/n (%), with the paired test against the base pose."""
    header = ["Base pose", "Intervention", "Measure", "Hand rate", PAIRS_HEADER, "McNemar vs none"]
    body, rules = [], set()
    for r in rows:
        if r.condition == "none":
            rules.add(len(body))
        name = "None" if r.condition == "none" else r.condition + (" (control)" if r.control else "")
        body.append([r.base, name, SHORT_MEASURE[r.measure], rate_cell(r.rate), pairs_text(r.test), p_text(r.test)])
    return table(header, body, f"Joint-level interventions for {policy}", keys=3, rules=rules)


def transfer_table(rows: list[TransferRow]) -> str:
    header = ["Intervention", "Policy", "Base pose", "Source pose", "Measure", "Original", "After swap", PAIRS_HEADER,
              "McNemar"]
    body, rules, previous = [], set(), None
    for row in rows:
        a = row.after
        if a.condition != previous:
            rules.add(len(body))
            previous = a.condition
        body.append([a.condition + (" (control)" if a.control else ""), a.policy, a.base, a.source or NONE,
                     SHORT_MEASURE[a.measure], rate_cell(row.original.rate), rate_cell(a.rate), pairs_text(a.test),
                     p_text(a.test)])
    return table(header, body, "Cross-policy transfer: the same intervention across policies", keys=5, rules=rules)


def mask_table(rows: list[MaskRow]) -> str:
    header = ["policy", "pose", "condition", "success", PAIRS_HEADER, "McNemar (success) vs none", "measure",
              "hand rate", "McNemar (hand) vs none"]
    body, rules = [], set()
    for r in rows:
        if r.condition == "none":
            rules.add(len(body))
        s = r.stats
        body.append([r.policy, r.pose, r.condition, rate_with_interval(s.success), pairs_text(r.test), p_text(r.test),
                     SHORT_MEASURE[r.measure], rate_cell(measured_rate(s, r.measure)), p_text(r.hand_test)])
    return table(header, body, "Closed-loop wrist masks (hand measure chosen by the sign of the pose's H_prior)",
                 keys=3, rules=rules)


def distance_table(curves: list[DistanceCurve], names: tuple[str, ...]) -> str:
    keys = sorted({(c.policy, c.pose, c.mask, c.location) for c in curves})
    by_key = {(c.policy, c.pose, c.mask, c.location, c.name): c for c in curves}
    rows = [[*key, *(f"{mean_distance(by_key[(*key, n)]):.4f}" if (*key, n) in by_key else NONE for n in names)]
            for key in keys]
    return table(["policy", "pose", "mask", "apple", *names], rows,
                 "Mean cosine distance to the full observation over the episode", keys=4)


def comparison_table(comparisons: list[Comparison]) -> str:
    header = ["before → after", "pose", "before", "after", "paired difference", PAIRS_HEADER, "McNemar"]
    body, rules = [], set()
    for c in comparisons:
        rules.add(len(body))
        pair = f"{c.before} → {c.after}"
        for pc in c.per_pose:
            body.append([pair, pc.pose, rate_with_interval(pc.before), rate_with_interval(pc.after), NONE,
                         pairs_text(pc.test), p_text(pc.test)])
        body.append([pair, Cell("pooled over these poses", css="avg"), Cell(rate_with_interval(c.before_mean), css="avg"),
                     Cell(rate_with_interval(c.after_mean), css="avg"), Cell(difference_text(c.difference), css="avg"),
                     pairs_text(c.test), p_text(c.test)])
    return table(header, body, "Success before and after (paired episodes: same pose, apple location, episode index)",
                 keys=2, rules=rules)


def difference_text(difference: PairedDifference | None) -> str:
    """A paired difference of success in percentage points with its bootstrap interval."""
    if difference is None:
        return NONE
    lo, hi = difference.ci95
    return f"{100 * difference.mean:+.1f} pts [{100 * lo:+.1f}, {100 * hi:+.1f}]"


def counts_table(counts: dict[str, Counter], columns: list[str], caption: str) -> str:
    rows = []
    for policy, counter in counts.items():
        total = sum(counter.values())
        rows.append([policy, str(total), *(f"{counter[c]} ({percent(counter[c] / total)})" if counter[c] else "0"
                                           for c in columns)])
    return table(["policy", "episodes", *columns], rows, caption)


def key_value_table(pairs: list[tuple[str, str]], caption: str = "") -> str:
    return table(["field", "value"], [[k, v] for k, v in pairs], caption, keys=2)


def points_table(points: list[dict], success: dict[str, Rate]) -> str:
    rows = [[p["name"], p["kind"], f"{p['pc1']:+.3f}", f"{p['pc2']:+.3f}",
             rate_with_interval(success[p["name"]]) if p["name"] in success else NONE] for p in points]
    return table(["point", "kind", "PC1 (rad)", "PC2 (rad)", "success (all policies, pooled)"], rows,
                 "Coordinates of the PCA pose map", keys=2)

