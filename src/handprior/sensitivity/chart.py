"""The ranked bar chart of a sensitivity result: ∂H/∂q_j per joint with its 95 % bootstrap interval, and beside it
∂H_prior/∂q_j and ∂H_target/∂q_j (all per radian, at the primary δ)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from handprior.embodiment import short_name
from handprior.sensitivity.openloop import QUANTITIES, SensitivityResult

TITLES = {"h": "∂H/∂q_j", "h_prior": "∂H_prior/∂q_j", "h_target": "∂H_target/∂q_j"}
COLOURS = {"h": "#1f4e9c", "h_prior": "#c8541c", "h_target": "#2e7d32"}


def save_sensitivity_chart(result: SensitivityResult, png: str | Path) -> Path:
    """Draw the chart of ``result`` to ``png`` (joints in the order of |∂H/∂q_j|, largest at the top)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    ranked = result.ranked()
    labels = [f"{short_name(js.joint)} {js.name.removesuffix('_joint')}" for js in ranked]
    y = np.arange(len(ranked))[::-1]
    fig = Figure(figsize=(11.0, 0.32 * len(ranked) + 1.6), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(QUANTITIES), sharey=True)
    for ax, quantity in zip(axes, QUANTITIES):
        values = np.array([js.derivative.get(quantity, math.nan) for js in ranked])
        lows = np.array([js.ci95.get(quantity, (math.nan, math.nan))[0] for js in ranked])
        highs = np.array([js.ci95.get(quantity, (math.nan, math.nan))[1] for js in ranked])
        finite = np.isfinite(values)
        errors = np.vstack([np.where(finite, values - lows, 0), np.where(finite, highs - values, 0)])
        ax.barh(y[finite], values[finite], xerr=errors[:, finite], color=COLOURS[quantity], alpha=0.85,
                error_kw={"ecolor": "black", "elinewidth": 0.8, "capsize": 2})
        for yi in y[~finite]:
            ax.text(0, yi, "infeasible both ways", fontsize=7, va="center", ha="center", color="gray")
        ax.axvline(0, color="black", linewidth=0.6)
        ax.xaxis.set_major_locator(MaxNLocator(nbins=4))
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-2, 3))  # tiny derivatives get an offset, not overlap
        ax.set_title(TITLES[quantity] + " (per rad)", fontsize=9.5)
        ax.grid(True, axis="x", linewidth=0.4, alpha=0.5)
    axes[0].set_yticks(y, labels, fontsize=8)
    s = result.settings
    fig.suptitle(f"{result.policy} at {result.pose}: open-loop sensitivity, δ = {math.degrees(s.deltas[0]):g}°, "
                 f"{len(s.seeds)} seeds × apple {'/'.join(s.locations)}, {s.queries} quer"
                 f"{'y' if s.queries == 1 else 'ies'} per sample; bars: 95 % bootstrap intervals", fontsize=9.5)
    fig.tight_layout()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)
    return png
