"""One scripted-expert demonstration, and what a collection worker does: the runner's program for ``collect``.

A demonstration starts the env at the pose (optionally jittered), queries the expert every
:data:`STEPS_PER_QUERY` control steps and executes its chunk; every control step becomes one frame::

    observation.state[t] = q_t               joint positions before step t, radians
    action[t]            = a_t               the joint targets executed at step t, radians (clipped to the limits)
    observation.images.<cam>[t]              rendered at q_t (20 fps, the control rate)

A demonstration that is not a success (or whose labelled hand is not the hand the expert chose) is redrawn
with the next attempt's seed (:func:`~handprior.evaluation.grid.demonstration_seed`), at most
``max_retries`` times; a successful one is encoded into the dataset's staging area
(:func:`~handprior.data.staging.stage_episode`) by the worker, and the driver's writer commits it.

Determinism. Everything random about a demonstration — the start-pose jitter, the apple jitter, the expert's
variation — follows from its seed. Start poses and targets are rounded to float32 (the dataset's precision)
before they are executed, so resetting the env at frame 0's state with the episode's seed and stepping the
recorded actions reproduces the episode exactly.

Workers keep one env and one expert per process, reused for all their demonstrations (module state, as in
:mod:`handprior.evaluation.worker`). Test hook: tests replace :func:`run_demonstration` (e.g. with
``monkeypatch``) to make chosen attempts fail; with one worker the demonstrations run in the calling process,
so the replacement is what runs.

Nothing at module level imports mujoco: a spawned worker must set its thread limits before mujoco loads.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from handprior.errors import HandpriorError
from handprior.data.staging import StagedEpisode, stage_episode
from handprior.data.v21 import DatasetSpec
from handprior.embodiment import DOF, group_slice
from handprior.evaluation.backends import WorkerProgram
from handprior.evaluation.grid import DemonstrationTask, demonstration_seed
from handprior.sim.tasks import TARGET_TASK
from handprior.memory import configure_process_memory
from handprior import STEPS_PER_QUERY
from handprior.threads import make_single_threaded
from handprior.vocabulary import SIDES

if TYPE_CHECKING:
    from handprior.sim.env import PickAppleEnv
    from handprior.sim.expert import ScriptedExpert
    from handprior.sim.labels import EpisodeLabel

HAND_JITTER_SCALE = 0.5
"""Hand joints are jittered with this fraction of the arm joints' standard deviation."""
MAX_START_DRAWS = 100
"""Jittered start poses drawn per demonstration before giving up on finding a feasible one."""
JITTER_STREAM = 1
"""Second seed word of the start-pose jitter generator: keeps it independent of the env's and the expert's."""


class DemonstrationError(HandpriorError, ValueError):
    """The expert failed every attempt of one (pose, location, k), or no feasible jittered start was found."""


@dataclass(frozen=True)
class DemonstrationContext:
    """What every collection worker gets: where to stage, the dataset spec and the collection settings.

    Attributes:
        root: the dataset directory (its ``.staging`` area receives the encoded episodes).
        spec: the dataset's cameras, image size and frame rate.
        collect: the collection settings stored with every episode (``CollectConfig.settings()``).
        max_retries: failed demonstrations redrawn per task.
        task: the simulator task.
    """

    root: Path
    spec: DatasetSpec
    collect: dict[str, Any]
    max_retries: int
    task: str = TARGET_TASK


@dataclass(frozen=True)
class DemonstrationResult:
    """What one task produced: its staged episode and the attempt and hand of the demonstration kept, or
    ``error`` (every attempt failed, or the worker died)."""

    staged: StagedEpisode | None = None
    attempt: int = 0
    hand: str = ""
    seed: int = 0
    error: str = ""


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


# --------------------------------------------------------------------------------------------------------------
# The worker program: one env and one expert per process
# --------------------------------------------------------------------------------------------------------------


class _Recorder:
    """A worker's env and expert, built once and reused for all its demonstrations."""

    def __init__(self, context: DemonstrationContext) -> None:
        from handprior.sim.env import PickAppleEnv
        from handprior.sim.tasks.expert import task_expert

        self.context = context
        cameras = context.spec.cameras
        self.env = PickAppleEnv(
            cameras=cameras,
            image_size=context.spec.image_size,
            render_every=1 if cameras else 0,
            apple_jitter=context.collect["apple_jitter"],
            task=context.task,
            end_impossible=True,  # a demonstration that can no longer succeed is redrawn: stop it at once
        )
        rule = context.collect["hand_rule"]
        self.expert = task_expert(self.env.task_definition, STEPS_PER_QUERY, hand=None if rule == "auto" else rule,
                                  variation=context.collect["variation"])

    def close(self) -> None:
        self.env.close()


