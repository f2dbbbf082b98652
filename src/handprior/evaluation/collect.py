"""Scripted-expert demonstrations into a LeRobot v2.1 dataset: ``handprior collect`` on the runner.

A collection is the demonstration grid (pose × apple location × demonstration index k < ``episodes``,
:func:`~handprior.evaluation.grid.build_demonstration_grid`). Each cell is one demonstration
(:mod:`handprior.evaluation.demonstration`); a failed one is redrawn with the next attempt's seed, at most
``max_retries`` times, so every cell ends with exactly one episode or the collection stops with
:class:`~handprior.evaluation.demonstration.DemonstrationError` naming the cell.

It runs on the runner (:func:`~handprior.evaluation.runner.run_plan`) like ``eval``: the same seed rule, the
same process pool or Ray backend; its sink is the dataset's one
:class:`~handprior.data.writer.DatasetWriter`. Workers encode their episodes into the dataset's staging area and
the writer commits them in ``episode_index`` order, so the dataset does not depend on the backend, the number
of workers or the order episodes finish in. One worker runs in the calling process.

Resuming. Episode indices are assigned when the plan meets the dataset: the cells already in the dataset are
skipped, the others are numbered from the number of committed episodes on, in plan order (pose, then location,
then k). Running the same command again after a crash or ``kill -9`` therefore completes the dataset, and
running it after it finished adds nothing. Existing episodes of the planned poses must have been collected with
the same pose values and settings (:meth:`CollectConfig.settings`); otherwise the run is refused.

On a Ray cluster every node stages into the dataset directory, so it must be on a file system the nodes share.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from handprior import CONTROL_HZ, IMAGE_SIZE
from handprior.errors import InputError
from handprior.data import video
from handprior.data.lerobot import open_dataset
from handprior.data.v21 import ALL_CAMERAS, EPISODES, parse_cameras, video_file
from handprior.data.writer import DatasetWriter
from handprior.embodiment import DOF
from handprior.evaluation import demonstration
from handprior.evaluation.backends import BACKENDS
from handprior.evaluation.demonstration import (
    DEMONSTRATIONS,
    DemonstrationContext,
    DemonstrationError,
    DemonstrationResult,
)
from handprior.evaluation.grid import DemonstrationTask, build_demonstration_grid
from handprior.evaluation.runner import run_plan
from handprior.sim.layout import APPLE_JITTER
from handprior.sim.tasks import TARGET_TASK, get_task
from handprior.vocabulary import APPLE_LOCATIONS

HAND_RULES = ("auto", "left", "right")
"""``auto``: the expert's default hand rule; ``left``/``right``: that hand for every apple location."""


