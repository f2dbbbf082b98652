"""The paper's stand-in dataset groups, collected in the built-in simulator: P_sim, P_real, 7-task, 13-common, 13-all.

======== ================================================================= ==========================
group    datasets                                                          ``--dataset`` formats
======== ================================================================= ==========================
P_sim    PickApple from pose01–08 × apple left/right (the diversified       H (A1) or W (A2)
         design), head + wrist cameras
P_real   the teleop-like PickApple set (the stand-in real design), head     H (or Z next to a W set)
         camera only
7-task   the seven pick-type auxiliary tasks, head camera only              H each
13-common the 7 pick-type + the 6 non-pick auxiliary tasks, head camera     H each
13-all   the same 13, with the non-pick tasks' wrist streams kept           H (pick), W (non-pick)
======== ================================================================= ==========================

Every dataset is a LeRobot v2.1 dataset written by :func:`handprior.evaluation.collect.collect_dataset` (one per task,
under ``ROOT/tasks/<Task>``; P_sim under ``ROOT/P_sim``, P_real under ``ROOT/P_real``), so the groups share data:
13-common and 13-all are the same 13 datasets, read with or without the non-pick tasks' wrist cameras.
Auxiliary tasks start from pose01–08 at each of their locations, with the task's clean expert and the
PickApple collection defaults (apple jitter 1.5 cm). ``ROOT/groups.json`` lists every dataset (task,
instruction, cameras, episodes, frames) and, per group, the ``handprior train --dataset`` arguments.

Collecting again resumes: every dataset is resumable (:mod:`handprior.evaluation.collect`), and datasets already complete
add nothing. A dataset the caller already has can stand in for one of them (``reuse``): ``handprior demo
--configs`` passes its own diversified and real datasets as P_sim and P_real, which the groups would otherwise
collect again with the same designs and seeds (byte-identical, 6 min at full size). Such a dataset is read as it
is, never added to.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

from handprior import IMAGE_SIZE, fileio
from handprior.errors import InputError
from handprior.data.lerobot import open_dataset
from handprior.data.v21 import ALL_CAMERAS, HIGH_CAMERAS, parse_cameras, video_key
from handprior.designs.collect import collect_configs
from handprior.evaluation.collect import CollectConfig, CollectSummary, collect_dataset
from handprior.poses.builtin_datasets import DIVERSIFIED, REAL
from handprior.poses.diversified import diversified_poses
from handprior.sim.tasks import TARGET_TASK, TASKS, task_names

GROUPS_SCHEMA = "handprior.groups/1"
MANIFEST = "groups.json"
GROUP_NAMES = ("P_sim", "P_real", "7-task", "13-common", "13-all")
AUXILIARY_SEED = 7000
"""Collection seed of the first auxiliary task; the k-th task in registry order uses AUXILIARY_SEED + k."""
FULL_CELLS = 48
"""Episodes per auxiliary task at full size: pose01–08 × its locations, ≥ 48 (3 per cell for two locations,
2 for three)."""
QUICK_POSES = ("pose01", "pose05")
"""``--quick``: auxiliary tasks start from these two poses, one episode per (pose, location)."""
QUICK_EPISODES = {"P_sim": 1, "P_real": 1}
"""``--quick``: episodes per (pose, location) of P_sim and P_real."""


@dataclass(frozen=True)
class GroupDataset:
    """One dataset of the groups: where it goes, what collects it, the format the groups read it in.

    Attributes:
        name: ``P_sim``, ``P_real`` or the auxiliary task's name.
        config: its collection.
        group_format: camera format the 7-task / 13-common groups use (``H``), or the 13-all one.
        all_format: camera format in 13-all (``W`` for non-pick tasks, whose wrist streams it keeps).
    """

    name: str
    config: CollectConfig
    group_format: str = "H"
    all_format: str = "H"


def group_datasets(
    root: str | Path, quick: bool = False, workers: int = 1, image_size: tuple[int, int] = IMAGE_SIZE
) -> dict[str, GroupDataset]:
    """Every dataset the five groups need, by name, configured to collect under ``root``."""
    root = Path(root)
    datasets: dict[str, GroupDataset] = {}
    for name, design in (("P_sim", DIVERSIFIED), ("P_real", REAL)):
        (config,) = collect_configs(design, root, workers=workers, image_size=image_size)
        config = replace(config, out=root / name, episodes=QUICK_EPISODES[name] if quick else config.episodes)
        datasets[name] = GroupDataset(name, config)
    poses = diversified_poses()
    if quick:
        poses = {name: poses[name] for name in QUICK_POSES}
    for k, name in enumerate(task_names(auxiliary=True)):
        task = TASKS[name]
        per_cell = 1 if quick else -(-FULL_CELLS // (len(poses) * len(task.locations)))
        nonpick = task.kind == "nonpick"
        config = CollectConfig(
            poses={p: tuple(v) for p, v in poses.items()}, locations=task.locations, episodes=per_cell,
            out=root / "tasks" / name, cameras=ALL_CAMERAS if nonpick else HIGH_CAMERAS, image_size=image_size,
            workers=workers, seed=AUXILIARY_SEED + k, task=name,
        )
        datasets[name] = GroupDataset(name, config, all_format="W" if nonpick else "H")
    return datasets


def group_members(datasets: dict[str, GroupDataset]) -> dict[str, list[str]]:
    """Group name → its ``--dataset`` arguments (``PATH:FORMAT``), P_sim as W (use ``:H`` for A1)."""
    pick = [d for d in datasets.values() if d.name in task_names("pick", auxiliary=True)]
    aux = [d for d in datasets.values() if d.name in task_names(auxiliary=True)]
    return {
        "P_sim": [f"{datasets['P_sim'].config.out}:W"],
        "P_real": [f"{datasets['P_real'].config.out}:H"],
        "7-task": [f"{d.config.out}:{d.group_format}" for d in pick],
        "13-common": [f"{d.config.out}:{d.group_format}" for d in aux],
        "13-all": [f"{d.config.out}:{d.all_format}" for d in aux],
    }


def build_groups(
    root: str | Path,
    quick: bool = False,
    workers: int = 1,
    image_size: tuple[int, int] = IMAGE_SIZE,
    on_dataset: Callable[[str, CollectConfig], None] | None = None,
    on_episode: Callable[[str, CollectSummary], None] | None = None,
    reuse: Mapping[str, str | Path] | None = None,
) -> dict:
    """Collect every dataset of the groups under ``root`` (resuming what is there) and write ``groups.json``.

    Args:
        root: the groups' directory.
        quick: small sizes (:data:`QUICK_EPISODES`, :data:`QUICK_POSES`) for a check of the whole pipeline.
        workers: collection processes per dataset.
        image_size: camera image size, pixels.
        on_dataset: called with (name, config) before each dataset is collected.
        on_episode: called with (name, running summary) after each committed episode.
        reuse: dataset name (``P_sim``, ``P_real`` or a task) → an existing dataset used instead of collecting it;
            it must hold that dataset's task and cameras (:func:`check_reused`).

    Returns:
        The manifest written to ``root/groups.json``.
    """
    root = Path(root).resolve()  # groups.json's paths then hold wherever `train --groups` is run from
    datasets = group_datasets(root, quick, workers, image_size)
    reuse = {name: Path(path).resolve() for name, path in (reuse or {}).items()}
    unknown = sorted(set(reuse) - set(datasets))
    if unknown:
        raise InputError(f"--reuse {', '.join(unknown)}: not a dataset of the groups; "
                         f"choose from {', '.join(datasets)}")
    datasets = {name: replace(d, config=replace(d.config, out=reuse[name])) if name in reuse else d
                for name, d in datasets.items()}
    rows = {}
    for name, dataset in datasets.items():
        task = TASKS[dataset.config.task]
        if name in reuse:
            episodes, frames = check_reused(name, dataset.config)
        else:
            if on_dataset:
                on_dataset(name, dataset.config)
            summary = collect_dataset(
                dataset.config, on_episode=(lambda _e, s, n=name: on_episode(n, s)) if on_episode else None
            )
            episodes, frames = summary.total_episodes, summary.total_frames
        rows[name] = {
            "path": str(dataset.config.out), "task": task.name, "kind": task.kind, "instruction": task.instruction,
            "target_task": task.name == TARGET_TASK, "cameras": dataset.config.cameras,
            "episodes": episodes, "frames": frames, "reused": name in reuse,
        }
    members = group_members(datasets)
    manifest = {
        "schema": GROUPS_SCHEMA,
        "quick": quick,
        "datasets": rows,
        "groups": {
            group: {
                "dataset_args": args,
                "episodes": sum(rows[_name(a, datasets)]["episodes"] for a in args),
                "frames": sum(rows[_name(a, datasets)]["frames"] for a in args),
            }
            for group, args in members.items()
        },
    }
    fileio.write_json(root / MANIFEST, manifest)
    return manifest


def check_reused(name: str, config: CollectConfig) -> tuple[int, int]:
    """(episodes, frames) of the existing dataset at ``config.out`` standing in for dataset ``name``.

    Raises ``ValueError`` naming the dataset when it is not a LeRobot dataset, is empty, holds another task's
    demonstrations or lacks a camera the groups read it with."""
    where = f"--reuse {name}={config.out}"
    try:
        dataset = open_dataset(config.out)
    except (OSError, ValueError) as exc:
        raise InputError(f"{where}: {exc}") from None
    instruction = TASKS[config.task].instruction
    if not dataset.episodes:
        raise InputError(f"{where}: the dataset has no episodes")
    if set(dataset.tasks.values()) != {instruction}:
        raise InputError(f"{where}: its tasks are {sorted(dataset.tasks.values())}; {name} holds {config.task} "
                         f"({instruction!r})")
    missing = [c for c in parse_cameras(config.cameras) if video_key(c) not in dataset.video_keys]
    if missing:
        raise InputError(f"{where}: no {', '.join(missing)} video; the groups read {name} with --cameras "
                         f"{config.cameras}")
    return len(dataset.episodes), sum(int(e["length"]) for e in dataset.episodes)


def _name(dataset_arg: str, datasets: dict[str, GroupDataset]) -> str:
    path = dataset_arg.rpartition(":")[0]
    return next(name for name, d in datasets.items() if str(d.config.out) == path)


def planned_episodes(quick: bool = False, reused: tuple[str, ...] = ()) -> dict[str, int]:
    """Episodes each dataset of the groups holds once collected (no collection), but for the ``reused`` ones."""
    datasets = group_datasets(Path("."), quick)
    return {
        name: len(d.config.poses) * len(d.config.locations) * d.config.episodes
        for name, d in datasets.items() if name not in reused
    }


def load_manifest(root: str | Path) -> dict:
    """``root/groups.json`` as written by :func:`build_groups` (``root`` may also be that file)."""
    path = Path(root) if Path(root).is_file() else Path(root) / MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("schema") != GROUPS_SCHEMA:
        schema = manifest.get("schema") if isinstance(manifest, dict) else None
        raise InputError(f"{path}: schema {schema!r}, expected {GROUPS_SCHEMA!r}")
    return manifest


def is_groups_manifest(path: str | Path) -> bool:
    """Whether ``path`` is a ``collect-groups`` output directory or its ``groups.json``."""
    path = Path(path)
    return (path / MANIFEST).is_file() if path.is_dir() else path.name == MANIFEST and path.is_file()


def manifest_group_paths(root: str | Path) -> dict[str, list[Path]]:
    """Each group's dataset paths in a ``collect-groups`` output (directory or ``groups.json``), without the
    ``:FORMAT`` of its ``dataset_args``: a training configuration decides the formats."""
    manifest = load_manifest(root)
    groups = manifest.get("groups")
    if not isinstance(groups, dict) or not all(isinstance(r, dict) and isinstance(r.get("dataset_args"), list)
                                               and all(isinstance(a, str) for a in r["dataset_args"])
                                               for r in groups.values()):
        raise InputError(f"{root}: 'groups' must map each group to {{'dataset_args': [PATH:FORMAT, ...]}}")
    return {group: [Path(arg.rpartition(":")[0] or arg) for arg in row["dataset_args"]]
            for group, row in groups.items()}


def check_group_tasks(found: Mapping[str, list[Path]]) -> None:
    """Refuse a group whose datasets are not exactly its tasks, each once (P_sim and P_real: the target task;
    7-task: the seven pick-type auxiliary tasks; 13-common and 13-all: all thirteen auxiliary tasks)."""
    expected = {"P_sim": (TARGET_TASK,), "P_real": (TARGET_TASK,), "7-task": task_names("pick", auxiliary=True),
                "13-common": task_names(auxiliary=True), "13-all": task_names(auxiliary=True)}
    by_instruction = {task.instruction: name for name, task in TASKS.items()}
    for group, paths in found.items():
        if group not in expected:
            continue
        held = []
        for path in paths:
            instructions = set(open_dataset(path).tasks.values())
            names = sorted(by_instruction.get(i, repr(i)) for i in instructions)
            if len(names) != 1:
                raise InputError(f"--groups: group {group!r}: {path} holds the tasks {', '.join(names) or 'none'}; "
                                 "each dataset of a group holds one task")
            held.append(names[0])
        if sorted(held) != sorted(expected[group]):
            missing = sorted(set(expected[group]) - set(held))
            extra = sorted(set(held) - set(expected[group])) + sorted({n for n in held if held.count(n) > 1})
            raise InputError(f"--groups: group {group!r} holds {len(held)} dataset(s) of {', '.join(held) or 'none'}; "
                             f"it needs one of each of {', '.join(expected[group])}"
                             + (f" (missing {', '.join(missing)})" if missing else "")
                             + (f" (not of the group or repeated: {', '.join(extra)})" if extra else ""))