_recorder: _Recorder | None = None
"""This process's recorder, for the context it was built with."""


def _recorder_for(context: DemonstrationContext) -> _Recorder:
    global _recorder
    if _recorder is None or _recorder.context != context:
        close()
        _recorder = _Recorder(context)
    return _recorder


def close() -> None:
    """Close this process's env (a worker that stops, or the calling process after an in-process run)."""
    global _recorder
    if _recorder is not None:
        _recorder.close()
        _recorder = None


def serve(connection, deadline, context: DemonstrationContext, single_threaded: bool = True) -> None:
    """A pool worker's main loop (the pool's protocol: a task in, ``(task, result)`` out, ``None`` ends; one task
    at a time). The expert answers at once, so no query deadline is ever announced in ``deadline``."""
    configure_process_memory()
    if single_threaded:
        make_single_threaded(torch_too=False)  # before the recorder imports mujoco
    _recorder_for(context)  # built before the first task arrives
    while (task := connection.recv()) is not None:
        try:
            result = execute(task, context)
        except Exception as exc:  # a bug or bad input: the driver reports it and stops, this worker goes on
            result = failed(task, "error", f"{type(exc).__name__}: {exc}")
        connection.send((task, result))
    close()


def execute(task: DemonstrationTask, context: DemonstrationContext) -> DemonstrationResult:
    """Demonstrate one task's cell, redrawing failed attempts, and stage the episode kept."""
    recorder = _recorder_for(context)
    settings = context.collect
    failures = []
    for attempt in range(context.max_retries + 1):
        seed = demonstration_seed(settings["collect_seed"], task.pose, task.apple_location, task.demo_index, attempt)
        try:
            demo = run_demonstration(
                recorder.env, recorder.expert, task.pose_values, task.apple_location, seed, settings["pose_jitter"]
            )
        except DemonstrationError as exc:
            return DemonstrationResult(error=str(exc))
        if demo.failure is None:
            metadata = {
                "policy": "expert",
                "pose": task.pose,
                "pose_values": list(task.pose_values),
                "apple_location": task.apple_location,
                "success": True,
                "hand": demo.label.hand,
                "seed": seed,
                "attempt": attempt,
                "demo_index": task.demo_index,
                **settings,
            }
            staged = stage_episode(
                context.root, context.spec, task.episode_index, demo.states, demo.actions, demo.images, metadata
            )
            return DemonstrationResult(staged=staged, attempt=attempt, hand=demo.label.hand, seed=seed)
        failures.append(f"seed {seed}: {demo.failure}")
    return DemonstrationResult(
        error=f"all {len(failures)} attempts failed ({'; '.join(failures)}). Raise --max-retries, or check the pose "
        "with the expert"
    )


def _ray_execute(task: DemonstrationTask, context: DemonstrationContext) -> DemonstrationResult:
    make_single_threaded(torch_too=False)  # no effect once this Ray worker has loaded mujoco for an earlier task
    return execute(task, context)


def failed(task: DemonstrationTask, status: str, reason: str) -> DemonstrationResult:
    """The result of a task whose worker died (or raised): the collection stops and can be resumed."""
    return DemonstrationResult(error=f"{status}: {reason}; run the same command again to resume")


DEMONSTRATIONS = WorkerProgram(
    serve=serve, execute=_ray_execute, failed=failed, query_timeout_s=lambda context: 0.0, run_here=execute
)
"""Scripted-expert demonstrations staged into a LeRobot dataset (``collect``)."""


# --------------------------------------------------------------------------------------------------------------
# One demonstration
# --------------------------------------------------------------------------------------------------------------


def run_demonstration(
    env: PickAppleEnv,
    expert: ScriptedExpert,
    pose_values: Sequence[float],
    apple_location: str,
    seed: int,
    pose_jitter: float = 0.0,
) -> Demonstration:
    """Run the expert for one episode from ``pose_values`` (jittered by ``pose_jitter`` radians, see
    :class:`~handprior.evaluation.collect.CollectConfig`) with the apple at ``apple_location``; every random
    draw follows from ``seed``."""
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
    for side in SIDES:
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
