"""Fig. 2b, 2c: H_prior and H_target heatmaps and their per-cell intervals."""

from __future__ import annotations

from handprior.report import analyses, figures, html, tables
from handprior.report.context import Context, unavailable


def section(c: Context) -> html.Section:
    poses, policies = c.cells.poses(), c.cells.policies()
    title = "Hand prior: H_prior and H_target (Fig. 2b, 2c)"
    if not poses:
        return unavailable("hand_prior", title, "No full-observation episode.")
    h_prior, h_target = analyses.score_matrix(c.cells, "h_prior"), analyses.score_matrix(c.cells, "h_target")
    body = html.paragraph(f"HandPriorScore over the initial decision {c.window}. H_prior > 0: residual right-hand "
                          "bias after averaging the left- and right-target conditions; H_target > 0: the early hand "
                          "preference moves toward the apple's side. Colour scales are centred at 0.")
    body += html.figure(figures.score_heatmaps(poses, policies, h_prior, h_target, f"T = {c.result.params.window}"),
                        "H_prior and H_target heatmaps",
                        "The paper's Fig. 2b and 2c: the residual directional bias H_prior and the target-location "
                        "responsiveness H_target per initial pose and policy, over a window of "
                        f"T = {c.result.params.window}.")
    body += html.details("H_prior per cell with intervals", tables.score_table(c.cells, "h_prior", "H_prior"))
    body += html.details("H_target per cell with intervals", tables.score_table(c.cells, "h_target", "H_target"))
    data = {"window_steps": c.result.params.window, "t0": c.result.params.t0,
            "window_s": c.result.params.window / c.control_hz if c.control_hz else None, "control_hz": c.control_hz,
            "poses": poses, "policies": policies, "h_prior": h_prior.tolist(), "h_target": h_target.tolist()}
    return html.Section("hand_prior", title, body, data)
