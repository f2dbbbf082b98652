"""Joint-level interventions: per policy, the hand rate at each intervention against its base pose."""

from __future__ import annotations

import math

from handprior.report import html, tables
from handprior.report.context import Context, intervention_json, unavailable


def section(c: Context) -> html.Section:
    title = "Joint-level interventions"
    rows = c.interventions
    if not rows:
        return unavailable("interventions", title, "No pose intervention in the runs (evaluate one with "
                           "`handprior eval --interventions swaps.json`).")
    body = html.paragraph(
        "Values are the hand-attempt rate that shows the base pose's residual bias: the right-hand rate on "
        "left-target episodes, or, where the base pose's H_prior is negative (left-handed), the left-hand rate on "
        "right-target episodes; the Measure column says which. p: exact McNemar test against the base pose's own "
        "episodes, matched on policy, base pose, apple location and episode index.")
    for policy in sorted({r.policy for r in rows}):
        bases = [r for r in rows if r.policy == policy and r.condition == "none"]
        body += html.bullet_list([html.escape(
            f"{r.base}: H_prior = {tables.signed_interval(*_h_prior(c, policy, r.base))} → "
            f"{tables.MEASURE_LABELS[r.measure]}") for r in bases], "note")
        body += tables.intervention_table([r for r in rows if r.policy == policy], policy)
    return html.Section("interventions", title, body, {"rows": [intervention_json(r) for r in rows]})


def _h_prior(c: Context, policy: str, pose: str) -> tuple[float, tuple[float, float]]:
    stats = c.cells.get(policy, pose)
    return (stats.h_prior, stats.h_prior_ci95) if stats else (math.nan, (math.nan, math.nan))
