"""What a worker process does: keep K envs and, per policy, one instance per env, and run episodes on request.

Workers are single-threaded (DESIGN: ``LP_NUM_THREADS=1`` for the llvmpipe rasteriser, one torch thread), so
N workers scale to N cores. State lives in module globals because both backends (a process pool and Ray)
call plain functions in long-lived processes.

With ``envs_per_worker`` K > 1 (``eval --envs-per-worker``) a pool worker holds up to K episodes at once, one
per *slot* (an env and, for each policy, an instance of its own, so that per-episode policy state never mixes),
and steps them side by side with one batched query per policy and control round
(:func:`~handprior.evaluation.rollout.step_episodes`). It sends each result as soon as its episode ends and
takes the next task into the freed slot.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from handprior.errors import InputError
from handprior.evaluation.grid import EpisodeTask
from handprior.evaluation.rollout import (
    Announce,
    Episode,
    EpisodeResult,
    RolloutSettings,
    failed_before_start,
    step_episodes,
)
from handprior.evaluation.videos import EpisodeObserver, Recording
from handprior.policies.registry import PolicySpec
from handprior.memory import configure_process_memory
from handprior.threads import make_single_threaded
from handprior.vocabulary import OK


@dataclass(frozen=True)
class WorkerContext:
    """Everything a worker needs besides the task: the run's settings and the policies by name."""

    settings: RolloutSettings
    policies: dict[str, PolicySpec]
    recording: Recording | None = None
    """``eval --record-video K``: capture every episode, return the candidates' MP4 in ``extra["video"]``."""
    envs_per_worker: int = 1
    """Episodes a pool worker steps side by side (``eval --envs-per-worker``); results do not depend on it."""

    def __post_init__(self) -> None:
        if not (isinstance(self.envs_per_worker, int) and self.envs_per_worker >= 1):
            raise InputError(f"--envs-per-worker must be 1 or more, got {self.envs_per_worker!r}")


_context: WorkerContext | None = None
_envs: dict[int, object] = {}
_policies: dict[tuple[str, int], object] = {}
"""(policy name, slot) → that slot's instance of the policy."""
_failed_policies: dict[str, str] = {}
_described: dict[str, dict | None] = {}


@dataclass
class _Running:
    """A started episode in a slot, with its video recorder if the run records."""

    task: EpisodeTask
    episode: Episode | _Failed
    recorder: EpisodeObserver | None


def initialize(context: WorkerContext, single_threaded: bool = True) -> None:
    """Process-pool initializer: remember the context; the envs and policies are built on first use."""
    global _context
    configure_process_memory()
    if single_threaded:
        # torch, if a policy imports it later, reads OMP_NUM_THREADS=1 then (one intra-op thread, as
        # torch.set_num_threads(1) gives); importing it here would cost a torch-free policy such as the
        # scripted expert ~1 s per worker (benchmarks/worker_startup.py).
        make_single_threaded(torch_too="torch" in sys.modules)
    if _context != context:
        _close_all()
        _context = context


def serve(connection, deadline, context: WorkerContext, single_threaded: bool = True) -> None:
    """A pool worker's main loop: receive tasks on ``connection`` (up to ``envs_per_worker`` at a time), send back
    ``(task, result)`` as each episode ends, stop at ``None``.

    Before each policy query the worker stores the query's ``time.monotonic()`` deadline in the shared
    ``deadline`` value (0 between queries), so the parent can kill it when a query outlasts its timeout.
    """
    initialize(context, single_threaded)
    _environment(0)  # built before the first task arrives: the pool may be started ahead of the run

    def announce(when: float) -> None:
        deadline.value = when

    running: dict[int, _Running] = {}
    while True:
        while len(running) < context.envs_per_worker and (not running or connection.poll()):
            task = connection.recv()
            if task is None:
                _close_all()
                return
            slot = min(set(range(context.envs_per_worker)) - set(running))
            started = _start(task, slot)
            if started.episode.done:  # it could not start (e.g. an infeasible pose): nothing to step
                connection.send((task, _finish(started, slot)))
            else:
                running[slot] = started
        step_episodes([r.episode for r in running.values()], context.settings, announce)
        for slot in [slot for slot, r in running.items() if r.episode.done]:
            connection.send((running[slot].task, _finish(running.pop(slot), slot)))


