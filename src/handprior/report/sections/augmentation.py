"""Fig. 5c: success at the augmented pose and over every shared pose, before and after."""

from __future__ import annotations

from handprior.report import figures, html, tables
from handprior.report.context import Context, comparison_json, unavailable


def section(c: Context) -> html.Section:
    title = "Targeted pose augmentation: success before and after (Fig. 5c)"
    if c.augmentation is None:
        return unavailable("augmentation", title, "The study names no augmentation (study.json: augmentation.pose "
                           "/ before / after).")
    at_pose, everywhere = c.augmentation
    groups = [f"at {c.study.augmentation.pose}", f"all {len(everywhere.per_pose)} shared poses"]
    series = [(f"before: {at_pose.before}", [at_pose.before_mean, everywhere.before_mean]),
              (f"after: {at_pose.after}", [at_pose.after_mean, everywhere.after_mean])]
    body = html.figure(figures.interval_bars(groups, series, "Success before vs after targeted augmentation"),
                       "augmentation bars", "Error bars: Wilson 95 % intervals. The paper's Fig. 5c shows the "
                       "success at right_real of A1 trained on the eight-pose dataset and on the augmented ten-pose one.")
    body += tables.comparison_table([at_pose, everywhere])
    return html.Section("augmentation", title, body,
                        {"at_pose": comparison_json(at_pose), "all_poses": comparison_json(everywhere)})
