"""Pose-set files (schema ``handprior.poses/1``): named 28-D start poses with their provenance.

::

    {"schema": "handprior.poses/1",
     "poses": [{"name": "pose01", "values": [28 floats, layout order, radians],
                "provenance": {"method": "...", ...}}, ...]}

``values`` is the only 28-number array of a pose; provenance refers to other poses by name. Loading validates
names (unique, non-empty), length, finiteness and joint limits, and every error names the file, the pose and
the field or joint.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import numpy as np

from handprior import fileio
from handprior.embodiment import DOF, JOINT_NAMES, Embodiment

SCHEMA = "handprior.poses/1"


class PoseFileError(ValueError):
    """A pose file or pose that violates the schema; the message names the file, pose and field or joint."""


@dataclass(frozen=True)
class Pose:
    """One named start pose: 28 joint positions (radians, layout order) and how it was made."""

    name: str
    values: np.ndarray
    provenance: dict[str, Any] = field(default_factory=dict)

    def as_json(self) -> dict:
        return {"name": self.name, "values": [float(v) for v in self.values], "provenance": self.provenance}


class PoseSet(Mapping[str, Pose]):
    """An ordered collection of uniquely named poses."""

    def __init__(self, poses: Iterable[Pose] = ()):
        self._poses: dict[str, Pose] = {}
        for pose in poses:
            self.add(pose)

    def add(self, pose: Pose) -> None:
        if pose.name in self._poses:
            raise PoseFileError(f"duplicate pose name {pose.name!r}")
        self._poses[pose.name] = pose

    def __getitem__(self, name: str) -> Pose:
        try:
            return self._poses[name]
        except KeyError:
            raise KeyError(f"unknown pose {name!r}: the set has {', '.join(self._poses) or 'no poses'}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._poses)

    def __len__(self) -> int:
        return len(self._poses)

    def values_by_name(self) -> dict[str, np.ndarray]:
        """name → 28-D array (copies)."""
        return {name: pose.values.copy() for name, pose in self._poses.items()}

    def select(self, names: Iterable[str]) -> "PoseSet":
        """The poses named, in the order given (unknown names raise ``KeyError`` naming them)."""
        return PoseSet(self[name] for name in names)

    def as_json(self) -> dict:
        return {"schema": SCHEMA, "poses": [p.as_json() for p in self._poses.values()]}

    def content_hash(self) -> str:
        """SHA-256 of the canonical JSON: identifies the pose set in manifests."""
        text = json.dumps(self.as_json(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def parse_pose(entry: Any, where: str, embodiment: Embodiment | None = None) -> Pose:
    """Validate one ``{"name", "values", "provenance"}`` entry; ``where`` prefixes error messages."""
    if not isinstance(entry, dict):
        raise PoseFileError(f"{where}: a pose must be an object with 'name' and 'values'")
    name = entry.get("name")
    if not isinstance(name, str) or not name.strip():
        raise PoseFileError(f"{where}: field 'name' must be a non-empty string")
    where = f"{where} (pose {name!r})"
    values = entry.get("values")
    if not isinstance(values, list):
        raise PoseFileError(f"{where}: field 'values' must be a list of {DOF} numbers")
    if len(values) != DOF:
        raise PoseFileError(f"{where}: field 'values' has {len(values)} values, expected {DOF}")
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise PoseFileError(f"{where}: field 'values'[{i}] ({JOINT_NAMES[i]}) is {v!r}, not a finite number")
    provenance = entry.get("provenance", {})
    if not isinstance(provenance, dict):
        raise PoseFileError(f"{where}: field 'provenance' must be an object")
    unknown = set(entry) - {"name", "values", "provenance"}
    if unknown:
        raise PoseFileError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}")
    array = np.asarray(values, dtype=float)
    if embodiment is not None:
        problems = embodiment.limit_violations(array)
        if problems:
            raise PoseFileError(f"{where}: " + "; ".join(problems))
    return Pose(name=name, values=array, provenance=provenance)


def load_pose_set(path: str | Path, embodiment: Embodiment | None = None) -> PoseSet:
    """Read and validate a pose file (limits are checked when ``embodiment`` is given)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise PoseFileError(f"{path}: no such pose file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise PoseFileError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise PoseFileError(f"{path}: field 'schema' must be {SCHEMA!r}")
    entries = doc.get("poses")
    if not isinstance(entries, list) or not entries:
        raise PoseFileError(f"{path}: field 'poses' must be a non-empty list")
    poses = PoseSet()
    for i, entry in enumerate(entries):
        pose = parse_pose(entry, f"{path}: poses[{i}]", embodiment)
        if pose.name in poses:
            raise PoseFileError(f"{path}: poses[{i}]: duplicate pose name {pose.name!r}")
        poses.add(pose)
    return poses


def save_pose_set(poses: PoseSet, path: str | Path) -> Path:
    """Write ``poses`` with :mod:`handprior.fileio`'s guarantee (temporary file, fsync, rename)."""
    path = Path(path)
    fileio.write_json(path, poses.as_json(), indent=1)
    return path
