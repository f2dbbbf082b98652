"""Point labels that do not cover each other: the names on the PCA pose map (Fig. 3) and on the sweep heat maps.

Placement is greedy, in display pixels (the figure's layout must be final: call after ``tight_layout``). Crowded
points are labelled first; candidate spots ring each point at growing distances (right, left, above, below, then
the diagonals); each label takes the spot that covers the least of the labels already placed, the markers and the
caller's other boxes (e.g. a heat map's cell values), and stays inside the axes. A label that had to move away from
its point gets a thin leader line.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

Box = tuple[float, float, float, float]
"""(x0, y0, x1, y1) in display pixels."""

RINGS = (1.0, 2.0, 3.5, 5.5, 8.0)
"""Distances of the candidate spots from a point, in multiples of its marker radius."""


def place_labels(fig, ax, xy: np.ndarray, names: Sequence[str], radii: np.ndarray, fontsize: float,
                 avoid: Sequence[Box] = (), **text_style) -> list[Box]:
    """Annotate point ``i`` at data coordinates ``xy[i]`` with ``names[i]``; returns the boxes the labels took.

    ``radii``: each marker's radius in display pixels (kept free of labels); ``avoid``: other display boxes to keep
    free; ``text_style``: passed to ``ax.annotate`` (e.g. ``path_effects``).
    """
    renderer = fig.canvas.get_renderer()
    points = ax.transData.transform(np.asarray(xy, dtype=float).reshape(-1, 2))
    frame = ax.get_window_extent(renderer)
    crowding = [int(np.sum(np.linalg.norm(points - p, axis=1) < 50)) for p in points]
    placed: list[Box] = []
    for i in sorted(range(len(names)), key=lambda i: -crowding[i]):
        probe = ax.text(0, 0, names[i], fontsize=fontsize)
        extent = probe.get_window_extent(renderer)
        probe.remove()
        box = min(_candidate_boxes(points[i], extent.width, extent.height, radii[i]),
                  key=lambda b: _cost(b, [*placed, *avoid], points, radii, frame))
        placed.append(box)
        centre = np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2])
        far = np.max(np.abs(centre - points[i]) - np.array([extent.width, extent.height]) / 2) > 2.5 * radii[i]
        ax.annotate(
            names[i], xy[i], xytext=(np.array(box[:2]) - points[i]) * 72.0 / fig.dpi, textcoords="offset points",
            fontsize=fontsize, ha="left", va="bottom", zorder=6,
            arrowprops=dict(arrowstyle="-", color="gray", linewidth=0.5, shrinkA=0, shrinkB=5) if far else None,
            **text_style,
        )
    return placed


def text_boxes(fig, texts) -> list[Box]:
    """Display boxes of matplotlib ``texts`` (e.g. to pass as ``avoid``)."""
    renderer = fig.canvas.get_renderer()
    return [tuple(t.get_window_extent(renderer).extents) for t in texts]


def overlap(a: Box, b: Box) -> float:
    """Overlap area of two boxes, square pixels."""
    return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))


def _candidate_boxes(point: np.ndarray, w: float, h: float, marker: float) -> list[Box]:
    """Label boxes around ``point``, nearest first."""
    px, py = point
    boxes = []
    for ring in RINGS:
        d = marker * ring
        e = 0.7 * d
        for x0, y0 in (
            (px + d, py - h / 2), (px - d - w, py - h / 2), (px - w / 2, py + d), (px - w / 2, py - d - h),
            (px + e, py + e), (px + e, py - e - h), (px - e - w, py + e), (px - e - w, py - e - h),
        ):
            boxes.append((x0, y0, x0 + w, y0 + h))
    return boxes


def _cost(box: Box, taken: Sequence[Box], points: np.ndarray, radii: np.ndarray, frame) -> float:
    """How much ``box`` covers taken boxes and markers; leaving the axes costs most. Ties keep the nearest box."""
    cost = sum(overlap(box, other) for other in taken)
    cost += sum(overlap(box, (x - r, y - r, x + r, y + r)) for (x, y), r in zip(points, radii))
    inside = frame.x0 <= box[0] and box[2] <= frame.x1 and frame.y0 <= box[1] and box[3] <= frame.y1
    return cost + (0.0 if inside else 1e9)
