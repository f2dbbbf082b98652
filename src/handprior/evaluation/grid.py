"""The runner's planner and its one seed rule: the evaluation grid and the demonstration grid.

The evaluation grid is policies × poses × apple locations × conditions × episodes, paired by seed.

Episode ``k`` of every cell gets the same seed — a function of the run's base seed, the apple location and
``k`` only — so the apple placement (the env's seeded jitter) is identical across policies, poses and
conditions, and any condition pairs with its baseline episode by episode. The execution order is shuffled
with a seeded generator so slow drift (thermal throttling, a server warming up) cannot masquerade as an effect.

Conditions: ``none`` (full observation), the wrist masks ``wrist_mask_left|right|both``, and pose
interventions — named poses (e.g. ``teleop_default+swap[R3,R5]<-right_sim``) whose provenance names their
base pose; such an episode is recorded under its base pose with the intervention's name as its condition.

The demonstration grid (``handprior collect``) is poses × apple locations × demonstrations k, in that order;
a demonstration that fails is redrawn with the next attempt's seed (:func:`demonstration_seed`).

Seeds. Every seed is :func:`derived_seed` of a key naming what it seeds, so it depends on nothing but that key
(not on the worker, the backend or what ran before): an evaluation episode's key is (base seed, apple location,
k), a demonstration attempt's is (collect seed, pose, apple location, k, attempt).
"""

from __future__ import annotations

import hashlib
import random
from dataclasses import dataclass
from typing import Iterable, Sequence


from handprior.errors import InputError
from handprior.interventions.pose_conditions import PoseIntervention
from handprior.vocabulary import NO_CONDITION, WRIST_MASK_CONDITION_PREFIX, WRIST_MASKS


@dataclass(frozen=True)
class EpisodeTask:
    """One episode to run.

    Attributes:
        policy: the policy's name (its spec is looked up by name in the run's settings).
        pose: the base pose's name (cell key).
        pose_values: the 28 start joint positions actually used (radians).
        apple_location: ``left``, ``center`` or ``right``.
        condition: ``none``, ``wrist_mask_*`` or a pose intervention's name.
        episode_index: k within the cell.
        seed: the episode's seed (shared by episode k of every cell with this apple location).
    """

    policy: str
    pose: str
    pose_values: tuple[float, ...]
    apple_location: str
    condition: str
    episode_index: int
    seed: int

    @property
    def wrist_mask(self) -> str | None:
        """The wrist mask of a masking condition, else ``None``."""
        if self.condition.startswith(WRIST_MASK_CONDITION_PREFIX):
            return self.condition[len(WRIST_MASK_CONDITION_PREFIX) :]
        return None


def derived_seed(key: str) -> int:
    """The seed named by ``key``: a 32-bit integer, the first four bytes of its SHA-256 (little-endian)."""
    return int.from_bytes(hashlib.sha256(key.encode()).digest()[:4], "little")


def episode_seed(base_seed: int, apple_location: str, episode_index: int) -> int:
    """The seed of episode ``episode_index`` with the apple at ``apple_location`` (stable across processes)."""
    return derived_seed(f"{base_seed}|{apple_location}|{episode_index}")


def demonstration_seed(collect_seed: int, pose: str, apple_location: str, demo_index: int, attempt: int) -> int:
    """The seed of one demonstration attempt, determined by its arguments alone."""
    return derived_seed(
        f"handprior.collect/{int(collect_seed)}/{pose}/{apple_location}/{int(demo_index)}/{int(attempt)}"
    )


def mask_condition(mask: str) -> str:
    """The condition name of a wrist mask (``left`` → ``wrist_mask_left``)."""
    if mask not in WRIST_MASKS:
        raise InputError(f"unknown wrist mask {mask!r}: expected none or one of {', '.join(WRIST_MASKS)}")
    return WRIST_MASK_CONDITION_PREFIX + mask


MAX_EPISODE_INDEX = 10**9
"""Largest episode index: beyond any run, and exact in every integer and float column that carries it."""


def check_episode_range(episode_start: int, episodes: int) -> None:
    """Refuse episode indices ``episode_start .. episode_start + episodes - 1`` outside 0 .. MAX_EPISODE_INDEX."""
    if episode_start < 0:
        raise InputError(f"--episode-start must be 0 or more, got {episode_start}")
    if episodes < 1 or episode_start + episodes - 1 > MAX_EPISODE_INDEX:
        raise InputError(f"--episode-start {episode_start} --episodes {episodes}: episode indices run from 0 to "
                         f"{MAX_EPISODE_INDEX:,}; give a smaller start")


def build_grid(
    policies: Sequence[str],
    poses: dict[str, Sequence[float]],
    locations: Sequence[str],
    episodes: int,
    masks: Sequence[str] = (NO_CONDITION,),
    interventions: Iterable[PoseIntervention] = (),
    base_seed: int = 0,
    episode_start: int = 0,
) -> list[EpisodeTask]:
    """Every episode of the run, in a seeded shuffled order: indices ``episode_start`` ..
    ``episode_start + episodes - 1`` of every cell (a later start gives fresh episodes that still pair
    across conditions, since a seed depends on the base seed, the location and the index only).

    Masks apply to the base poses; each pose intervention runs without a mask for every policy and location.
    """
    check_episode_range(episode_start, episodes)
    conditions = [NO_CONDITION if m == NO_CONDITION else mask_condition(m) for m in masks]
    starts: list[tuple[str, tuple[float, ...], str]] = [
        (name, tuple(map(float, values)), c) for name, values in poses.items() for c in conditions
    ]
    starts += [(iv.base, tuple(map(float, iv.values)), iv.name) for iv in interventions]
    tasks = [
        EpisodeTask(policy, pose, values, location, condition, k, episode_seed(base_seed, location, k))
        for policy in policies
        for pose, values, condition in starts
        for location in locations
        for k in range(episode_start, episode_start + episodes)
    ]
    random.Random(base_seed).shuffle(tasks)
    return tasks


@dataclass(frozen=True)
class DemonstrationTask:
    """One demonstration to record: a cell of the demonstration grid and the dataset index it commits under.

    Attributes:
        pose: the pose's name.
        pose_values: its 28 joint positions (radians, DESIGN order).
        apple_location: ``left``, ``center`` or ``right``.
        demo_index: k within the (pose, location) cell.
        episode_index: the dataset episode index (assigned when the plan meets the dataset; -1 before).
    """

    pose: str
    pose_values: tuple[float, ...]
    apple_location: str
    demo_index: int
    episode_index: int = -1

    @property
    def cell(self) -> tuple[str, str, int]:
        """(pose, apple location, k): what identifies the demonstration in the dataset."""
        return self.pose, self.apple_location, self.demo_index


def build_demonstration_grid(
    poses: dict[str, Sequence[float]], locations: Sequence[str], episodes: int
) -> list[DemonstrationTask]:
    """Every demonstration of a collection, in plan order: pose, then location, then k."""
    return [
        DemonstrationTask(pose, tuple(map(float, values)), location, k)
        for pose, values in poses.items()
        for location in locations
        for k in range(episodes)
    ]
