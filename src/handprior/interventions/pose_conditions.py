"""Pose interventions as conditions: a counterfactual start pose evaluated under its base pose's cell.

A pose file of counterfactuals (``handprior poses swap``'s, see :mod:`handprior.interventions.pose_swap`) names
each intervention's base pose in its provenance; ``eval --interventions`` runs every such pose as a condition of
its base pose, its episodes recorded under the base pose with the intervention's name as their condition.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import numpy as np

from handprior.errors import InputError


@dataclass(frozen=True)
class PoseIntervention:
    """A counterfactual start pose evaluated as a condition of its base pose."""

    name: str
    base: str
    values: tuple[float, ...]


def pose_interventions(file_poses: Iterable[Any], base_poses: Mapping[str, Any], path: str | Path
                       ) -> Iterator[PoseIntervention]:
    """Pose interventions from the poses of a pose file (e.g. ``handprior poses swap``'s, each with ``name``,
    ``values`` and ``provenance``): every pose whose provenance names a base pose. Other poses in the file (the
    swap's base and source) must equal the evaluated poses (``base_poses``, by name) of the same name."""
    for pose in file_poses:
        base = pose.provenance.get("base")
        if not base:
            same = pose.name in base_poses and np.array_equal(base_poses[pose.name].values, pose.values)
            if not same:
                raise InputError(
                    f"{path}: pose {pose.name!r} has no 'base' in its provenance and is not an evaluated pose"
                )
            continue
        if base not in base_poses:
            raise InputError(f"{path}: pose {pose.name!r}: base pose {base!r} is not in the evaluated pose set")
        yield PoseIntervention(name=pose.name, base=base, values=tuple(float(v) for v in pose.values))