@dataclass(frozen=True, kw_only=True)
class CollectConfig:
    """What to collect and where.

    Attributes:
        poses: pose name → 28 joint positions (radians, DESIGN order): the poses to collect from, in order
            (any sequences of 28 numbers; stored as tuples of floats).
        locations: apple locations (``left``, ``center``, ``right``), in order.
        episodes: demonstrations per (pose, location).
        out: the dataset directory (created, or resumed if it holds a dataset).
        cameras: ``high``, ``high,wrist`` or ``none`` (no videos).
        image_size: (height, width) of every camera image, pixels; both even.
        workers: demonstrations run in parallel (processes, or Ray CPUs of a local instance); 1 runs in the
            calling process.
        backend: ``local`` (process pool) or ``ray``.
        ray_address: the Ray cluster's address (``ray`` backend; default: start Ray locally).
        seed: collection seed; every demonstration's seed derives from it (:func:`~handprior.evaluation.grid.demonstration_seed`).
        hand: ``auto`` (the expert's hand rule), ``left`` or ``right`` (that hand everywhere).
        pose_jitter: standard deviation, radians, of the Gaussian jitter added to the arm joints of each start
            pose (hand joints get :data:`HAND_JITTER_SCALE` of it); clipped to the joint limits, and redrawn
            while the jittered pose is infeasible. 0 starts every demonstration exactly at the pose.
        variation: the expert's teleoperation-like variation, 0 (clean) to 1.
        apple_jitter: standard deviation, metres, of the apple's placement around its location (the env's).
        max_retries: failed demonstrations redrawn per (pose, location, k) before giving up.
        task: the simulator task (:mod:`handprior.sim.tasks`; default the target task, PickApple), whose
            instruction the dataset's ``tasks.jsonl`` records; ``locations`` must be among the task's.
    """

    poses: dict[str, tuple[float, ...]]
    locations: tuple[str, ...]
    episodes: int
    out: Path
    cameras: str = ALL_CAMERAS
    image_size: tuple[int, int] = IMAGE_SIZE
    workers: int = field(default_factory=lambda: os.cpu_count() or 1)
    seed: int = 0
    hand: str = "auto"
    pose_jitter: float = 0.0
    variation: float = 0.0
    apple_jitter: float = APPLE_JITTER
    max_retries: int = 5
    task: str = TARGET_TASK
    backend: str = "local"
    ray_address: str | None = None

    def __post_init__(self) -> None:
        if not self.poses:
            raise InputError("no poses to collect from")
        poses = {}
        for name, values in self.poses.items():
            array = np.asarray(values, dtype=float)
            if array.shape != (DOF,) or not np.all(np.isfinite(array)):
                raise InputError(f"pose {name!r}: expected {DOF} finite joint values, got shape {array.shape}")
            poses[name] = tuple(array.tolist())
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "locations", tuple(self.locations))
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))
        if not self.locations:
            raise InputError("no apple locations to collect at")
        unknown = [x for x in self.locations if x not in APPLE_LOCATIONS]
        if unknown or len(set(self.locations)) != len(self.locations):
            raise InputError(
                f"apple locations {list(self.locations)}: use distinct values of {', '.join(APPLE_LOCATIONS)}"
            )
        task = get_task(self.task)  # an unknown name is a KeyError listing the known ones
        outside = [x for x in self.locations if x not in task.locations]
        if outside:
            raise InputError(f"task {self.task} starts only at {', '.join(task.locations)}, not at {', '.join(outside)}")
        parse_cameras(self.cameras)
        if self.backend not in BACKENDS:
            raise InputError(f"backend {self.backend!r}: use one of {', '.join(BACKENDS)}")
        if self.hand not in HAND_RULES:
            raise InputError(f"hand {self.hand!r}: use one of {', '.join(HAND_RULES)}")
        for name, value, lowest in (("episodes", self.episodes, 1), ("workers", self.workers, 1),
                                    ("max_retries", self.max_retries, 0)):
            if int(value) != value or value < lowest:
                raise InputError(f"{name} must be an integer ≥ {lowest}, got {value}")
        for name, value in (("pose_jitter", self.pose_jitter), ("apple_jitter", self.apple_jitter)):
            if not value >= 0:
                raise InputError(f"{name} must be ≥ 0, got {value}")
        if not 0 <= self.variation <= 1:
            raise InputError(f"variation must lie in [0, 1], got {self.variation}")

    def settings(self) -> dict[str, Any]:
        """The settings stored with every episode (``episodes.jsonl`` fields); a resumed run must match them."""
        return {
            "hand_rule": self.hand,
            "pose_jitter": float(self.pose_jitter),
            "variation": float(self.variation),
            "apple_jitter": float(self.apple_jitter),
            "collect_seed": int(self.seed),
        }


@dataclass(frozen=True)
class CollectedEpisode:
    """One committed demonstration (what ``on_episode`` receives).

    Attributes:
        episode_index: its index in the dataset.
        pose, apple_location, demo_index: its cell of the grid (demo_index is k).
        attempt: 0 for a first-try success; n after n failed attempts.
        length: frames (control steps).
        hand: the hand that did the task.
        seed: the demonstration's seed (:func:`~handprior.evaluation.grid.demonstration_seed`).
    """

    episode_index: int
    pose: str
    apple_location: str
    demo_index: int
    attempt: int
    length: int
    hand: str
    seed: int