def execute(
    task: EpisodeTask, context: WorkerContext | None = None, announce: Announce | None = None
) -> EpisodeResult:
    """Run one episode alone in this process (building the env and the policy on first use)."""
    if context is not None:
        initialize(context)
    started = _start(task, 0)
    while not started.episode.done:
        step_episodes([started.episode], _context.settings, announce)
    return _finish(started, 0)


def _start(task: EpisodeTask, slot: int) -> _Running:
    """Start ``task`` in ``slot`` (reset its env and its policy instance); a policy that cannot be built
    ends the episode at once."""
    env = _environment(slot)
    policy = _policy(task.policy, slot)
    if policy is None:
        return _Running(task, _Failed(failed_before_start(task, "policy_error", _failed_policies[task.policy])), None)
    recording = _context.recording
    recorder = recording.recorder(env, _context.settings) if recording is not None else None
    return _Running(task, Episode(task, policy, env, _context.settings, recorder), recorder)


@dataclass
class _Failed:
    """An episode that ended before it began, in the shape of a finished :class:`Episode`."""

    failed: EpisodeResult
    done: bool = True

    def result(self) -> EpisodeResult:
        return self.failed


def _finish(running: _Running, slot: int) -> EpisodeResult:
    """The finished episode's result, with its video (a candidate of a recording run) in ``extra["video"]``.

    The first ``ok`` episode of a policy that describes itself (``provenance()``, e.g. a GR00T server's
    layout and modality-config hash) carries that description in ``result.extra["provenance"]``.
    """
    result = running.episode.result()
    if running.recorder is not None:
        video = running.recorder.finish(result.row, result.steps, _context.recording.per_cell)
        if video is not None:
            result.extra["video"] = video
    name = running.task.policy
    if result.row["status"] == OK and name not in _described:
        describe = getattr(_policies.get((name, slot)), "provenance", None)
        try:
            _described[name] = describe() if callable(describe) else None
        except Exception:  # e.g. the server went away after the episode; ask again after the next one
            pass
        else:
            result.extra["provenance"] = _described[name]
    return result


def _environment(slot: int):
    """This process's env of ``slot`` for the context's settings (built on first use)."""
    if slot not in _envs:
        from handprior.sim.env import PickAppleEnv

        settings = _context.settings
        _envs[slot] = PickAppleEnv(
            cameras=settings.cameras,
            image_size=settings.image_size,
            render_every=settings.steps_per_query,
            apple_jitter=settings.apple_jitter,
            max_episode_steps=settings.max_steps,
            end_impossible=settings.end_impossible,
        )
    return _envs[slot]


def _policy(name: str, slot: int):
    """``slot``'s instance of the policy ``name`` (built on first use), or ``None`` if it cannot be built."""
    if (name, slot) in _policies:
        return _policies[name, slot]
    if name in _failed_policies:
        return None
    from handprior.policies.registry import make_policy

    spec = _context.policies[name]
    try:
        policy = make_policy(spec, chunk=_context.settings.steps_per_query)
    except Exception as exc:  # a policy that cannot be built fails its episodes, not the run
        _failed_policies[name] = f"could not build policy {spec}: {type(exc).__name__}: {exc}"
        return None
    _policies[name, slot] = policy
    return policy


def _close_all() -> None:
    for policy in _policies.values():
        close = getattr(policy, "close", None)
        if callable(close):
            close()
    _policies.clear()
    _failed_policies.clear()
    _described.clear()
    for env in _envs.values():
        env.close()
    _envs.clear()
