"""All poses, diversified poses, diagnostic poses: the metrics' pose groups per policy."""

from __future__ import annotations

from handprior.report import html, tables
from handprior.report.context import Context, unavailable


def section(c: Context) -> html.Section:
    title = "All poses, diversified poses, diagnostic poses"
    groups = [g for g in c.result.groups if g.condition == "none"]
    if not groups:
        return unavailable("pose_groups", title, "No full-observation episode.")
    body = html.paragraph("The paper's split: every pose; the eight diversified training poses pose01–pose08; the "
                          "diagnostic reference poses (the rest). μ, H_prior and H_target of a group are means over "
                          "its poses; its rates pool the episode indices every pose of the group has (a probe's "
                          "further episodes at one pose count in its cell, not in the group).")
    body += tables.groups_table(c.cells)
    data = {"groups": [{"policy": g.policy, "group": g.group, "poses": list(g.poses), "n_episodes": g.stats.n_episodes,
                        "success": g.stats.success.as_json(), "h_prior": g.stats.h_prior,
                        "h_prior_ci95": list(g.stats.h_prior_ci95), "h_target": g.stats.h_target,
                        "h_target_ci95": list(g.stats.h_target_ci95)} for g in groups]}
    return html.Section("pose_groups", title, body, data)
