"""Fig. 2a: success per pose and policy, heatmap and table."""

from __future__ import annotations

from handprior.report import figures, html, tables
from handprior.report.context import Context, unavailable


def section(c: Context) -> html.Section:
    m = c.matrix
    if not m.cells:
        return unavailable("success", "Success per pose and policy (Fig. 2a)", "No full-observation episode.")
    body = html.figure(figures.success_heatmap(m), "success heatmap",
                       "Rows: initial poses; columns: policies; the last row is each policy's 'all' pose group "
                       "(every pose weighs the same), the last column pools each pose's cells. The paper's Fig. 2a: "
                       "PickApple success for each initial pose–policy pair, the last row and column the averages.")
    body += tables.success_table(m)
    data = {
        "poses": m.poses, "policies": m.policies,
        "cells": [{"pose": s, "policy": p, **r.as_json()} for (s, p), r in m.cells.items()],
        "pose_average": {s: r.as_json() for s, r in m.pose_average.items()},
        "policy_average": {p: r.as_json() for p, r in m.policy_average.items()},
        "overall": m.overall.as_json(),
    }
    return html.Section("success", "Success per pose and policy (Fig. 2a)", body, data)
