"""A pose-space map: a grid of start poses over the PCA plane of the training initial states, or over two joints.

``plane``: the grid spans ±``span`` standard deviations of the training first frames along two principal
components (radians along each, from the mean of the fitted states, as in :mod:`handprior.poses.pca`); each grid
point is the training mean (all 28 joints; the hands keep the mean hand) plus c1·v1 + c2·v2. ``joints``: the grid
spans ``base ± span`` radians of two named joints, every other joint as in the base pose. Points are not clipped:
a point outside the joint limits, in self-collision or touching the scene is refused with the reason and the
sweep goes on without it. The feasible points become a pose-set file (``sweep_r{row}_c{col}``, row along the
second axis) that the evaluation runner evaluates like any other; :func:`save_heatmaps` draws the results over the
plane with the training poses, the evaluation poses and the refused points marked.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from handprior.errors import InputError
from handprior.embodiment import JOINT_NAMES, short_name
from handprior.poses.label_layout import place_labels, text_boxes
from handprior.poses.pca import PCAFit
from handprior.poses.posefile import Pose, PoseSet

SCHEMA = "handprior.sweep/1"
DEFAULT_SPAN_SD = 2.5
"""Half-width of a plane grid, in standard deviations of the training states along each component."""
DEFAULT_SPAN_RAD = 0.5
"""Half-width of a joint grid, radians."""


@dataclass(frozen=True)
class SweepGrid:
    """The grid: coordinates along both axes, the 28-D pose of every point and why any point was refused.

    Attributes:
        kind: ``plane`` or ``joints``.
        axes: axis labels (``PC1``, ``PC2`` or joint names).
        x, y: coordinates along each axis: radians along the component (plane) or the joint's value (joints).
        values: (len(y), len(x), 28) start poses, radians.
        problems: per point (row, column), the reasons it cannot start an episode (empty: feasible).
    """

    kind: str
    axes: tuple[str, str]
    x: np.ndarray
    y: np.ndarray
    values: np.ndarray
    problems: tuple[tuple[tuple[str, ...], ...], ...]

    @staticmethod
    def name(row: int, col: int) -> str:
        return f"sweep_r{row}_c{col}"

    def points(self):
        """(row, col, name, values, problems) for every point, row-major."""
        for row in range(len(self.y)):
            for col in range(len(self.x)):
                yield row, col, self.name(row, col), self.values[row, col], self.problems[row][col]

    def pose_set(self) -> PoseSet:
        """The feasible points as poses (provenance: method ``sweep``, the axes and the coordinates)."""
        return PoseSet(Pose(name, values, {"method": "sweep", "kind": self.kind, "axes": list(self.axes),
                                           "x": float(self.x[col]), "y": float(self.y[row])})
                       for row, col, name, values, problems in self.points() if not problems)

    def refused_problems(self) -> dict[str, tuple[str, ...]]:
        """Per refused point, its problems."""
        return {name: problems for _, _, name, _, problems in self.points() if problems}

    def refused(self) -> dict[str, str]:
        """Per refused point, its problems joined into one reason."""
        return {name: "; ".join(problems) for name, problems in self.refused_problems().items()}


MAX_GRID_POINTS = 10_000
"""Most points a sweep grid may have: each is a start pose evaluated closed loop (10,000 is already days)."""


def parse_grid(text: str) -> tuple[int, int]:
    """``7x7`` → (columns, rows); each at least 2, at most :data:`MAX_GRID_POINTS` in all."""
    try:
        nx, ny = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--grid: expected COLSxROWS such as 5x5, got {text!r}") from None
    if nx < 2 or ny < 2:
        raise InputError(f"--grid: each side needs at least 2 points, got {text!r}")
    if nx * ny > MAX_GRID_POINTS:
        raise InputError(f"--grid {text}: {nx * ny} points, at most {MAX_GRID_POINTS} (each runs closed loop)")
    return nx, ny


def plane_grid(fit: PCAFit, mean_pose: np.ndarray, shape: tuple[int, int], components: tuple[int, int] = (1, 2),
               span_sd: float = DEFAULT_SPAN_SD) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, y, values) of a grid over two components of ``fit`` around ``mean_pose`` (the training mean, 28-D)."""
    mean_pose = np.asarray(mean_pose, dtype=float)
    if not np.allclose(fit.project(mean_pose)[: max(components)], 0.0, atol=1e-9):
        raise ValueError("the grid centre must be the mean of the states the PCA was fitted on")
    axes = []
    for component, n in zip(components, shape):
        sd = math.sqrt(fit.explained_variance[component - 1])
        axes.append(np.linspace(-span_sd * sd, span_sd * sd, n))
    x, y = axes
    v1, v2 = fit.direction(components[0]), fit.direction(components[1])
    values = mean_pose + x[None, :, None] * v1 + y[:, None, None] * v2
    return x, y, values


