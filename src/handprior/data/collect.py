"""Scripted-expert demonstrations into a LeRobot v2.1 dataset: the engine behind ``handprior collect``.

A collection is the grid (pose × apple location × demonstration index k < ``episodes``). Each cell is one
demonstration: the env starts at the pose (optionally jittered), the expert is queried every
:data:`STEPS_PER_QUERY` control steps and its chunk executed, and every control step becomes one frame::

    observation.state[t] = q_t               joint positions before step t, radians
    action[t]            = a_t               the joint targets executed at step t, radians (clipped to the limits)
    observation.images.<cam>[t]              rendered at q_t (20 fps, the control rate)

A demonstration that is not a success (or whose labelled hand is not the hand the expert chose) is redrawn
with the next attempt's seed, at most ``max_retries`` times, so every cell ends with exactly one episode or the
collection stops with :class:`DemonstrationError` naming the cell.

Determinism. Everything random about a demonstration — the start-pose jitter, the apple jitter, the expert's
variation — follows from its seed, :func:`demonstration_seed` (collect seed, pose, location, k, attempt), so
an episode does not depend on the worker that ran it or on what that worker ran before. Start poses and targets
are rounded to float32 (the dataset's precision) before they are executed, so resetting the env at frame 0's
state with the episode's seed and stepping the recorded actions reproduces the episode exactly.

Resuming. Episode indices are assigned when planning: the cells already in the dataset are skipped, the others
are numbered from the number of committed episodes on, in plan order (pose, then location, then k). Running the
same command again after a crash or ``kill -9`` therefore completes the dataset, and running it after it
finished adds nothing. Existing episodes of the planned poses must have been collected with the same pose values
and settings (:meth:`CollectConfig.settings`); otherwise the run is refused.

Parallelism. ``workers > 1`` runs demonstrations in spawned processes, each single-threaded with one env and one
expert reused for all its demonstrations; each worker encodes its episode into the dataset's staging area
(:func:`~handprior.data.staging.stage_episode`) and the parent's one :class:`~handprior.data.writer.DatasetWriter`
commits them in ``episode_index`` order. ``workers == 1`` runs in the calling process.

Test hook: tests replace :func:`run_demonstration` (e.g. with ``monkeypatch``) to make chosen attempts fail;
with ``workers=1`` the replacement is what runs.

Nothing at module level imports mujoco: a spawned worker must set its thread limits before mujoco loads.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import multiprocessing
import os
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from handprior import CONTROL_HZ
from handprior.data import video
from handprior.data.lerobot import open_dataset
from handprior.data.staging import StagedEpisode, stage_episode
from handprior.data.v21 import EPISODES, DatasetSpec, parse_cameras, video_file
from handprior.data.writer import DatasetWriter
from handprior.embodiment import DOF, group_slice

from handprior.sim.tasks import TARGET_TASK, get_task
from handprior.threads import make_single_threaded
from handprior.vocabulary import APPLE_LOCATIONS

if TYPE_CHECKING:
    from handprior.sim.env import PickAppleEnv
    from handprior.sim.expert import ScriptedExpert
    from handprior.sim.labels import EpisodeLabel

STEPS_PER_QUERY = 8
"""Rows of each expert chunk executed before the next query, as in the evaluation runner."""
HAND_RULES = ("auto", "left", "right")
"""``auto``: the expert's default hand rule; ``left``/``right``: that hand for every apple location."""
HAND_JITTER_SCALE = 0.5
"""Hand joints are jittered with this fraction of the arm joints' standard deviation."""
MAX_START_DRAWS = 100
"""Jittered start poses drawn per demonstration before giving up on finding a feasible one."""
JITTER_STREAM = 1
"""Second seed word of the start-pose jitter generator: keeps it independent of the env's and the expert's."""


