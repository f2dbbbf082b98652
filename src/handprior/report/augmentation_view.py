"""Report sections: the paper's Fig. 5a (the local PCA view around the augmented pose) and Fig. 5b (pictures of
the augmentation poses). Fig. 5c, success before and after the augmentation, is the "augmentation" section.

Fig. 5a is drawn here from the PCA map's JSON (``handprior poses pca``, study.json ``pca_json``): the augmented
(weakest) pose the study names, the augmentation poses (``kind: augmentation``), the training poses and the
training datasets' projected first frames (``starts``) inside a window around the augmented pose. Fig. 5b embeds
the PNG ``handprior poses render`` drew of the augmentation poses (study.json ``augment_png``); the report never
renders, so it never imports the simulator.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from handprior.report import html
from handprior.report.figures import png_bytes
from handprior.report.study import read_pca_map, read_png

FIG5A_TITLE = "Local PCA view around the augmented pose (Fig. 5a)"
FIG5B_TITLE = "The augmentation poses (Fig. 5b)"
FIG5B_WIDTH = 800
"""CSS pixels: the pictures come from ``handprior poses render`` at print size."""
WINDOW_MARGIN = 2.0
"""The view's half-width is this many times the farthest augmentation pose's distance from the augmented pose."""
MIN_HALF_WIDTH = 0.15
"""Radians along the PCs: the smallest half-width of the view (a tiny augmentation step still shows context)."""
START_COLOURS = ("#f1c232", "#999999", "#6aa84f", "#8e7cc3", "#e69138", "#45818e")


def fig5a_section(c) -> html.Section:
    augmentation = c.study.augmentation
    _, doc = read_pca_map(c.study)
    if augmentation is None or doc is None:
        return _unavailable("augmentation_map", FIG5A_TITLE, "Needs the study's augmentation (study.json: "
                            "augmentation.pose) and its PCA map (pca_json, from `handprior poses pca`).")
    points = {p["name"]: p for p in doc["points"]}
    centre = points.get(augmentation.pose)
    added = [p for p in doc["points"] if p["kind"] == "augmentation"]
    if centre is None or not added:
        return _unavailable("augmentation_map", FIG5A_TITLE, f"The PCA map ({c.study.pca_json}) has no point "
                            f"{augmentation.pose!r} or no augmentation pose: run `handprior poses pca` with the "
                            "pose file of `handprior poses augment`.")
    view = LocalView.around(centre, added, doc)
    caption = (f"The region of the PCA map around {augmentation.pose}, the pose the augmentation targets: small "
               "dots are the training datasets' initial states, blue diamonds the training poses, red diamonds the "
               "added augmentation poses (dashed: their offset along the component), the star the augmented pose. "
               "The paper's Fig. 5a shows the same enlarged region around right_real with its two augmentation "
               "poses placed on either side along PC1.")
    body = html.figure(view.png(augmentation.pose), "local PCA view", caption, max_width=760)
    rows = [[p["name"], p["kind"], f"{p['pc1']:+.3f}", f"{p['pc2']:+.3f}",
             f"{np.hypot(p['pc1'] - centre['pc1'], p['pc2'] - centre['pc2']):.3f}"] for p in view.points]
    body += html.table(["pose", "kind", "PC1", "PC2", "distance to the augmented pose"], rows,
                       "Poses inside the view (radians along the components)")
    data = {"pose": augmentation.pose, "center": [centre["pc1"], centre["pc2"]], "half_width": view.half_width,
            "points": view.points, "starts_in_view": view.start_counts,
            "augmentation_poses": [p["name"] for p in added]}
    return html.Section("augmentation_map", FIG5A_TITLE, body, data)


class LocalView:
    """The points and training starts of a PCA map inside a square window around one point."""

    def __init__(self, centre: dict, half_width: float, points: list[dict], starts: dict[str, np.ndarray]):
        self.centre, self.half_width, self.points, self.starts = centre, half_width, points, starts

    @classmethod
    def around(cls, centre: dict, added: list[dict], doc: dict) -> LocalView:
        reach = max(np.hypot(p["pc1"] - centre["pc1"], p["pc2"] - centre["pc2"]) for p in added)
        half = max(MIN_HALF_WIDTH, WINDOW_MARGIN * float(reach))

        def inside(x, y):
            return (np.abs(np.asarray(x) - centre["pc1"]) <= half) & (np.abs(np.asarray(y) - centre["pc2"]) <= half)

        points = [p for p in doc["points"] if p["kind"] != "dataset_mean" and inside(p["pc1"], p["pc2"])]
        starts = {}
        for s in doc.get("starts", []):
            xy = np.column_stack([s["pc1"], s["pc2"]]).reshape(-1, 2)
            starts[s["dataset"]] = xy[inside(xy[:, 0], xy[:, 1])]
        return cls(centre, half, points, starts)

    @property
    def start_counts(self) -> dict[str, int]:
        return {name: int(len(xy)) for name, xy in self.starts.items()}

    def png(self, pose: str) -> bytes:
        fig = Figure(figsize=(6.4, 5.6))
        ax = fig.add_subplot(1, 1, 1)
        for colour, (name, xy) in zip(START_COLOURS * 4, self.starts.items()):
            ax.scatter(xy[:, 0], xy[:, 1], s=9, color=colour, alpha=0.7, label=f"initial states: {name} ({len(xy)})",
                       zorder=2)
        cx, cy = self.centre["pc1"], self.centre["pc2"]
        styles = {"training": dict(marker="D", s=60, color="#1f4e9c"), "augmentation": dict(marker="D", s=70,
                  color="#d62728"), "evaluation": dict(marker="o", s=50, color="#6fa8dc")}
        for p in self.points:
            if p["name"] == pose:
                continue
            if p["kind"] == "augmentation":
                ax.plot([cx, p["pc1"]], [cy, p["pc2"]], linestyle="--", color="#d62728", linewidth=1.0, zorder=3)
            ax.scatter(p["pc1"], p["pc2"], edgecolor="black", linewidth=0.6, zorder=4, **styles[p["kind"]])
            ax.annotate(p["name"], (p["pc1"], p["pc2"]), xytext=(5, 4), textcoords="offset points", fontsize=7.5)
        ax.scatter(cx, cy, marker="*", s=220, color="#ffd966", edgecolor="black", linewidth=0.8, zorder=5,
                   label=f"augmented pose: {pose}")
        ax.annotate(pose, (cx, cy), xytext=(7, -11), textcoords="offset points", fontsize=8, fontweight="bold")
        ax.set_xlim(cx - self.half_width, cx + self.half_width)
        ax.set_ylim(cy - self.half_width, cy + self.half_width)
        ax.set_xlabel("PC1 (rad)")
        ax.set_ylabel("PC2 (rad)")
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.legend(loc="best", fontsize=7, frameon=True)
        fig.tight_layout()
        return png_bytes(fig)


def fig5b_section(c) -> html.Section:
    png = read_png(c.study, "augment_png")
    if png is None:
        return _unavailable("augmentation_poses", FIG5B_TITLE, "The study names no pictures of the augmentation "
                            "poses (study.json: augment_png; `handprior poses render AUGMENT.json` draws them).")
    pose = c.study.augmentation.pose if c.study.augmentation else "the augmented pose"
    caption = (f"The augmentation poses around {pose}, rendered from the fixed viewpoint of Fig. 1 with the apple at "
               "the centre location. The paper's Fig. 5b shows the robot configurations right_real_pc1_minus and "
               "right_real_pc1_plus.")
    body = html.figure(png, "augmentation poses", caption, max_width=FIG5B_WIDTH)
    return html.Section("augmentation_poses", FIG5B_TITLE, body, {"png": str(c.study.augment_png), "pose": pose})


def _unavailable(section_id: str, title: str, reason: str) -> html.Section:
    return html.Section(section_id, title, html.missing(reason), {"note": reason}, available=False)
