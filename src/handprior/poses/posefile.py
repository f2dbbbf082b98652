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
from typing import Any, Iterable, Iterator, Mapping, Sequence

import numpy as np
import orjson

from handprior.errors import HandpriorError, UnknownNameError
from handprior import fileio
from handprior.embodiment import DOF, JOINT_NAMES, Embodiment

SCHEMA = "handprior.poses/1"


class PoseFileError(HandpriorError, ValueError):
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
            raise UnknownNameError(f"unknown pose {name!r}: {self.describe_names()}") from None

    def __contains__(self, name: object) -> bool:  # Mapping's default goes through __getitem__'s message
        return name in self._poses

    def describe_names(self, shown: int = 20) -> str:
        """``the set has a, b, c`` — at most ``shown`` names, so a message stays short for a huge set."""
        names = list(self._poses)
        if not names:
            return "the set has no poses"
        more = f", … ({len(names)} poses)" if len(names) > shown else ""
        return "the set has " + ", ".join(names[:shown]) + more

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

    def differences(self, other: "PoseSet", tolerance: float) -> list[str]:
        """What tells ``other`` apart from this set, one line each (empty when nothing does): the names and their
        order and every pose's provenance exactly, joint values only where they are more than ``tolerance``
        radians apart (values derived through BLAS/LAPACK differ in their last bits from one CPU to another)."""
        if list(self) != list(other):
            return [f"the poses are {', '.join(other)}, not {', '.join(self)}"]
        found = []
        for name, pose in self._poses.items():
            theirs = other[name]
            if theirs.provenance != pose.provenance:
                found.append(f"{name}: provenance {theirs.provenance} instead of {pose.provenance}")
            gap = np.nan_to_num(np.abs(np.asarray(theirs.values, dtype=float) - pose.values), nan=np.inf)
            if gap.max() > tolerance:
                joint = int(np.argmax(gap))
                found.append(f"{name}: {JOINT_NAMES[joint]} differs by {gap[joint]:.3g} rad (tolerance {tolerance:g})")
        return found

    def content_hash(self) -> str:
        """SHA-256 of the canonical JSON (sorted keys, no spaces, shortest float repr): identifies the pose
        set in manifests. Serialised by orjson straight from the arrays: 100,000 poses hash in well under 1 s."""
        doc = {"schema": SCHEMA, "poses": [
            {"name": p.name, "values": p.values, "provenance": p.provenance} for p in self._poses.values()
        ]}
        options = orjson.OPT_SORT_KEYS | orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS
        return hashlib.sha256(orjson.dumps(doc, option=options)).hexdigest()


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


def _loads(data: bytes) -> Any:
    """Parse JSON with orjson (several times faster on large pose sets); the standard parser decides what orjson
    refuses (``NaN`` literals, huge integers), so messages and accepted files stay those of :mod:`json`."""
    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError:
        return json.loads(data)


def load_pose_set(path: str | Path, embodiment: Embodiment | None = None) -> PoseSet:
    """Read and validate a pose file (limits are checked when ``embodiment`` is given)."""
    path = Path(path)
    try:
        doc = _loads(path.read_bytes())
    except FileNotFoundError:
        raise PoseFileError(f"{path}: no such pose file") from None
    except IsADirectoryError:
        raise PoseFileError(f"{path}: is a directory, not a pose file") from None
    except OSError as exc:
        raise PoseFileError(f"{path}: cannot read the pose file ({exc.strerror or exc})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise PoseFileError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise PoseFileError(f"{path}: field 'schema' must be {SCHEMA!r}")
    entries = doc.get("poses")
    if not isinstance(entries, list) or not entries:
        raise PoseFileError(f"{path}: field 'poses' must be a non-empty list")
    return _parse_entries(entries, path, embodiment)


_ENTRY_FIELDS = frozenset({"name", "values", "provenance"})
_NUMBER_TYPES = frozenset({int, float})


def _parse_entries(entries: list, path: Path, embodiment: Embodiment | None) -> PoseSet:
    """Validate every entry in one pass: cheap structural checks per pose, then finiteness and joint limits
    on the whole (n, 28) array at once. An entry that fails is re-parsed by :func:`parse_pose`, whose message
    names the pose and the field or joint; 100,000 poses load in about a second."""
    for i, entry in enumerate(entries):
        values = entry.get("values") if isinstance(entry, dict) else None
        name = entry.get("name") if isinstance(entry, dict) else None
        if not (
            isinstance(name, str) and name.strip() and entry.keys() <= _ENTRY_FIELDS
            and isinstance(values, list) and len(values) == DOF and set(map(type, values)) <= _NUMBER_TYPES
            and isinstance(entry.get("provenance", {}), dict)
        ):
            parse_pose(entry, f"{path}: poses[{i}]", embodiment)  # raises, naming what is wrong
    array = np.array([entry["values"] for entry in entries], dtype=np.float64)
    bad = ~np.isfinite(array).all(axis=1)
    if embodiment is not None:
        tol = embodiment.LIMIT_TOLERANCE
        bad |= ((array < embodiment.lower - tol) | (array > embodiment.upper + tol)).any(axis=1)
    for i in np.flatnonzero(bad)[:1]:
        parse_pose(entries[i], f"{path}: poses[{i}]", embodiment)  # raises, naming the joint
    poses = PoseSet()
    for i, entry in enumerate(entries):
        if entry["name"] in poses:
            raise PoseFileError(f"{path}: poses[{i}]: duplicate pose name {entry['name']!r}")
        poses.add(Pose(name=entry["name"], values=array[i].copy(), provenance=entry.get("provenance", {})))
    return poses


def save_pose_set(poses: PoseSet, path: str | Path) -> Path:
    """Write ``poses`` with :mod:`handprior.fileio`'s guarantee (temporary file, fsync, rename)."""
    path = Path(path)
    fileio.write_json(path, poses.as_json(), indent=1)
    return path


def poses_from_names(names: Sequence[str], pose_set: PoseSet) -> dict[str, tuple[float, ...]]:
    """The named poses (in the order given) as tuples; an unknown name raises ``KeyError`` naming it."""
    missing = [n for n in names if n not in pose_set]
    if missing:
        raise UnknownNameError(f"--select: unknown pose(s) {', '.join(map(repr, missing))}: {pose_set.describe_names()}")
    return {n: tuple(float(v) for v in pose_set[n].values) for n in names}