def joint_grid(base: np.ndarray, joints: tuple[int, int], shape: tuple[int, int],
               span: float = DEFAULT_SPAN_RAD) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, y, values) of a grid of ``base`` with two joints set to ``base[j] ± span`` (radians; not clipped)."""
    base = np.asarray(base, dtype=float)
    x = base[joints[0]] + np.linspace(-span, span, shape[0])
    y = base[joints[1]] + np.linspace(-span, span, shape[1])
    values = np.broadcast_to(base, (len(y), len(x), len(base))).copy()
    values[:, :, joints[0]] = x[None, :]
    values[:, :, joints[1]] = y[:, None]
    return x, y, values


def checked_grid(kind: str, axes: tuple[str, str], grid: tuple[np.ndarray, np.ndarray, np.ndarray],
                 problems: Callable[[np.ndarray], list[str]],
                 on_point: Callable[[int, int], None] | None = None) -> SweepGrid:
    """The grid with every point's feasibility problems (each point checked; a refusal never stops the sweep)."""
    x, y, values = grid
    rows, total = [], len(x) * len(y)
    for row in range(len(y)):
        cells = []
        for col in range(len(x)):
            cells.append(tuple(problems(values[row, col])))
            if on_point:
                on_point(row * len(x) + col + 1, total)
        rows.append(tuple(cells))
    return SweepGrid(kind, axes, x, y, values, tuple(rows))


def joint_axes(joints: tuple[int, int]) -> tuple[str, str]:
    return tuple(f"{short_name(j)} {JOINT_NAMES[j]}" for j in joints)


def sweep_document(grid: SweepGrid, results: Mapping[str, Mapping[str, float | int | None]], meta: dict) -> dict:
    """The ``handprior.sweep/1`` document: the grid, each point's result (or why it was refused), ``meta``."""
    points = []
    for row, col, name, _values, problems in grid.points():
        point = {"name": name, "row": row, "col": col, "x": float(grid.x[col]), "y": float(grid.y[row])}
        if problems:
            point["refused"] = "; ".join(problems)
        else:
            point.update(results.get(name, {}))
        points.append(point)
    return {"schema": SCHEMA, "kind": grid.kind, "axes": list(grid.axes), "x": grid.x.tolist(), "y": grid.y.tolist(),
            **meta, "points": points}


def result_grid(doc: dict, key: str) -> np.ndarray:
    """(len(y), len(x)) of ``key`` from a sweep document's points; NaN where refused or unknown."""
    out = np.full((len(doc["y"]), len(doc["x"])), np.nan)
    for p in doc["points"]:
        value = p.get(key)
        if value is not None:
            out[p["row"], p["col"]] = value
    return out


