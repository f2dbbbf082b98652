"""Fig. 4: success before and after pose diversification."""

from __future__ import annotations

from handprior.report import figures, html, tables
from handprior.report.context import Context, comparison_json, unavailable


def section(c: Context) -> html.Section:
    title = "Pose diversification: success before and after (Fig. 4)"
    comparisons = c.diversification
    if not comparisons:
        return unavailable("diversification", title, "The study names no diversification (study.json: "
                           "diversification.before / after / poses).")
    groups = [pc.pose for pc in comparisons[0].per_pose] + ["mean"]
    series = [(f"{label}: {policy}", [getattr(pc, label) for pc in k.per_pose] + [getattr(k, f"{label}_mean")])
              for k in comparisons for label, policy in (("before", k.before), ("after", k.after))]
    body = html.figure(figures.interval_bars(groups, series, "Success before vs after pose diversification"),
                       "diversification bars", "Error bars: Wilson 95 % intervals; 'mean' pools the poses' episodes. "
                       "The paper's Fig. 4 shows A1 and A2 trained on the two-pose pre-diversification data and on the "
                       "eight-pose diversified data, per evaluation pose.")
    body += tables.comparison_table(comparisons)
    return html.Section("diversification", title, body, {"comparisons": [comparison_json(k) for k in comparisons]})
