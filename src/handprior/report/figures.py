"""The report's figures as PNG bytes (matplotlib's Agg canvas; pyplot and its global state are never used).

Heatmaps follow the paper's Fig. 2 (rows: initial poses, columns: policies; success with an average row and
column; H_prior and H_target on a diverging map centred at 0), bars carry Wilson 95 % intervals, and the
cosine-distance curves follow Fig. 6 (rows: which wrist is masked, columns: apple side).
"""

from __future__ import annotations

import io
from collections import Counter

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from handprior.metrics.rates import Rate
from handprior.report.analyses import DistanceCurve, SuccessMatrix
from handprior.vocabulary import APPLE_LOCATIONS, STAGES

DPI = 110
MISSING_COLOUR = "#d9d9d9"
SERIES_COLOURS = ("#9fb8d6", "#1f4e9c", "#f2b48c", "#c8541c", "#a8d5a2", "#2e7d32", "#c9b3e0", "#6a3d9a")
"""Pairs of light/dark shades, so that before/after series of one comparison share a hue."""
REPRESENTATION_COLOURS = {"visual": "#1f77b4", "token": "#ff7f0e", "action": "#2ca02c", "action_delta": "#d62728"}
MASK_TITLES = {"both": "both wrists masked", "left": "left wrist masked", "right": "right wrist masked"}


class HeatmapPNG(bytes):
    """PNG bytes of pose × policy heatmaps that also say where each cell is, so that the page can make the
    cells clickable (:func:`handprior.report.html.figure`).

    ``cells``: ``((pose, policy), (left, top, width, height))`` per drawn cell, as fractions of the image.
    """

    cells: tuple[tuple[tuple[str, str], tuple[float, float, float, float]], ...] = ()


def _with_cells(png: bytes, fig: Figure, panels: list[tuple[object, list[str], list[str]]]) -> HeatmapPNG:
    """``png`` (drawn from ``fig``) with the cells of every ``(axes, poses, policies)`` panel located."""
    to_figure = fig.transFigure.inverted()
    cells = []
    for ax, poses, policies in panels:
        for i, pose in enumerate(poses):
            for j, policy in enumerate(policies):
                (x0, y0), (x1, y1) = to_figure.transform(ax.transData.transform([(j - 0.5, i + 0.5), (j + 0.5, i - 0.5)]))
                cells.append(((pose, policy), (float(x0), float(1 - y1), float(x1 - x0), float(y1 - y0))))
    out = HeatmapPNG(png)
    out.cells = tuple(cells)
    return out


def png_bytes(fig: Figure) -> bytes:
    FigureCanvasAgg(fig)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    return buffer.getvalue()


def _heatmap(fig: Figure, ax, values: np.ndarray, annotations: list[list[str]], rows: list[str], columns: list[str],
             cmap: str, vmin: float, vmax: float, title: str, colorbar_label: str) -> None:
    """An annotated pose × policy heatmap; NaN cells are grey and say "—"."""
    norm = Normalize(vmin=vmin, vmax=vmax)
    colours = colormaps[cmap].with_extremes(bad=MISSING_COLOUR)
    image = ax.imshow(np.ma.masked_invalid(values), cmap=colours, norm=norm, aspect="auto")
    ax.set_xticks(range(len(columns)), columns, rotation=30, ha="right")
    ax.set_yticks(range(len(rows)), rows)
    ax.set_xlabel("policy")
    ax.set_ylabel("initial pose")
    ax.set_title(title, fontsize=11)
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            value = values[i, j]
            red, green, blue, _ = colours(norm(value)) if np.isfinite(value) else colours(np.nan)
            dark = 0.299 * red + 0.587 * green + 0.114 * blue < 0.5
            ax.text(j, i, annotations[i][j], ha="center", va="center", fontsize=8.5,
                    color="white" if dark else "black")
    fig.colorbar(image, ax=ax, label=colorbar_label, shrink=0.9)


def _heatmap_size(n_rows: int, n_columns: int, panels: int = 1) -> tuple[float, float]:
    return (min(26.0, panels * (1.15 * n_columns + 2.8)), min(16.0, 0.42 * n_rows + 2.0))


def success_heatmap(matrix: SuccessMatrix) -> bytes:
    """Fig. 2a: success per pose and policy, last row and column the averages (pooled episodes)."""
    rows = [*matrix.poses, "mean"]
    columns = [*matrix.policies, "mean"]
    grid = [[matrix.cells.get((s, p)) for p in matrix.policies] + [matrix.pose_average[s]] for s in matrix.poses]
    grid.append([matrix.policy_average[p] for p in matrix.policies] + [matrix.overall])
    values = np.array([[_value(r) for r in row] for row in grid])
    annotations = [[_rate_label(r) for r in row] for row in grid]
    fig = Figure(figsize=_heatmap_size(len(rows), len(columns)), layout="constrained")
    ax = fig.add_subplot()
    _heatmap(fig, ax, values, annotations, rows, columns, "YlGnBu", 0.0, 1.0,
             "(a) PickApple success per initial pose and policy", "success rate")
    ax.axhline(len(rows) - 1.5, color="black", linewidth=1.5)
    ax.axvline(len(columns) - 1.5, color="black", linewidth=1.5)
    return _with_cells(png_bytes(fig), fig, [(ax, matrix.poses, matrix.policies)])