@dataclass(frozen=True)
class CollectSummary:
    """Totals of one :func:`collect_dataset` run (also its running state, passed to the callbacks).

    Attributes:
        out: the dataset directory.
        planned: episodes this run set out to add.
        skipped: (pose, location, k) cells of the plan already in the dataset.
        added: episodes committed by this run so far.
        frames: frames of those episodes.
        retries: failed demonstrations redrawn by this run.
        seconds: wall time of the run so far, seconds.
        total_episodes, total_frames: the dataset's totals.
    """

    out: Path
    planned: int
    skipped: int
    added: int = 0
    frames: int = 0
    retries: int = 0
    seconds: float = 0.0
    total_episodes: int = 0
    total_frames: int = 0

    @property
    def frames_per_second(self) -> float:
        """Collected frames per wall-clock second (0 before the first episode)."""
        return self.frames / self.seconds if self.seconds > 0 and self.frames else 0.0


def collect_dataset(
    config: CollectConfig,
    on_episode: Callable[[CollectedEpisode, CollectSummary], None] | None = None,
    on_start: Callable[[CollectSummary], None] | None = None,
) -> CollectSummary:
    """Collect ``config``'s demonstrations into ``config.out`` (creating or resuming it); see the module docstring.

    Args:
        config: what to collect.
        on_episode: called after each episode is committed, with it and the running totals.
        on_start: called once the plan is known (``planned``, ``skipped``), before the first demonstration.

    Raises:
        ValueError: bad input, naming what is wrong: an infeasible pose
            (:class:`~handprior.sim.feasibility.InfeasiblePoseError`), an existing dataset written with other
            settings or damaged (:class:`~handprior.data.lerobot.DatasetError`, naming the file), or a cell whose
            demonstrations all failed (:class:`~handprior.evaluation.demonstration.DemonstrationError`).
    """
    started = time.monotonic()
    _check_feasible(config)
    instruction = get_task(config.task).instruction
    with DatasetWriter(
        config.out, fps=CONTROL_HZ, cameras=config.cameras, image_size=config.image_size, task=instruction
    ) as writer:
        _check_committed_files(writer)
        sink = _DatasetSink(config, writer, started, on_episode, on_start)
        context = DemonstrationContext(
            root=writer.root, spec=writer.spec, collect=config.settings(), max_retries=config.max_retries,
            task=config.task,
        )
        tasks = build_demonstration_grid(config.poses, config.locations, config.episodes)
        try:
            run_plan(sink, tasks, context, DEMONSTRATIONS, config.backend, config.workers, config.ray_address)
        finally:
            demonstration.close()  # the env of an in-process run
    return replace(sink.summary, seconds=time.monotonic() - started)


