"""The PCA pose map (the paper's Fig. 3): evaluation poses and dataset initial-state means on the first two PCs.

Points are classified for drawing: ``training`` (collection poses: diamonds, blue), ``augmentation`` (targeted
augmentation poses: diamonds, red), ``evaluation`` (the other poses: circles, light blue) and ``dataset_mean`` (the
mean first frame of a dataset: a circle in its own colour). Coordinates are radians along the components, from the
mean of the fitted states; the JSON written beside the PNG (schema ``handprior.pca/1``) holds them, and, when
the map was fitted on datasets, every dataset's projected first frames (``starts``: the training starts that the
report's local view around an augmented pose, Fig. 5a, draws).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from handprior.errors import InputError
from handprior import fileio
from handprior.poses.label_layout import place_labels
from handprior.poses.pca import PCAFit
from handprior.poses.posefile import PoseSet

SCHEMA = "handprior.pca/1"
TRAINING_METHODS = ("diversified",)
"""Provenance methods of the poses drawn as training poses by default (pose01–08)."""
AUGMENTATION_METHODS = ("augment",)

_STYLE = {
    "training": dict(marker="D", s=70, color="#1f4e9c", edgecolor="black", linewidth=0.6, zorder=4),
    "augmentation": dict(marker="D", s=70, color="#d62728", edgecolor="black", linewidth=0.6, zorder=4),
    "evaluation": dict(marker="o", s=60, color="#6fa8dc", edgecolor="#1f4e9c", linewidth=0.8, zorder=3),
}
_DATASET_COLOURS = ("#f1c232", "#999999", "#6aa84f", "#8e7cc3", "#e69138", "#45818e")
_LABEL_SIZE = 7.5
_MEAN_SIZE = 170.0
_LEGEND = {
    "training": "training poses",
    "augmentation": "augmentation poses",
    "evaluation": "evaluation poses",
}


@dataclass(frozen=True)
class MapPoint:
    """One point of the map: its name, kind (see the module docstring) and (PC1, PC2) coordinates, radians."""

    name: str
    kind: str
    coordinates: tuple[float, float]


@dataclass(frozen=True)
class PoseMap:
    """The projected points and the fit they were projected with (``fit_on`` says what it was fitted on)."""

    fit: PCAFit
    fit_on: str
    points: tuple[MapPoint, ...]
    starts: tuple[tuple[str, np.ndarray], ...] = ()
    """(dataset label, (N, 2) PC1/PC2 coordinates of its episodes' first frames), radians."""

    def as_json(self) -> dict:
        return {
            "schema": SCHEMA,
            "fit": {
                "on": self.fit_on,
                "space": self.fit.space,
                "n_samples": self.fit.n_samples,
                "explained_variance_ratio": [float(v) for v in self.fit.explained_variance_ratio[:2]],
            },
            "points": [
                {"name": p.name, "kind": p.kind, "pc1": p.coordinates[0], "pc2": p.coordinates[1]} for p in self.points
            ],
            "starts": [{"dataset": label, "pc1": xy[:, 0].tolist(), "pc2": xy[:, 1].tolist()}
                       for label, xy in self.starts],
        }


def pose_kind(provenance: Mapping, name: str, training_names: Iterable[str] | None) -> str:
    if training_names is not None:
        return "training" if name in set(training_names) else "evaluation"
    method = provenance.get("method")
    if method in TRAINING_METHODS:
        return "training"
    if method in AUGMENTATION_METHODS:
        return "augmentation"
    return "evaluation"


def pose_map(
    poses: PoseSet,
    fit: PCAFit,
    fit_on: str,
    dataset_means: Mapping[str, np.ndarray] | None = None,
    training_names: Iterable[str] | None = None,
    starts: Mapping[str, np.ndarray] | None = None,
) -> PoseMap:
    """Project every pose and dataset mean onto the first two components of ``fit``.

    Args:
        training_names: poses to draw as training poses (default: those whose provenance method is ``diversified``;
            ``augment`` poses are augmentation poses).
        starts: dataset label → (N, 28) first frames, projected into :attr:`PoseMap.starts`.
    """
    if len(fit.components) < 2:
        raise InputError(f"the fit on {fit_on} has only {len(fit.components)} principal component(s); a map needs 2")
    points = []
    names = None if training_names is None else list(training_names)
    for name, pose in poses.items():
        xy = fit.project(pose.values)[:2]
        points.append(MapPoint(name, pose_kind(pose.provenance, name, names), (float(xy[0]), float(xy[1]))))
    for name, mean in (dataset_means or {}).items():
        xy = fit.project(mean)[:2]
        points.append(MapPoint(name, "dataset_mean", (float(xy[0]), float(xy[1]))))
    projected = tuple((label, fit.project(np.asarray(states))[:, :2]) for label, states in (starts or {}).items())
    return PoseMap(fit, fit_on, tuple(points), projected)


def save_pose_map(pose_map: PoseMap, png: str | Path, title: str) -> tuple[Path, Path]:
    """Draw the map to ``png`` and write its JSON beside it (same name, ``.json``); returns both paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(9.0, 7.0), dpi=130)
    colours = iter(_DATASET_COLOURS * (1 + len(pose_map.points) // len(_DATASET_COLOURS)))
    drawn: set[str] = set()
    for point in pose_map.points:
        if point.kind == "dataset_mean":
            # Larger and underneath, so that a pose at the same spot (pose_mean on pose01–08's mean) stays visible.
            style = dict(marker="o", s=_MEAN_SIZE, color=next(colours), edgecolor="black", linewidth=0.6, zorder=2)
            label = f"dataset mean: {point.name}"
        else:
            style = _STYLE[point.kind]
            label = _LEGEND[point.kind] if point.kind not in drawn else None
            drawn.add(point.kind)
        ax.scatter(*point.coordinates, label=label, **style)
    xy = np.array([p.coordinates for p in pose_map.points])
    sizes = np.array([_MEAN_SIZE if p.kind == "dataset_mean" else _STYLE[p.kind]["s"] for p in pose_map.points])
    span = np.ptp(xy, axis=0)
    span[span == 0] = 1.0
    ax.set_xlim(xy[:, 0].min() - 0.12 * span[0], xy[:, 0].max() + 0.12 * span[0])
    ax.set_ylim(xy[:, 1].min() - 0.1 * span[1], xy[:, 1].max() + 0.1 * span[1])
    ratio = pose_map.fit.explained_variance_ratio
    ax.set_xlabel(f"PC1 ({100 * ratio[0]:.1f} % of variance)")
    ax.set_ylabel(f"PC2 ({100 * ratio[1]:.1f} % of variance)")
    ax.set_title(title, fontsize=9.5)
    ax.grid(True, linewidth=0.4, alpha=0.5)
    ax.axhline(0, color="black", linewidth=0.4, alpha=0.4, zorder=1)
    ax.axvline(0, color="black", linewidth=0.4, alpha=0.4, zorder=1)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False, borderaxespad=0)
    fig.tight_layout()
    names = [f"mean({p.name})" if p.kind == "dataset_mean" else p.name for p in pose_map.points]
    place_labels(fig, ax, xy, names, np.sqrt(sizes) / 2 * fig.dpi / 72.0 + 2.0, _LABEL_SIZE)
    with fileio.atomic_path(png) as tmp:
        fig.savefig(tmp, format=png.suffix.lstrip(".") or "png")
    plt.close(fig)
    json_path = png.with_suffix(".json")
    fileio.write_json(json_path, pose_map.as_json(), indent=1)
    return png, json_path
