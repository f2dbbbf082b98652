"""The distance-vs-outcome figure of ``handprior poses risk``: per-pose success (and |H_prior|) against the distance
to the training support, with the logistic fit; held-out poses (e.g. sweep points) drawn hollow."""

from __future__ import annotations

from pathlib import Path

import numpy as np

MARKERS = ("o", "s", "^", "D", "v", "P")


def save_risk_plot(doc: dict, png: str | Path) -> Path:
    """Draw a ``handprior.risk/1`` document to ``png``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fit, kind = doc["fit"], doc["fit"]["distance"]
    points = doc["points"]
    held = doc.get("held_out", {}).get("points", [])
    fig = Figure(figsize=(11.0, 4.4), dpi=110)
    FigureCanvasAgg(fig)
    ax_success, ax_bias = fig.subplots(1, 2)
    policies = sorted({p["policy"] for p in points + held})
    for i, policy in enumerate(policies):
        marker = MARKERS[i % len(MARKERS)]
        mine = [p for p in points if p["policy"] == policy]
        ax_success.scatter([p[kind] for p in mine], [p["success_rate"] for p in mine],
                           s=[18 + 6 * p["n"] for p in mine], marker=marker, alpha=0.75, label=f"{policy}")
        biased = [p for p in mine if p["abs_h_prior"] is not None]
        ax_bias.scatter([p[kind] for p in biased], [p["abs_h_prior"] for p in biased], marker=marker, alpha=0.75,
                        label=policy)
        theirs = [p for p in held if p["policy"] == policy]
        if theirs:
            ax_success.scatter([p[kind] for p in theirs], [p["success_rate"] for p in theirs], marker=marker,
                               s=[18 + 6 * p["n"] for p in theirs], facecolors="none", edgecolors="black",
                               linewidths=0.8, label=f"{policy} (held out)")
    xs = [p[kind] for p in points + held]
    grid = np.linspace(0, max(xs) * 1.05 if xs else 1.0, 200)
    slope = fit["slope"] or 0.0
    ax_success.plot(grid, 1 / (1 + np.exp(-(fit["intercept"] + slope * grid))), color="black", linewidth=1.2,
                    label=f"logistic fit (slope {slope:+.3f})" if fit["slope"] is not None else "base rate (no fit)")
    unit = "unitless" if kind == "mahalanobis" else "rad"
    corr = doc["rank_correlation"]
    for ax, y, title in ((ax_success, "success_rate", "success rate per pose"),
                         (ax_bias, "abs_h_prior", "|H_prior| per pose")):
        c = corr[f"{y}_vs_{kind}"]
        rho = "n/a" if c["rho"] is None else f"{c['rho']:+.2f} (n = {c['n']})"
        ax.set_title(f"{title}; in-sample Spearman ρ = {rho}, measured", fontsize=9)
        ax.set_xlabel(f"{kind} distance to the training initial states ({unit})")
        ax.grid(True, linewidth=0.4, alpha=0.5)
    ax_success.set_ylim(-0.05, 1.05)
    ax_success.legend(fontsize=7, loc="best")
    fig.tight_layout()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)
    return png
