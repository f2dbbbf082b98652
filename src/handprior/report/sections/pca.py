"""Fig. 3: the PCA pose map of the study and its coordinates with each pose's success."""

from __future__ import annotations

from handprior.report import html, tables
from handprior.report.context import Context, unavailable
from handprior.report.study import read_pca_map

PCA_WIDTH = 760
"""CSS pixels: the map comes from ``handprior poses pca`` at print size."""


def section(c: Context) -> html.Section:
    title = "PCA pose map (Fig. 3)"
    png, doc = read_pca_map(c.study)
    if png is None and doc is None:
        return unavailable("pca", title, "The study names no PCA map (study.json: pca_png, pca_json; "
                           "`handprior poses pca` writes both).")
    caption = (f"{c.study.pca_png}. The paper's Fig. 3 projects the evaluation poses (blue diamonds: the 8 diversified "
               "training poses; circles: the others) and the task-level initial-state means of the pick-type and "
               "non-pick real datasets (yellow, grey) on the first two PCs.")
    body = html.figure(png, "PCA pose map", caption, max_width=PCA_WIDTH) if png else html.missing(
        "No pca_png given.")
    if doc:
        body += tables.points_table(doc["points"], c.matrix.pose_average)
    return html.Section("pca", title, body, {"png": str(c.study.pca_png) if png else None, "map": doc})
