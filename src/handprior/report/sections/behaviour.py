"""Hand attempts, wrong-hand crossing and bimanual indecision per pose and policy."""

from __future__ import annotations

from handprior.report import figures, html, tables
from handprior.report.context import Context, unavailable

BEHAVIOUR = (("right-hand attempts on left-target episodes", "right_hand_left_target"),
             ("left-hand attempts on right-target episodes", "left_hand_right_target"),
             ("wrong-hand crossing", "wrong_hand"), ("bimanual indecision", "bimanual_indecision"))


def section(c: Context) -> html.Section:
    title = "Hand attempts, wrong-hand crossing, bimanual indecision"
    poses, policies = c.cells.poses(), c.cells.policies()
    if not poses:
        return unavailable("behaviour", title, "No full-observation episode.")
    panels = [(label, [[getattr(c.cells.get(p, s), field) if c.cells.get(p, s) else None for p in policies]
                       for s in poses]) for label, field in BEHAVIOUR]
    body = html.figure(figures.rate_heatmaps(poses, policies, panels), "behaviour rate heatmaps",
                       "Cells: k/n. Hand attempts count the episodes at that apple side in which a hand attempted.")
    body += html.details("Per pose and policy, with Wilson intervals", tables.behaviour_table(c.cells), open_=True)
    data = {"cells": [{"pose": s, "policy": p, **{field: getattr(c.cells.get(p, s), field).as_json()
                                                   for _, field in BEHAVIOUR}}
                      for s in poses for p in policies if c.cells.get(p, s)]}
    return html.Section("behaviour", title, body, data)