def _value(rate: Rate | None) -> float:
    return float("nan") if rate is None or not int(rate.n) else float(rate.value)


def _rate_label(rate: Rate | None) -> str:
    return "—" if rate is None or not int(rate.n) else f"{100 * float(rate.value):.0f}%\nn={int(rate.n)}"


def score_heatmaps(poses: list[str], policies: list[str], h_prior: np.ndarray, h_target: np.ndarray,
                   window: str) -> bytes:
    """Fig. 2b and 2c side by side, each on a diverging map centred at 0 with symmetric limits."""
    fig = Figure(figsize=_heatmap_size(len(poses), len(policies), panels=2), layout="constrained")
    panels = []
    for k, (values, title) in enumerate(((h_prior, "(b) residual hand bias $H_{prior}$"),
                                         (h_target, "(c) target responsiveness $H_{target}$"))):
        ax = fig.add_subplot(1, 2, k + 1)
        finite = np.abs(values[np.isfinite(values)])
        limit = max(float(finite.max()) if len(finite) else 0.0, 0.05)
        annotations = [["—" if np.isnan(v) else f"{v:+.2f}" for v in row] for row in values]
        _heatmap(fig, ax, values, annotations, poses, policies, "RdBu_r", -limit, limit, f"{title}, {window}",
                 "← left hand      right hand →" if k == 0 else "← toward left      toward right →")
        panels.append((ax, poses, policies))
    return _with_cells(png_bytes(fig), fig, panels)


def rate_heatmaps(poses: list[str], policies: list[str], panels: list[tuple[str, list[list[Rate | None]]]]) -> bytes:
    """Behaviour rates (0–1) per pose and policy, one panel each, two panels per row."""
    n_rows = (len(panels) + 1) // 2
    width, height = _heatmap_size(len(poses), len(policies), panels=2)
    fig = Figure(figsize=(width, height * n_rows), layout="constrained")
    drawn = []
    for k, (title, grid) in enumerate(panels):
        ax = fig.add_subplot(n_rows, 2, k + 1)
        drawn.append((ax, poses, policies))
        values = np.array([[_value(r) for r in row] for row in grid]).reshape(len(poses), len(policies))
        annotations = [["—" if r is None or not int(r.n) else f"{int(r.k)}/{int(r.n)}" for r in row] for row in grid]
        _heatmap(fig, ax, values, annotations, poses, policies, "Oranges", 0.0, 1.0, title, "rate")
    return _with_cells(png_bytes(fig), fig, drawn)


def interval_bars(groups: list[str], series: list[tuple[str, list[Rate]]], title: str,
                  ylabel: str = "success rate") -> bytes:
    """Grouped bars of rates with Wilson 95 % error bars; each bar is labelled k/n."""
    fig = Figure(figsize=(min(18.0, max(7.5, 3.5 + 0.4 * len(groups) * max(len(series), 1))), 3.6),
                 layout="constrained")
    ax = fig.add_subplot()
    width = 0.8 / max(len(series), 1)
    x = np.arange(len(groups))
    for k, (label, rates) in enumerate(series):
        values = np.array([_value(r) for r in rates])
        lo, hi = (np.array([float(b) for b in bound]) for bound in zip(*(r.ci95 for r in rates)))
        position = x - 0.4 + width * (k + 0.5)
        ax.bar(position, np.nan_to_num(values), width * 0.92, color=SERIES_COLOURS[k % len(SERIES_COLOURS)],
               label=label, edgecolor="#333333", linewidth=0.5)
        has = np.isfinite(values)
        ax.errorbar(position[has], values[has], yerr=[values[has] - lo[has], hi[has] - values[has]], fmt="none",
                    ecolor="black", elinewidth=0.9, capsize=3)
        for xi, rate, top in zip(position, rates, np.where(has, hi, 0.0)):
            ax.text(xi, top + 0.02, f"{int(rate.k)}/{int(rate.n)}" if int(rate.n) else "n=0", ha="center",
                    va="bottom", fontsize=7)
    ax.set_xticks(x, groups, rotation=20 if len(groups) > 4 else 0, ha="right" if len(groups) > 4 else "center")
    ax.set_ylim(0, 1.15)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=11)
    ax.grid(axis="y", linewidth=0.4, alpha=0.6)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return png_bytes(fig)


