"""Report section: the paper's Fig. 1, the evaluation poses as pictures.

The pictures are rendered on the simulator side (``handprior poses render``, :mod:`handprior.sim.pose_grid`)
and named by the study (``poses_png``); the report only embeds the file, so it never imports the simulator.
"""

from __future__ import annotations

from handprior.report import html
from handprior.report.study import read_png

FIG1_TITLE = "The initial poses (Fig. 1)"
FIG1_WIDTH = 1100
"""CSS pixels: the grid comes from ``handprior poses render`` at print size."""


def fig1_section(c) -> html.Section:
    png = read_png(c.study, "poses_png")
    if png is None:
        reason = "The study names no pose pictures (study.json: poses_png; `handprior poses render` writes one)."
        return html.Section("poses_figure", FIG1_TITLE, html.missing(reason), {"note": reason}, available=False)
    caption = ("Every evaluation pose rendered from one fixed viewpoint, the apple at the centre location. The paper's "
               "Fig. 1 shows the pre-diversification two-pose setting (left_sim, right_sim; left) and the eight "
               "diversified collection poses pose01–pose08 (right).")
    body = html.figure(png, "initial poses", caption, max_width=FIG1_WIDTH)
    return html.Section("poses_figure", FIG1_TITLE, body, {"png": str(c.study.poses_png)})