class DemonstrationError(ValueError):
    """The expert failed every attempt of one (pose, location, k), or no feasible jittered start was found."""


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
        workers: demonstrations run in parallel (processes); 1 runs in the calling process.
        seed: collection seed; every demonstration's seed derives from it (:func:`demonstration_seed`).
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
    cameras: str = "high,wrist"
    image_size: tuple[int, int] = (128, 128)
    workers: int = field(default_factory=lambda: os.cpu_count() or 1)
    seed: int = 0
    hand: str = "auto"
    pose_jitter: float = 0.0
    variation: float = 0.0
    apple_jitter: float = 0.015
    max_retries: int = 5
    task: str = TARGET_TASK

    def __post_init__(self) -> None:
        if not self.poses:
            raise ValueError("no poses to collect from")
        poses = {}
        for name, values in self.poses.items():
            array = np.asarray(values, dtype=float)
            if array.shape != (DOF,) or not np.all(np.isfinite(array)):
                raise ValueError(f"pose {name!r}: expected {DOF} finite joint values, got shape {array.shape}")
            poses[name] = tuple(array.tolist())
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "locations", tuple(self.locations))
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))
        if not self.locations:
            raise ValueError("no apple locations to collect at")
        unknown = [x for x in self.locations if x not in APPLE_LOCATIONS]
        if unknown or len(set(self.locations)) != len(self.locations):
            raise ValueError(
                f"apple locations {list(self.locations)}: use distinct values of {', '.join(APPLE_LOCATIONS)}"
            )
        task = get_task(self.task)  # an unknown name is a KeyError listing the known ones
        outside = [x for x in self.locations if x not in task.locations]
        if outside:
            raise ValueError(f"task {self.task} starts only at {', '.join(task.locations)}, not at {', '.join(outside)}")
        parse_cameras(self.cameras)
        if self.hand not in HAND_RULES:
            raise ValueError(f"hand {self.hand!r}: use one of {', '.join(HAND_RULES)}")
        for name, value, lowest in (("episodes", self.episodes, 1), ("workers", self.workers, 1),
                                    ("max_retries", self.max_retries, 0)):
            if int(value) != value or value < lowest:
                raise ValueError(f"{name} must be an integer ≥ {lowest}, got {value}")
        for name, value in (("pose_jitter", self.pose_jitter), ("apple_jitter", self.apple_jitter)):
            if not value >= 0:
                raise ValueError(f"{name} must be ≥ 0, got {value}")
        if not 0 <= self.variation <= 1:
            raise ValueError(f"variation must lie in [0, 1], got {self.variation}")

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
        seed: the demonstration's seed (:func:`demonstration_seed`).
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


