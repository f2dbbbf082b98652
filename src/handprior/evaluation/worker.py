"""What a worker process does: keep one env and one instance of each policy, and run episodes on request.

Workers are single-threaded (DESIGN: ``LP_NUM_THREADS=1`` for the llvmpipe rasteriser, one torch thread), so
N workers scale to N cores. State lives in module globals because both backends (a process pool and Ray)
call plain functions in long-lived processes.
"""

from __future__ import annotations

from dataclasses import dataclass

from handprior.evaluation.grid import EpisodeTask
from handprior.evaluation.rollout import (
    Announce,
    EpisodeResult,
    RolloutSettings,
    failed_before_start,
    run_episode,
)
from handprior.evaluation.videos import Recording, run_recorded_episode
from handprior.policies.registry import PolicySpec
from handprior.threads import make_single_threaded


@dataclass(frozen=True)
class WorkerContext:
    """Everything a worker needs besides the task: the run's settings and the policies by name."""

    settings: RolloutSettings
    policies: dict[str, PolicySpec]
    recording: Recording | None = None
    """``eval --record-video K``: capture every episode, return the candidates' MP4 in ``extra["video"]``."""


_context: WorkerContext | None = None
_env = None
_policies: dict[str, object] = {}
_failed_policies: dict[str, str] = {}
_described: dict[str, dict | None] = {}


def initialize(context: WorkerContext, single_threaded: bool = True) -> None:
    """Process-pool initializer: remember the context; the env and policies are built on first use."""
    global _context
    if single_threaded:
        make_single_threaded()
    if _context != context:
        _close_all()
        _context = context


def serve(connection, deadline, context: WorkerContext, single_threaded: bool = True) -> None:
    """A pool worker's main loop: receive tasks on ``connection``, send back results, stop at ``None``.

    Before each policy query the worker stores the query's ``time.monotonic()`` deadline in the shared
    ``deadline`` value (0 between queries), so the parent can kill it when a query outlasts its timeout.
    """
    initialize(context, single_threaded)
    _environment()  # built before the first task arrives: the pool may be started ahead of the run

    def announce(when: float) -> None:
        deadline.value = when

    while True:
        task = connection.recv()
        if task is None:
            break
        connection.send(execute(task, announce=announce))
    _close_all()


def execute(
    task: EpisodeTask, context: WorkerContext | None = None, announce: Announce | None = None
) -> EpisodeResult:
    """Run one episode in this process (building the env and the policy on first use).

    The first ``ok`` episode of a policy that describes itself (``provenance()``, e.g. a GR00T server's
    layout and modality-config hash) carries that description in ``result.extra["provenance"]``.
    """
    if context is not None:
        initialize(context)
    env = _environment()
    policy = _policy(task.policy)
    if policy is None:
        return failed_before_start(task, "policy_error", _failed_policies[task.policy])
    if _context.recording is not None:
        result = run_recorded_episode(task, policy, env, _context.settings, _context.recording, announce)
    else:
        result = run_episode(task, policy, env, _context.settings, announce)
    if result.row["status"] == "ok" and task.policy not in _described:
        describe = getattr(policy, "provenance", None)
        try:
            _described[task.policy] = describe() if callable(describe) else None
        except Exception:  # e.g. the server went away after the episode; ask again after the next one
            pass
        else:
            result.extra["provenance"] = _described[task.policy]
    return result


def _environment():
    """This process's env for the context's settings (built on first use)."""
    global _env
    if _env is None:
        from handprior.sim.env import PickAppleEnv

        settings = _context.settings
        _env = PickAppleEnv(
            cameras=settings.cameras,
            image_size=settings.image_size,
            render_every=settings.steps_per_query,
            apple_jitter=settings.apple_jitter,
            max_episode_steps=settings.max_steps,
        )
    return _env


def _policy(name: str):
    if name in _policies:
        return _policies[name]
    if name in _failed_policies:
        return None
    from handprior.policies.registry import make_policy

    spec = _context.policies[name]
    try:
        policy = make_policy(spec, chunk=_context.settings.steps_per_query)
    except Exception as exc:  # a policy that cannot be built fails its episodes, not the run
        _failed_policies[name] = f"could not build policy {spec}: {type(exc).__name__}: {exc}"
        return None
    _policies[name] = policy
    return policy


def _close_all() -> None:
    global _env
    for policy in _policies.values():
        close = getattr(policy, "close", None)
        if callable(close):
            close()
    _policies.clear()
    _failed_policies.clear()
    _described.clear()
    if _env is not None:
        _env.close()
        _env = None
