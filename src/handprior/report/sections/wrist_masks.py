"""Fig. 6: success per wrist-mask condition and the cosine-distance curves of the representations."""

from __future__ import annotations

from handprior.metrics.rates import Rate
from handprior.report import analyses, figures, html, tables
from handprior.report.context import Context, test_json, unavailable
from handprior.vocabulary import REPRESENTATION_NAMES


def section(c: Context) -> html.Section:
    title = "Wrist-camera masks (Fig. 6)"
    rows, curves = c.masks, c.curves
    if not rows and not curves:
        return unavailable("wrist_masks", title, "No wrist-mask condition and no representation rows in the runs "
                           "(evaluate with `--mask none,left,right,both`; representations need a policy exposing "
                           "representations() and a wrist camera).")
    body = ""
    if rows:
        units = sorted({(r.policy, r.pose) for r in rows})
        series = [(condition, [next((r.stats.success for r in rows if (r.policy, r.pose, r.condition) ==
                                     (*unit, condition)), Rate(0, 0)) for unit in units])
                  for condition in analyses.MASK_CONDITIONS]
        body += html.figure(figures.interval_bars([f"{p} @ {s}" for p, s in units], series,
                                                  "Closed-loop success per wrist-mask condition"),
                            "success per mask", "Error bars: Wilson 95 % intervals; bar labels k/n. The paper's Fig. 6 "
                            "shows, for A2 at teleop_default, the cosine distance of the visual, token and action "
                            "representations from the full-observation baseline under both-, left- and right-wrist "
                            "masks, per apple side, over 0–20 s (the curves below).")
        body += tables.mask_table(rows)
    else:
        body += html.missing("No closed-loop wrist-mask condition in the runs.")
    if curves:
        body += html.paragraph("Open loop, at every query of each baseline episode, the policy also ran on the same "
                               "observation with wrist images zero-filled; curves are the mean cosine distance to the "
                               "full-observation representation over episodes.")
        for policy, pose in sorted({(k.policy, k.pose) for k in curves}):
            unit = [k for k in curves if (k.policy, k.pose) == (policy, pose)]
            body += html.figure(figures.distance_figure(unit, c.control_hz, f"{policy} at {pose}: cosine distance "
                                                        "from the full-observation representation"),
                                f"cosine distance curves {policy} {pose}")
        names = tuple(n for n in REPRESENTATION_NAMES if any(k.name == n for k in curves))
        body += tables.distance_table(curves, names)
    else:
        body += html.missing("No representation rows (reps table) in the runs: the policy exposes no "
                             "representations() or no wrist camera was rendered.")
    data = {
        "conditions": [{"policy": r.policy, "pose": r.pose, "condition": r.condition,
                        "success": r.stats.success.as_json(), "success_test": test_json(r.test),
                        "measure": r.measure, "hand_rate": analyses.measured_rate(r.stats, r.measure).as_json(),
                        "hand_test": test_json(r.hand_test)} for r in rows],
        "curves": [{"policy": k.policy, "pose": k.pose, "mask": k.mask, "apple_location": k.location, "name": k.name,
                    "t_steps": k.t.tolist(), "t_s": (k.t / c.control_hz).tolist() if c.control_hz else None,
                    "mean_distance": k.mean.tolist(), "n": k.n.tolist()} for k in curves],
    }
    return html.Section("wrist_masks", title, body, data)