def demonstration_seed(collect_seed: int, pose: str, apple_location: str, demo_index: int, attempt: int) -> int:
    """The seed of one demonstration attempt, a 32-bit integer determined by its arguments alone."""
    key = f"handprior.collect/{int(collect_seed)}/{pose}/{apple_location}/{int(demo_index)}/{int(attempt)}"
    return int.from_bytes(hashlib.sha256(key.encode()).digest()[:4], "little")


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
            demonstrations all failed (:class:`DemonstrationError`).
    """
    started = time.monotonic()
    _check_feasible(config)
    instruction = get_task(config.task).instruction
    with DatasetWriter(
        config.out, fps=CONTROL_HZ, cameras=config.cameras, image_size=config.image_size, task=instruction
    ) as writer:
        _check_committed_files(writer)
        jobs, skipped = _plan(config, writer.episodes)
        summary = CollectSummary(
            out=writer.root, planned=len(jobs), skipped=skipped,
            total_episodes=writer.num_episodes, total_frames=writer.num_frames,
        )
        if on_start:
            on_start(summary)
        settings = _WorkerSettings(
            root=writer.root, spec=writer.spec, collect=config.settings(), max_retries=config.max_retries,
            task=config.task,
        )

        def committed(episode: CollectedEpisode) -> None:
            nonlocal summary
            summary = replace(
                summary, added=summary.added + 1, frames=summary.frames + episode.length,
                retries=summary.retries + episode.attempt, seconds=time.monotonic() - started,
                total_episodes=writer.num_episodes, total_frames=writer.num_frames,
            )
            if on_episode:
                on_episode(episode, summary)

        _run(jobs, settings, config.workers, writer, committed)
    return replace(summary, seconds=time.monotonic() - started)


# --------------------------------------------------------------------------------------------------------------
# Planning and checking (parent process)
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Job:
    """One cell of the grid, with the index its episode will be committed under."""

    episode_index: int
    pose: str
    pose_values: tuple[float, ...]
    apple_location: str
    demo_index: int


def _plan(config: CollectConfig, existing: list[dict]) -> tuple[list[_Job], int]:
    """The jobs still to run (indices from ``len(existing)`` on, in plan order) and how many cells exist."""
    _check_existing_settings(config, existing)
    present = {(e.get("pose"), e.get("apple_location"), e.get("demo_index")) for e in existing}
    jobs, skipped = [], 0
    for pose, values in config.poses.items():
        for location in config.locations:
            for k in range(config.episodes):
                if (pose, location, k) in present:
                    skipped += 1
                else:
                    jobs.append(_Job(len(existing) + len(jobs), pose, values, location, k))
    return jobs, skipped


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
            raise ValueError(f"{where} has other pose_values than pose {pose!r} of this run; use another --out")
        for name, value in settings.items():
            if episode.get(name) != value:
                raise ValueError(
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
                raise ValueError(f"{path} has {frames} frames but {EPISODES} says length {episode['length']}")


def _check_feasible(config: CollectConfig) -> None:
    """Every (pose, location) must be a feasible start (limits, collisions, apple clearance)."""
    from handprior.embodiment import embodiment_from_model
    from handprior.sim.feasibility import InfeasiblePoseError, pose_problems
    from handprior.sim.scene import SceneConfig, build_model, scene_index

    task = get_task(config.task)
    model = build_model(SceneConfig(task=None if task.name == TARGET_TASK else task.name))
    index, embodiment = scene_index(model), embodiment_from_model(model)
    for pose, values in config.poses.items():
        for location in config.locations:
            problems = pose_problems(model, index, np.asarray(values), location, embodiment, task)
            if problems:
                raise InfeasiblePoseError(f"pose {pose!r} (apple {location}) is infeasible: " + "; ".join(problems))


# --------------------------------------------------------------------------------------------------------------
# Running jobs: one env + expert per worker
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _WorkerSettings:
    """What a worker needs besides the job: where to stage, the dataset spec, the collection settings."""

    root: Path
    spec: DatasetSpec
    collect: dict[str, Any]
    max_retries: int
    task: str = TARGET_TASK


class _Recorder:
    """A worker's env and expert, built once and reused for all its demonstrations."""

    def __init__(self, settings: _WorkerSettings) -> None:
        from handprior.sim.env import PickAppleEnv

        self.settings = settings
        cameras = settings.spec.cameras
        self.env = PickAppleEnv(
            cameras=cameras,
            image_size=settings.spec.image_size,
            render_every=1 if cameras else 0,
            apple_jitter=settings.collect["apple_jitter"],
            task=settings.task,
        )
        rule = settings.collect["hand_rule"]
        self.expert = self.env.task_definition.expert(
            hand=None if rule == "auto" else rule, chunk=STEPS_PER_QUERY, variation=settings.collect["variation"]
        )

    def close(self) -> None:
        self.env.close()


_recorder: _Recorder | None = None
"""This process's recorder (set by the pool initializer, or by the in-process executor)."""


def _start_recorder(settings: _WorkerSettings) -> None:
    global _recorder
    _recorder = _Recorder(settings)


def _init_pool_worker(settings: _WorkerSettings) -> None:
    make_single_threaded(torch_too=False)  # before _Recorder imports mujoco
    _start_recorder(settings)


