"""Targeted pose augmentation: collection poses on either side of a weak pose along a principal component.

The paper added two collection poses on either side of right_real along PC1 (``right_real_pc1_minus`` /
``right_real_pc1_plus``) and raised its success from 30 % to 75 %. Here the poses sit at ±δ, ±2δ, … ±nδ (radians
along the unit component, in the PCA's joint space: all 28 joints or the 14 arm joints) from the centre pose. A pose
that is infeasible is pulled towards the centre (its offset shrunk by :data:`SHRINK` at a time, at most
:data:`MAX_SHRINKS` times); the offset reached is recorded.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from handprior.errors import InputError
from handprior.poses.pca import PCAFit
from handprior.poses.posefile import Pose

Feasibility = Callable[[np.ndarray], list[str]]

DEFAULT_DELTA_STD = 0.5
"""Without an explicit δ: this many standard deviations of the fitted states along the component."""
SHRINK = 0.8
MAX_SHRINKS = 10


def default_delta(fit: PCAFit, component: int) -> float:
    """:data:`DEFAULT_DELTA_STD` standard deviations of the fitted states along 1-based ``component``, radians."""
    fit.direction(component)  # validates the component
    return DEFAULT_DELTA_STD * float(np.sqrt(fit.explained_variance[component - 1]))


def augmentation_name(center: str, component: int, step: int) -> str:
    """``right_real_pc1_plus`` for step +1, ``right_real_pc1_minus2`` for step −2."""
    suffix = "plus" if step > 0 else "minus"
    return f"{center}_pc{component}_{suffix}{abs(step) if abs(step) > 1 else ''}"


def augmentation_poses(
    center: Pose,
    fit: PCAFit,
    fit_name: str,
    component: int = 1,
    delta: float | None = None,
    n: int = 1,
    feasible: Feasibility | None = None,
) -> list[Pose]:
    """Poses at +δ, −δ, +2δ, −2δ, … ±nδ from ``center`` along ``component`` of ``fit``.

    Args:
        fit_name: what the PCA was fitted on, for provenance.
        delta: step, radians along the unit component (default :func:`default_delta`).
        feasible: when given, infeasible poses are pulled towards the centre until feasible.
    """
    direction = fit.direction(component)
    delta = default_delta(fit, component) if delta is None else float(delta)
    if not delta > 0:
        raise InputError(f"delta must be positive, got {delta}")
    if n < 1:
        raise InputError(f"n must be at least 1, got {n}")
    out = []
    for magnitude in range(1, n + 1):
        for sign in (1, -1):
            step = sign * magnitude
            name = augmentation_name(center.name, component, step)
            offset = step * delta
            shrinks = 0
            values = center.values + offset * direction
            while feasible is not None and (problems := feasible(values)):
                if shrinks == MAX_SHRINKS:
                    raise InputError(
                        f"{name}: infeasible even at {abs(offset):.4f} rad from {center.name} ({'; '.join(problems)})"
                    )
                offset *= SHRINK
                shrinks += 1
                values = center.values + offset * direction
            provenance = {
                "method": "augment",
                "around": center.name,
                "fit": fit_name,
                "space": fit.space,
                "component": component,
                "step": step,
                "delta": delta,
                "offset": offset,
                "shrunk": shrinks > 0,
            }
            out.append(Pose(name, values, provenance))
    return out