def stage_bars(counts: dict[str, Counter], stages: list[str]) -> bytes:
    """Stacked horizontal bars: the fraction of each policy's episodes ending at each stage."""
    policies = list(counts)
    fig = Figure(figsize=(9.0, 1.6 + 0.45 * len(policies)), layout="constrained")
    ax = fig.add_subplot()
    colours = _stage_colours(stages)
    left = np.zeros(len(policies))
    totals = np.array([sum(counts[p].values()) for p in policies], dtype=float)
    for stage in stages:
        share = np.array([counts[p][stage] for p in policies]) / totals
        ax.barh(policies, share, left=left, color=colours[stage], edgecolor="white", label=stage)
        for y, (start, width) in enumerate(zip(left, share)):
            if width >= 0.06:
                ax.text(start + width / 2, y, f"{100 * width:.0f}%", ha="center", va="center", fontsize=7.5)
        left += share
    ax.set_xlim(0, 1)
    ax.invert_yaxis()
    ax.set_xlabel("fraction of episodes (full observation)")
    ax.set_title("Furthest stage reached per episode ('done' = success)", fontsize=11)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), title="stage")
    return png_bytes(fig)


def _stage_colours(stages: list[str]) -> dict[str, tuple]:
    """Each known stage keeps its colour, from red (reach) through yellow to green (done); others grey."""
    cmap = colormaps["RdYlGn"]
    shades = dict(zip(STAGES, cmap(np.linspace(0.08, 0.92, len(STAGES)))))
    return {stage: shades.get(stage, (0.6, 0.6, 0.6, 1.0)) for stage in stages}


def distance_figure(curves: list[DistanceCurve], control_hz: float | None, title: str) -> bytes:
    """Fig. 6 for one (policy, pose): cosine distance to the full observation over time, per representation."""
    masks = [m for m in MASK_TITLES if any(c.mask == m for c in curves)]
    locations = [loc for loc in APPLE_LOCATIONS if any(c.location == loc for c in curves)]
    fig = Figure(figsize=(4.2 * len(locations) + 1.8, 2.5 * len(masks) + 0.8), layout="constrained")
    axes = fig.subplots(len(masks), len(locations), squeeze=False, sharex=True, sharey=True)
    for i, mask in enumerate(masks):
        for j, location in enumerate(locations):
            ax = axes[i][j]
            for curve in curves:
                if (curve.mask, curve.location) == (mask, location):
                    time = curve.t / control_hz if control_hz else curve.t
                    ax.plot(time, curve.mean, marker="o", markersize=2.5, linewidth=1.2,
                            color=REPRESENTATION_COLOURS.get(curve.name), label=curve.name)
            ax.set_title(f"{MASK_TITLES[mask]}, apple {location}", fontsize=9.5)
            ax.grid(linewidth=0.4, alpha=0.6)
            if j == 0:
                ax.set_ylabel("cosine distance")
            if i == len(masks) - 1:
                ax.set_xlabel("time (s)" if control_hz else "control step")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right upper", fontsize=8, title="representation")
    fig.suptitle(title, fontsize=11)
    return png_bytes(fig)


def forest_plot(seeds: list[tuple[str, float, tuple[float, float]]], pooled: tuple[float, tuple[float, float]],
                prediction: tuple[float, float] | None, title: str, xlabel: str, paper: float | None = None) -> bytes:
    """Per-seed effects with their 95 % intervals (squares), the pooled effect (diamond, its 95 % interval) and the
    95 % prediction interval for a new training run (a dashed bar below it); 0 and the paper's effect marked."""
    rows = len(seeds) + 1 + (prediction is not None)
    fig = Figure(figsize=(7.5, 1.0 + 0.38 * rows), layout="constrained")
    ax = fig.add_subplot()
    labels = []
    for i, (label, estimate, (lo, hi)) in enumerate(seeds):
        ax.errorbar([estimate], [i], xerr=[[estimate - lo], [hi - estimate]], fmt="s", color="#1f4e9c",
                    ecolor="#1f4e9c", capsize=3, markersize=6)
        labels.append(label)
    y = len(seeds)
    estimate, (lo, hi) = pooled
    ax.fill([lo, estimate, hi, estimate], [y, y - 0.25, y, y + 0.25], color="#c8541c")
    labels.append("pooled (checkpoint unit)")
    if prediction is not None:
        ax.plot(prediction, [y + 1, y + 1], linestyle="--", color="#c8541c", linewidth=2)
        ax.plot([estimate], [y + 1], "o", color="#c8541c")
        labels.append("a new training run (95 % PI)")
    ax.axvline(0, color="black", linewidth=0.8)
    if paper is not None:
        ax.axvline(paper, color="#2e7d32", linestyle=":", linewidth=1.2, label="the paper's effect")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel(xlabel)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="x", linewidth=0.4, alpha=0.6)
    return png_bytes(fig)