class _InProcessExecutor(concurrent.futures.Executor):
    """``workers == 1``: runs each job at ``submit`` in the calling process (no spawn cost)."""

    def __init__(self, settings: _WorkerSettings) -> None:
        _start_recorder(settings)

    def submit(self, fn, /, *args, **kwargs) -> concurrent.futures.Future:
        future: concurrent.futures.Future = concurrent.futures.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:
            future.set_exception(exc)
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        global _recorder
        if _recorder is not None:
            _recorder.close()
            _recorder = None


def _run(
    jobs: list[_Job],
    settings: _WorkerSettings,
    workers: int,
    writer: DatasetWriter,
    on_committed: Callable[[CollectedEpisode], None],
) -> None:
    """Run ``jobs`` and commit their episodes in index order, calling ``on_committed`` after each commit."""
    if not jobs:
        return
    if workers == 1:
        executor: concurrent.futures.Executor = _InProcessExecutor(settings)
    else:
        executor = concurrent.futures.ProcessPoolExecutor(
            max_workers=min(workers, len(jobs)),
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_pool_worker,
            initargs=(settings,),
        )
    # In a pool, two jobs in flight per worker keep every worker busy while results are committed, without
    # staging far ahead of the commit point (staged episodes wait on disk until every lower index has arrived).
    # In process a job runs at submit, so each is committed before the next starts.
    window = 2 * workers if workers > 1 else 1
    queue, running = deque(jobs), set()
    finished: dict[int, CollectedEpisode] = {}
    try:
        while queue or running:
            while queue and len(running) < window:
                running.add(executor.submit(_collect_job, queue.popleft()))
            done, running = concurrent.futures.wait(running, return_when=concurrent.futures.FIRST_COMPLETED)
            for future in done:
                staged, episode = future.result()
                finished[episode.episode_index] = episode
                for k in writer.commit(staged):
                    on_committed(finished.pop(k))
    finally:
        executor.shutdown(wait=True, cancel_futures=True)


def _collect_job(job: _Job) -> tuple[StagedEpisode, CollectedEpisode]:
    """Demonstrate one cell (retrying failures) and stage its episode; runs in a worker."""
    recorder = _recorder
    settings = recorder.settings
    cell = f"pose {job.pose!r}, apple {job.apple_location}, demonstration {job.demo_index}"
    failures = []
    for attempt in range(settings.max_retries + 1):
        seed = demonstration_seed(settings.collect["collect_seed"], job.pose, job.apple_location, job.demo_index, attempt)
        try:
            demo = run_demonstration(
                recorder.env, recorder.expert, job.pose_values, job.apple_location, seed, settings.collect["pose_jitter"]
            )
        except DemonstrationError as exc:
            raise DemonstrationError(f"{cell}: {exc}") from None
        if demo.failure is None:
            metadata = {
                "policy": "expert",
                "pose": job.pose,
                "pose_values": list(job.pose_values),
                "apple_location": job.apple_location,
                "success": True,
                "hand": demo.label.hand,
                "seed": seed,
                "attempt": attempt,
                "demo_index": job.demo_index,
                **settings.collect,
            }
            staged = stage_episode(
                settings.root, settings.spec, job.episode_index, demo.states, demo.actions, demo.images, metadata
            )
            episode = CollectedEpisode(
                job.episode_index, job.pose, job.apple_location, job.demo_index, attempt, staged.length,
                demo.label.hand, seed,
            )
            return staged, episode
        failures.append(f"seed {seed}: {demo.failure}")
    raise DemonstrationError(
        f"{cell}: all {len(failures)} attempts failed ({'; '.join(failures)}). Raise --max-retries, or check the pose "
        "with the expert"
    )