class _DatasetSink:
    """The dataset's writer as the runner's sink: it runs the cells the dataset lacks, numbered on from its
    committed episodes, and commits staged episodes in index order."""

    def __init__(self, config: CollectConfig, writer: DatasetWriter, started: float,
                 on_episode: Callable | None, on_start: Callable | None) -> None:
        self.config, self.writer, self.started = config, writer, started
        self.on_episode, self.on_start = on_episode, on_start
        self.summary = CollectSummary(out=writer.root, planned=0, skipped=0)
        self.finished: dict[int, CollectedEpisode] = {}

    def pending(self, tasks: Sequence[DemonstrationTask]) -> list[DemonstrationTask]:
        """The cells not in the dataset, with the indices their episodes will be committed under."""
        existing = self.writer.episodes
        _check_existing_settings(self.config, existing)
        present = {(e.get("pose"), e.get("apple_location"), e.get("demo_index")) for e in existing}
        missing = [task for task in tasks if task.cell not in present]
        pending = [replace(task, episode_index=len(existing) + i) for i, task in enumerate(missing)]
        self.summary = replace(
            self.summary, planned=len(pending), skipped=len(tasks) - len(pending),
            total_episodes=self.writer.num_episodes, total_frames=self.writer.num_frames,
        )
        if self.on_start:
            self.on_start(self.summary)
        return pending

    def commit(self, task: DemonstrationTask, result: DemonstrationResult) -> None:
        if result.staged is None:
            raise DemonstrationError(
                f"pose {task.pose!r}, apple {task.apple_location}, demonstration {task.demo_index}: {result.error}"
            )
        self.finished[task.episode_index] = CollectedEpisode(
            task.episode_index, task.pose, task.apple_location, task.demo_index, result.attempt,
            result.staged.length, result.hand, result.seed,
        )
        for index in self.writer.commit(result.staged):
            episode = self.finished.pop(index)
            self.summary = replace(
                self.summary, added=self.summary.added + 1, frames=self.summary.frames + episode.length,
                retries=self.summary.retries + episode.attempt, seconds=time.monotonic() - self.started,
                total_episodes=self.writer.num_episodes, total_frames=self.writer.num_frames,
            )
            if self.on_episode:
                self.on_episode(episode, self.summary)


def _check_existing_settings(config: CollectConfig, existing: list[dict]) -> None:
    """Existing episodes of the planned poses must share the pose values and settings of this run, so that a
    resumed run never mixes demonstrations of two different configurations under one (pose, location, k)."""
    settings = config.settings()
    for episode in existing:
        pose = episode.get("pose")
        if pose not in config.poses:
            continue
        where = f"{config.out / EPISODES}: episode {episode['episode_index']} ({pose})"
        values = episode.get("pose_values")
        if values is None or len(values) != DOF or not np.allclose(values, config.poses[pose], rtol=0, atol=1e-9):
            raise InputError(f"{where} has other pose_values than pose {pose!r} of this run; use another --out")
        for name, value in settings.items():
            if episode.get(name) != value:
                raise InputError(
                    f"{where} was collected with {name} {episode.get(name)!r}; this run asks for {value!r}. "
                    "Use the same settings to resume, or another --out"
                )


def _check_committed_files(writer: DatasetWriter) -> None:
    """The committed episodes' files must hold what ``episodes.jsonl`` says: readable 28-D parquet rows and
    videos with ``length`` frames. The writer's repair covers crashes; this catches damage done otherwise,
    before more episodes are added to a dataset a reader would refuse."""
    if not writer.num_episodes:
        return
    open_dataset(writer.root).read_frames()
    for episode in writer.episodes:
        for key in writer.spec.video_keys:
            path = video_file(writer.root, episode["episode_index"], key)
            frames = video.count_frames(path)
            if frames != episode["length"]:
                raise InputError(f"{path} has {frames} frames but {EPISODES} says length {episode['length']}")


def _check_feasible(config: CollectConfig) -> None:
    """Every (pose, location) must be a feasible start (limits, collisions, apple clearance)."""
    from handprior.embodiment import embodiment_from_model
    from handprior.sim.feasibility import InfeasiblePoseError, pose_problems
    from handprior.sim.scene import SceneConfig, build_model, scene_index

    task = get_task(config.task)
    # The workers' scene (their image size too): in this process it is then built once for both (``--workers 1``),
    # and otherwise the workers load what this compile stored in the scene cache (handprior.sim.scene_cache).
    model = build_model(SceneConfig(image_size=config.image_size, task=None if task.name == TARGET_TASK else task.name))
    index, embodiment = scene_index(model), embodiment_from_model(model)
    for pose, values in config.poses.items():
        for location in config.locations:
            problems = pose_problems(model, index, np.asarray(values), location, embodiment, task)
            if problems:
                raise InfeasiblePoseError(f"pose {pose!r} (apple {location}) is infeasible: " + "; ".join(problems))
