"""Initial states: the first frame of ``observation.state`` of every episode of one or more datasets.

Derivations (``right_sim``, ``teleop_default``, ``dataset_mean``, the PCA fit, …) depend on a dataset only through
these first frames and the episodes' apple locations, so they are pure functions of :class:`InitialStates`. The
shipped default pose set keeps the initial states it was derived from in ``default_initial_states.json``
(schema ``handprior.initial_states/1``), which lets a fast test re-derive the shipped poses without collecting.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Sequence

import numpy as np

from handprior.errors import InputError
from handprior import fileio
from handprior.embodiment import DOF

SCHEMA = "handprior.initial_states/1"
SHIPPED_FILE = "default_initial_states.json"


@dataclass(frozen=True)
class EpisodeRef:
    """Where a first frame came from: the dataset (a path, or a built-in part such as ``builtin:coupled/right_sim``),
    the episode index in it, and the episode's collect seed when the dataset records one."""

    dataset: str
    episode_index: int
    seed: int | None = None

    def as_json(self) -> dict:
        out = {"dataset": self.dataset, "episode_index": self.episode_index}
        if self.seed is not None:
            out["seed"] = self.seed
        return out


@dataclass(frozen=True)
class InitialStates:
    """First frames of a set of episodes, in dataset order (datasets as given, episodes by index).

    Attributes:
        name: what these states are called in provenance (``builtin:coupled`` or the dataset paths).
        states: (N, 28) joint positions, radians, layout order.
        apple_locations: the episodes' ``apple_location`` (``""`` where a dataset does not record it).
        episodes: where each state came from.
    """

    name: str
    states: np.ndarray
    apple_locations: tuple[str, ...]
    episodes: tuple[EpisodeRef, ...]

    def __post_init__(self) -> None:
        n = len(self.episodes)
        if self.states.shape != (n, DOF) or len(self.apple_locations) != n:
            raise ValueError(f"{self.name}: {self.states.shape} states for {n} episodes")

    def __len__(self) -> int:
        return len(self.episodes)

    @property
    def sources(self) -> tuple[str, ...]:
        """The datasets, in order."""
        return tuple(dict.fromkeys(ref.dataset for ref in self.episodes))

    def at_location(self, location: str) -> InitialStates:
        """The episodes whose apple was at ``location`` (``"left"``: the left-target episodes)."""
        keep = [i for i, loc in enumerate(self.apple_locations) if loc == location]
        return InitialStates(
            name=self.name,
            states=self.states[keep],
            apple_locations=tuple(self.apple_locations[i] for i in keep),
            episodes=tuple(self.episodes[i] for i in keep),
        )

    @staticmethod
    def concatenate(name: str, parts: Sequence[InitialStates]) -> InitialStates:
        return InitialStates(
            name=name,
            states=np.concatenate([p.states for p in parts]) if parts else np.empty((0, DOF)),
            apple_locations=tuple(loc for p in parts for loc in p.apple_locations),
            episodes=tuple(ref for p in parts for ref in p.episodes),
        )

    def as_json(self) -> dict:
        return {
            "name": self.name,
            "episodes": [
                {**ref.as_json(), "apple_location": loc, "state": [float(v) for v in state]}
                for ref, loc, state in zip(self.episodes, self.apple_locations, self.states)
            ],
        }

    @staticmethod
    def from_json(doc: dict, where: str) -> InitialStates:
        try:
            rows = doc["episodes"]
            states = np.array([row["state"] for row in rows], dtype=float).reshape(len(rows), DOF)
            refs = tuple(EpisodeRef(row["dataset"], int(row["episode_index"]), row.get("seed")) for row in rows)
            return InitialStates(str(doc["name"]), states, tuple(row["apple_location"] for row in rows), refs)
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{where}: not a {SCHEMA} initial-states entry ({exc})") from None


def read_initial_states(
    dataset_dirs: Sequence[str | Path], name: str | None = None, labels: Sequence[str] | None = None
) -> InitialStates:
    """First frames of every episode of LeRobot datasets (via :func:`handprior.data.lerobot.open_dataset`).

    Args:
        dataset_dirs: the datasets, in order.
        name: the name of the whole (default: the paths joined by ``+``).
        labels: how each dataset is referred to in provenance (default: its path as given).

    Raises ``ValueError`` naming the dataset and episode when an episode has no first frame (the reader refuses
    non-finite states itself).
    """
    from handprior.data.lerobot import STATE, open_dataset

    labels = [str(d) for d in dataset_dirs] if labels is None else list(labels)
    parts = []
    for directory, label in zip(dataset_dirs, labels):
        dataset = open_dataset(directory)
        frames = dataset.read_frames()
        first = frames["frame_index"] == 0
        states = frames[STATE][first].astype(float)
        episode_indices = frames["episode_index"][first]
        by_index = {e["episode_index"]: e for e in dataset.episodes}
        missing = sorted(set(by_index) - set(episode_indices.tolist()))
        if missing:
            raise InputError(f"{directory}: episode {missing[0]} has no frame 0")
        refs, locations = [], []
        for k in episode_indices.tolist():
            episode = by_index[k]
            seed = episode.get("seed")
            refs.append(EpisodeRef(label, int(k), None if seed is None else int(seed)))
            locations.append(str(episode.get("apple_location") or ""))
        parts.append(InitialStates(label, states, tuple(locations), tuple(refs)))
    return InitialStates.concatenate(name or "+".join(labels), parts)


def dataset_first_frames(dataset_dirs: Sequence[str | Path]) -> dict[str, np.ndarray]:
    """Dataset label → its episodes' first frames (N, 28), for PCA maps.

    The label is the directory's name, or its last two path parts when two datasets share a name.
    """
    paths = [Path(d).resolve() for d in dataset_dirs]
    names = [p.name for p in paths]
    out = {}
    for directory, path, name in zip(dataset_dirs, paths, names):
        states = read_initial_states([directory]).states
        if not len(states):
            raise InputError(f"{directory}: the dataset has no episodes")
        out[f"{path.parent.name}/{name}" if names.count(name) > 1 else name] = states
    return out


def save_initial_states(roles: dict[str, InitialStates], path: str | Path) -> Path:
    """Write role → initial states (``coupled``, ``real``, ``training``) as a ``handprior.initial_states/1`` file."""
    path = Path(path)
    doc = {"schema": SCHEMA, "roles": {role: states.as_json() for role, states in roles.items()}}
    fileio.write_json(path, doc, indent=1)
    return path


def load_initial_states(path: str | Path | None = None) -> dict[str, InitialStates]:
    """Read a ``handprior.initial_states/1`` file; without ``path``, the one shipped with the default pose set."""
    if path is None:
        text = resources.files("handprior.poses").joinpath(SHIPPED_FILE).read_text()
        where = f"handprior.poses/{SHIPPED_FILE}"
    else:
        text, where = Path(path).read_text(), str(path)
    doc = json.loads(text)
    if doc.get("schema") != SCHEMA:
        raise InputError(f"{where}: field 'schema' must be {SCHEMA!r}")
    roles = {role: InitialStates.from_json(entry, f"{where}: roles.{role}") for role, entry in doc["roles"].items()}
    for role, states in roles.items():
        if not np.all(np.isfinite(states.states)):
            raise InputError(f"{where}: roles.{role} holds a non-finite state")
    return roles