# --------------------------------------------------------------------------------------------------------------
# One demonstration
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Demonstration:
    """One expert episode as recorded.

    Attributes:
        states: (n, 28) joint positions q_t, radians; ``states[0]`` is the (jittered) start pose.
        actions: (n, 28) joint targets a_t executed at step t, radians.
        images: camera → uint8 (n, H, W, 3), frame t rendered at q_t (empty without cameras).
        label: the env's :class:`~handprior.sim.labels.EpisodeLabel` of the episode.
        planned_hand: the hand the expert chose.
    """

    states: np.ndarray
    actions: np.ndarray
    images: dict[str, np.ndarray]
    label: EpisodeLabel
    planned_hand: str

    @property
    def failure(self) -> str | None:
        """Why this demonstration is unusable, or None: it must succeed, with the hand the expert chose."""
        if not self.label.success:
            return f"failed at stage {self.label.stage}"
        if self.label.hand != self.planned_hand:
            return f"the expert chose the {self.planned_hand} hand but the {self.label.hand} hand attempted"
        return None


def run_demonstration(
    env: PickAppleEnv,
    expert: ScriptedExpert,
    pose_values: Sequence[float],
    apple_location: str,
    seed: int,
    pose_jitter: float = 0.0,
) -> Demonstration:
    """Run the expert for one episode from ``pose_values`` (jittered by ``pose_jitter`` radians, see
    :class:`CollectConfig`) with the apple at ``apple_location``; every random draw follows from ``seed``."""
    start = _start_pose(env, _recordable(pose_values), apple_location, seed, pose_jitter)
    observation, _ = env.reset(seed=seed, options={"pose": start, "apple_location": apple_location})
    expert.reset(seed=seed)
    states, actions = [], []
    images: dict[str, list[np.ndarray]] = {camera: [] for camera in env.cameras}
    while True:
        for target in expert.act(observation)[:STEPS_PER_QUERY]:
            target = _recordable(env.embodiment.clip(target))
            states.append(observation["agent_pos"])
            actions.append(target)
            for camera, frames in images.items():
                frames.append(observation["pixels"][camera])
            observation, _, terminated, truncated, info = env.step(target)
            if terminated or truncated:
                return Demonstration(
                    states=np.array(states),
                    actions=np.array(actions),
                    images={camera: np.stack(frames) for camera, frames in images.items()},
                    label=info["episode_label"],
                    planned_hand=expert.chosen_hand,
                )


def _recordable(values) -> np.ndarray:
    """``values`` rounded to float32, the dataset's precision. Start poses and targets are rounded before they are
    executed, so frame 0's state is the start pose exactly and replaying the recorded actions from it reproduces
    the episode exactly."""
    return np.asarray(values, dtype=np.float32).astype(np.float64)


def _start_pose(env: PickAppleEnv, nominal: np.ndarray, apple_location: str, seed: int, jitter: float) -> np.ndarray:
    """``nominal`` plus Gaussian jitter (arms ``jitter``, hands ``HAND_JITTER_SCALE * jitter`` radians), clipped to
    the joint limits and redrawn until feasible."""
    if jitter == 0:
        return nominal
    from handprior.sim.feasibility import pose_problems

    sigma = np.zeros(DOF)
    for side in ("left", "right"):
        sigma[group_slice(side, "arm")] = jitter
        sigma[group_slice(side, "hand")] = HAND_JITTER_SCALE * jitter
    rng = np.random.default_rng([seed, JITTER_STREAM])
    for _ in range(MAX_START_DRAWS):
        start = _recordable(env.embodiment.clip(nominal + rng.normal(0.0, sigma)))
        problems = pose_problems(env.model, env.index, start, apple_location, env.embodiment, env.task_definition)
        if not problems:
            return start
    raise DemonstrationError(
        f"no feasible start pose in {MAX_START_DRAWS} draws with pose jitter {jitter} rad around this pose "
        f"(apple {apple_location}); last problem: {problems[0]}. Lower --pose-jitter"
    )