def save_heatmaps(doc: dict, out_dir: str | Path, overlay: Mapping[str, list[tuple[str, float, float]]]) -> list[Path]:
    """``success.png`` and ``h_prior.png`` in ``out_dir``: each point's value over the plane.

    ``overlay``: kind (``training``, ``evaluation``, ``training_states``) → (name, x, y) points drawn on top, in the
    grid's coordinates; refused points get a black ×.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patheffects import withStroke

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    x, y = np.asarray(doc["x"]), np.asarray(doc["y"])
    extent = _extent(x), _extent(y)
    written = []
    for key, title, cmap, limits in (("success_rate", "success rate", "viridis", (0.0, 1.0)),
                                     ("h_prior", "H_prior (> 0: right-hand bias)", "RdBu_r", (-1.0, 1.0))):
        fig = Figure(figsize=(7.6, 6.0), dpi=110)
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        image = ax.imshow(np.ma.masked_invalid(result_grid(doc, key)), origin="lower", cmap=cmap, vmin=limits[0],
                          vmax=limits[1], extent=(*extent[0], *extent[1]), aspect="auto", interpolation="nearest")
        fig.colorbar(image, ax=ax, label=title)
        values = _annotate(ax, doc, key)
        named = _overlay(ax, doc, overlay)
        ax.set_xlim(*extent[0])
        ax.set_ylim(*extent[1])
        ax.set_xlabel(doc["axes"][0] + (" (rad along the component)" if doc["kind"] == "plane" else " (rad)"))
        ax.set_ylabel(doc["axes"][1] + (" (rad along the component)" if doc["kind"] == "plane" else " (rad)"))
        ax.set_title(f"{doc.get('policy', '')}: {title}, {doc.get('episodes', '?')} episode(s) per apple side per "
                     f"point; grey: no result", fontsize=9)
        ax.set_facecolor("#d9d9d9")
        fig.tight_layout()
        if named:
            place_labels(fig, ax, np.array([p[1:3] for p in named]), [p[0] for p in named],
                         np.array([p[3] for p in named]), _LABEL_SIZE, avoid=text_boxes(fig, values),
                         path_effects=[withStroke(linewidth=2, foreground="white")])
        path = out_dir / f"{key.removesuffix('_rate')}.png"
        fig.savefig(path)
        written.append(path)
    return written


def _annotate(ax, doc: dict, key: str) -> list:
    """Each evaluated point's value (and k/n for success) in its cell, small and grey, so a pale colour still reads;
    low in the cell, where it collides less with the pose names drawn over the plane. Returns the texts."""
    y = np.asarray(doc["y"])
    below = 0.3 * (y[-1] - y[0]) / (len(y) - 1)
    texts = []
    for p in doc["points"]:
        value = p.get(key)
        if value is None:
            continue
        text = f"{p['k']}/{p['n']}" if key == "success_rate" else f"{value:+.2f}"
        dark = key == "success_rate" and value < 0.5  # viridis is dark at the low end
        texts.append(ax.text(p["x"], p["y"] - below, text, fontsize=6.5, color="#dddddd" if dark else "#444444",
                             ha="center", va="top", zorder=3))
    return texts


def _extent(axis: np.ndarray) -> tuple[float, float]:
    step = (axis[-1] - axis[0]) / (len(axis) - 1)
    return float(axis[0] - step / 2), float(axis[-1] + step / 2)


_LABEL_SIZE = 6.5
_OVERLAY_STYLE = {
    # on top of the pose markers: a dataset collected without start jitter puts its first frames on its poses
    "training_states": {"marker": "o", "s": 9, "color": "white", "edgecolor": "black", "linewidth": 0.5,
                        "zorder": 6, "label": "training first frames"},
    "training": {"marker": "D", "s": 55, "color": "#1f4e9c", "edgecolor": "white", "linewidth": 0.8,
                 "label": "training poses"},
    "evaluation": {"marker": "o", "s": 45, "color": "#6fa8dc", "edgecolor": "black", "linewidth": 0.8,
                   "label": "evaluation poses"},
}


def _overlay(ax, doc: dict, overlay: Mapping[str, list[tuple[str, float, float]]]) -> list[tuple[str, float, float,
                                                                                                  float]]:
    """Draw the overlay's markers and the refused points; returns the (name, x, y, marker radius in display pixels)
    of the poses to label (the training first frames stay unnamed)."""
    named = []
    for kind, points in overlay.items():
        if points:
            style = {**_OVERLAY_STYLE[kind], "label": f"{_OVERLAY_STYLE[kind]['label']} ({len(points)})"}
            ax.scatter([p[1] for p in points], [p[2] for p in points], **{"zorder": 4, **style})
            if kind != "training_states":
                radius = np.sqrt(style["s"]) / 2 * ax.figure.dpi / 72.0 + 2.0
                named += [(name, px, py, radius) for name, px, py in points]
    refused = [p for p in doc["points"] if "refused" in p]
    if refused:
        ax.scatter([p["x"] for p in refused], [p["y"] for p in refused], marker="x", s=60, color="black", zorder=4,
                   label=f"infeasible ({len(refused)})")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.1), ncol=4, frameon=False)
    return named
