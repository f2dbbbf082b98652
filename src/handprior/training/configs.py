"""The paper's nine training configurations (Table II, "Training configurations used in the comparative
experiments") as named dataset mixtures: ``handprior train --config B2 --groups DIR``.

A configuration is a list of parts, each a dataset *group* of the paper with a camera format:

======  ===================================  ==========================================  ==============
ID      training data                        camera                                      sim ratio
======  ===================================  ==========================================  ==============
A1      P_sim                                H                                           100 %
A2      P_sim                                W                                           100 %
B1      P_sim + P_real                       H                                           natural
B2      P_sim + 7-task                       H                                           natural
B3      P_sim + 13-common                    H                                           natural
C1      P_sim + P_real                       P_sim W, P_real Z                           natural
C2      P_sim + 13-all                       P_sim W, 7-task Z, non-pick W               natural
D       P_sim + 7-task                       H                                           α = 45.5 %
E       P_sim + 7-task                       P_sim W, 7-task Z                           α = 45.5 %
======  ===================================  ==========================================  ==============

P_sim is the target task (its share is the sim ratio); the natural ratio follows from frame counts
(:func:`handprior.data.mixture.mixture_weights`). The format ``keep`` (13-all) gives each dataset of the group W
if it has both wrist videos and Z otherwise — the paper's "actual wrist observations where available, missing
streams zero-filled".

Groups are found by :func:`resolve_groups`: a directory holding one entry per group name (a LeRobot dataset, or a
directory of LeRobot datasets), or a JSON study file mapping group names to a dataset path or a list of them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Mapping, Sequence, Union

from handprior.data.mixture import CameraFormat, DatasetEntry, dataset_has_wrist
from handprior.errors import InputError
from handprior.data.writer import INFO

GROUPS = ("P_sim", "P_real", "7-task", "13-common", "13-all")
"""The paper's dataset groups (Table I); P_sim is the target task."""
TARGET_GROUP = "P_sim"
REWEIGHTED_SIM_RATIO = 0.455
"""α of D and E: comparable to the ≈ 45 % natural sim ratio of B1 / C1."""
KEEP = "keep"
"""A part's format that keeps each dataset's own streams: W where it has both wrist videos, Z otherwise."""
PartFormat = Union[CameraFormat, Literal["keep"]]


@dataclass(frozen=True)
class Part:
    """One group of a configuration and the camera format its datasets are trained with."""

    group: str
    camera_format: PartFormat


@dataclass(frozen=True)
class TrainingConfiguration:
    """One row of Table II: ``sim_ratio`` ``None`` means the natural ratio."""

    name: str
    parts: tuple[Part, ...]
    sim_ratio: float | None = None

    @property
    def training_data(self) -> str:
        return " + ".join(p.group for p in self.parts)

    @property
    def camera(self) -> str:
        """The Table II camera column: one letter if every part has the same format, else per group."""
        formats = {p.camera_format for p in self.parts}
        if len(formats) == 1:
            return formats.pop()
        return ", ".join(f"{p.group}: {'W / Z' if p.camera_format == 'keep' else p.camera_format}" for p in self.parts)

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "training_data": self.training_data,
            "camera": self.camera,
            "parts": [{"group": p.group, "camera_format": p.camera_format} for p in self.parts],
            "sim_ratio": self.sim_ratio,
        }


def _config(name: str, *parts: tuple[str, PartFormat], sim_ratio: float | None = None) -> TrainingConfiguration:
    return TrainingConfiguration(name, tuple(Part(g, f) for g, f in parts), sim_ratio)


CONFIGURATIONS: dict[str, TrainingConfiguration] = {
    c.name: c
    for c in (
        _config("A1", ("P_sim", "H")),
        _config("A2", ("P_sim", "W")),
        _config("B1", ("P_sim", "H"), ("P_real", "H")),
        _config("B2", ("P_sim", "H"), ("7-task", "H")),
        _config("B3", ("P_sim", "H"), ("13-common", "H")),
        _config("C1", ("P_sim", "W"), ("P_real", "Z")),
        _config("C2", ("P_sim", "W"), ("13-all", KEEP)),
        _config("D", ("P_sim", "H"), ("7-task", "H"), sim_ratio=REWEIGHTED_SIM_RATIO),
        _config("E", ("P_sim", "W"), ("7-task", "Z"), sim_ratio=REWEIGHTED_SIM_RATIO),
    )
}
"""Table II by ID."""


def configuration(name: str) -> TrainingConfiguration:
    """The configuration called ``name`` (case-insensitive); ``ValueError`` lists the known ones."""
    found = {k.upper(): v for k, v in CONFIGURATIONS.items()}.get(name.strip().upper())
    if found is None:
        raise InputError(f"--config {name!r}: unknown; choose from {', '.join(CONFIGURATIONS)}")
    return found


def _is_dataset(path: Path) -> bool:
    return (path / INFO).is_file()


def _datasets_in(path: Path, group: str, source: Path) -> list[Path]:
    """``path`` if it is a LeRobot dataset, else the datasets directly inside it (sorted by name)."""
    if _is_dataset(path):
        return [path]
    inside = sorted(p for p in path.iterdir() if p.is_dir() and _is_dataset(p)) if path.is_dir() else []
    if not inside:
        raise InputError(f"{source}: group {group!r} at {path}: not a LeRobot dataset nor a directory of them")
    return inside


def resolve_groups(source: str | Path, groups: Sequence[str] = GROUPS) -> dict[str, list[Path]]:
    """Dataset paths of each of ``groups``, from a groups directory or a JSON study file (see the module
    docstring). Relative paths in a study file are relative to the file. Raises ``ValueError`` naming the
    missing group."""
    source = Path(source)
    if source.is_file():
        try:
            mapping = json.loads(source.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{source}: not valid JSON ({exc})") from None
        if not isinstance(mapping, Mapping):
            raise InputError(f"{source}: expected an object mapping group names to dataset paths")
        found = {}
        for group in groups:
            if group not in mapping:
                raise InputError(f"{source}: no group {group!r} (has {', '.join(mapping) or 'none'})")
            paths = mapping[group] if isinstance(mapping[group], list) else [mapping[group]]
            if not paths or not all(isinstance(p, str) and p for p in paths):
                raise InputError(f"{source}: group {group!r} must be a dataset path or a list of them, got "
                                 f"{json.dumps(mapping[group])}")
            found[group] = [q for p in paths for q in _datasets_in(source.parent / p, group, source)]
        return found
    if not source.is_dir():
        raise InputError(f"--groups {source}: no such directory or study file")
    missing = [g for g in groups if not (source / g).exists()]
    if missing:
        raise InputError(f"--groups {source}: no {', '.join(missing)} (expected {source}/<group> for each group)")
    return {g: _datasets_in(source / g, g, source) for g in groups}


def configuration_entries(config: TrainingConfiguration, groups: Mapping[str, Sequence[Path]]) -> list[DatasetEntry]:
    """The ``--dataset`` entries of ``config``: its parts' datasets in order, P_sim first (the target task)."""
    entries = []
    for part in config.parts:
        for path in groups[part.group]:
            has_wrist = dataset_has_wrist(path)
            camera_format = ("W" if has_wrist else "Z") if part.camera_format == KEEP else part.camera_format
            if camera_format == "W" and not has_wrist:
                raise InputError(f"--config {config.name}: {part.group} dataset {path} has no wrist videos for W")
            entries.append(DatasetEntry(Path(path), camera_format, target_task=part.group == TARGET_GROUP))
    return entries
