"""Where episodes run: in a local pool of worker processes, on Ray (local or a cluster), or in this process.

Every backend yields ``(task, result)`` pairs as episodes finish, in completion order; the runner
(:mod:`handprior.evaluation.runner`) hands them to its sink. Results do not depend on the backend: each
episode's randomness comes from its own seed.

What a worker runs is a :class:`WorkerProgram`: :data:`EPISODES` (closed-loop policy episodes,
:mod:`handprior.evaluation.worker`) for ``eval``, or the scripted expert's demonstrations
(:data:`handprior.evaluation.demonstration.DEMONSTRATIONS`) for ``collect``.
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing
import os
import signal
import time
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any, Callable, Iterator

from handprior.errors import InputError
from handprior.evaluation import worker
from handprior.evaluation.grid import EpisodeTask
from handprior.evaluation.rollout import (
    EpisodeResult,
    failed_before_start,
    query_timeout_reason,
)

BACKENDS = ("local", "ray")
log = logging.getLogger(__name__)
RAY_NODE_LOST = 3
"""Times an episode whose Ray node died (or whose result was lost with it) is submitted again elsewhere."""


@dataclass(frozen=True)
class WorkerProgram:
    """What a backend's workers run: module-level functions, so spawned processes and Ray workers import them.

    Attributes:
        serve: a pool process's main loop, ``serve(connection, deadline, context, single_threaded)``: receive a
            task, send back its result, stop at ``None``; before each policy query store its
            ``time.monotonic()`` deadline in ``deadline`` (0 between queries).
        execute: one task as a Ray task, ``execute(task, context) -> result`` (in a long-lived Ray worker process).
        failed: the result of a task whose worker died or whose query was killed, ``failed(task, status, reason)``.
        query_timeout_s: the context's query timeout, seconds (the reason recorded for a killed query).
        run_here: one task in the calling process, ``run_here(task, context) -> result``: how a lone worker runs
            (no spawn cost), for a program without policy queries that might hang (no process to kill); ``None``:
            a lone worker is a spawned process too.
        capacity: how many tasks a pool worker holds at once, ``capacity(context)`` (``serve`` steps them side by
            side and sends ``(task, result)`` as each ends).
    """

    serve: Callable[..., None]
    execute: Callable[[Any, Any], Any]
    failed: Callable[[Any, str, str], Any]
    query_timeout_s: Callable[[Any], float]
    run_here: Callable[[Any, Any], Any] | None = None
    capacity: Callable[[Any], int] = lambda context: 1


def default_workers() -> int:
    """One worker per available core."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


@dataclass
class _Worker:
    """One pool process, its end of the task pipe, the deadline it announces for its current query, and the
    tasks it holds (up to its program's capacity; exactly one while it re-runs a task alone)."""

    process: multiprocessing.process.BaseProcess
    connection: Connection
    deadline: Any
    tasks: list = field(default_factory=list)
    alone: bool = False
    used: bool = False


def _serve_deaf_to_ctrl_c(serve: Callable[..., None], *args) -> None:
    """A pool process's main: Ctrl-C reaches the whole process group, but only the parent acts on it (it stops the
    pool and says how to resume); a worker that took it too would print its traceback ("Process SpawnProcess-1:")."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    serve(*args)


def _start_worker(spawn, program: WorkerProgram, context, single_threaded: bool) -> _Worker:
    ours, theirs = spawn.Pipe()
    deadline = spawn.RawValue("d", 0.0)
    process = spawn.Process(target=_serve_deaf_to_ctrl_c, args=(program.serve, theirs, deadline, context,
                                                                single_threaded), daemon=True)
    process.start()
    theirs.close()
    return _Worker(process, ours, deadline)


def _stop(w: _Worker, grace_s: float = 0.0) -> int | None:
    """Give ``w`` ``grace_s`` to exit by itself, then kill it if still alive; return its exit code."""
    w.process.join(timeout=grace_s)
    if w.process.is_alive():
        w.process.kill()
    w.process.join()
    w.connection.close()
    return w.process.exitcode


def describe_exit(code: int | None) -> str:
    """A worker's exit code in words: ``exit code 3``, ``killed by SIGKILL (e.g. the kernel's OOM killer)``."""
    if code is None or code >= 0:
        return f"exit code {code}"
    try:
        name = signal.Signals(-code).name
    except ValueError:
        name = f"signal {-code}"
    hint = " (e.g. the kernel's out-of-memory killer)" if -code == signal.SIGKILL else ""
    return f"killed by {name}{hint}"


class WorkerPool:
    """Spawned worker processes (spawn: no GL or torch state is inherited), each with its env built.

    Start one before preparing a large run (e.g. before loading a big pose file): the workers' start-up
    overlaps the caller's work. :meth:`run` runs episodes on them; close the pool (or use it as a context
    manager) when done.

    A worker that dies mid-episode (any exit, a signal, an OOM kill) is replaced and its episode is recorded
    as ``worker_crashed`` with the exit code; a worker whose announced query deadline passed by more than
    :data:`TIMEOUT_GRACE_S` (a policy stuck in native code, or one that swallows the in-process alarm) is
    killed, replaced, and its episode recorded as ``timeout``. The run goes on either way.

    Each worker holds up to ``program.capacity(context)`` episodes (``eval --envs-per-worker``). When one
    holding several dies or is killed, which of them caused it is unknown: each of them is run again *alone*
    on a worker (after the others drained), so only the episode that crashes on its own is recorded, and its
    companions complete as they would have (episodes are deterministic given their seed).
    """

    def __init__(self, context, workers: int, program: WorkerProgram | None = None):
        self.context = context
        self.program = program or EPISODES
        self._spawn = multiprocessing.get_context("spawn")
        self._single_threaded = workers > 1  # a lone worker may use every core (e.g. torch's intra-op threads)
        self._workers = [self._start() for _ in range(max(1, workers))]

    def _start(self) -> _Worker:
        return _start_worker(self._spawn, self.program, self.context, self._single_threaded)

    def run(self, tasks: list) -> Iterator[tuple[Any, Any]]:
        """Run ``tasks``; yields ``(task, result)`` in completion order."""
        pool, queue, suspects = self._workers, deque(tasks), deque()
        failed, timeout_s = self.program.failed, self.program.query_timeout_s(self.context)
        capacity = self.program.capacity(self.context)
        for w in pool:
            _assign(w, queue, suspects, capacity)
        while any(w.tasks for w in pool):
            busy = [w for w in pool if w.tasks]
            ready = set(wait([w.connection for w in busy] + [w.process.sentinel for w in busy], timeout=0.2))
            finished = []
            for i, w in enumerate(pool):
                if not w.tasks:
                    continue
                done, lost = _collect(w, ready, failed, timeout_s)
                finished += done
                suspects.extend(lost)
                if not w.process.is_alive():  # it died or was killed: a fresh worker takes the next episodes
                    pool[i] = self._start()
            for w in pool:  # before the results are committed: the workers run on while the driver commits
                _assign(w, queue, suspects, capacity)
            yield from finished

    def close(self) -> None:
        """Stop every worker: idle ones that ran episodes are asked to exit (their policies close their
        connections), the others are killed."""
        for w in self._workers:
            if w.process.is_alive() and not w.tasks and w.used:
                w.connection.send(None)
                w.process.join(timeout=5)
            _stop(w)

    def terminate(self) -> None:
        """Kill every worker at once (the run was abandoned, e.g. on bad input)."""
        for w in self._workers:
            _stop(w)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_process_pool(
    tasks: list, context, workers: int, program: WorkerProgram | None = None
) -> Iterator[tuple[Any, Any]]:
    """Run tasks on a :class:`WorkerPool` of ``workers`` processes started for them."""
    if not tasks:
        return
    with WorkerPool(context, min(workers, len(tasks)), program) as pool:
        yield from pool.run(tasks)


def run_in_process(tasks: list, context, program: WorkerProgram) -> Iterator[tuple[Any, Any]]:
    """Run tasks one after the other in the calling process (no spawn cost; see :attr:`WorkerProgram.run_here`)."""
    for task in tasks:
        yield task, program.run_here(task, context)


TIMEOUT_GRACE_S = 2.0
"""How long past a query's deadline the pool waits for the in-process alarm before killing the worker."""


def _assign(w: _Worker, queue: deque, suspects: deque, capacity: int) -> None:
    """Top ``w`` up to ``capacity`` tasks from ``queue``; while tasks wait to be re-run alone (``suspects``),
    workers drain instead, and an empty one takes a single suspect."""
    if suspects:
        if w.tasks:
            return
        w.tasks, w.alone = [suspects.popleft()], True
        new = w.tasks
    elif w.alone and w.tasks:
        return
    else:
        w.alone = False
        new = [queue.popleft() for _ in range(min(capacity - len(w.tasks), len(queue)))]
        w.tasks += new
    for task in new:
        w.used = True
        try:
            w.connection.send(task)
        except OSError:  # it died since its last result: the next wait sees its sentinel and records the crash
            break


def _collect(w: _Worker, ready: set, failed: Callable, timeout_s: float) -> tuple[list[tuple[Any, Any]], list]:
    """The episodes ``w`` finished since the last look, and the tasks to re-run alone (those it held when it
    died or was killed holding several); a lone task of a dead or killed worker is recorded as its fault by
    ``failed``."""
    finished = []
    if w.connection in ready:
        try:
            while w.connection.poll():
                task, result = w.connection.recv()
                w.tasks.remove(task)
                finished.append((task, result))
        except (EOFError, OSError):  # died while sending: fall through to the crash
            pass
        else:
            if w.process.sentinel not in ready and w.process.is_alive():
                return finished, []
    elif w.process.sentinel not in ready:
        deadline = w.deadline.value
        if not deadline or time.monotonic() < deadline + TIMEOUT_GRACE_S:
            return finished, []
        _stop(w)
        return _lost(w, finished, failed, "timeout",
                     f"{query_timeout_reason(timeout_s)}; its worker did not respond and was killed")
    code = _stop(w, grace_s=10.0)  # its pipe can close a moment before the process has exited
    return _lost(w, finished, failed, "worker_crashed", f"the worker process died during the episode ({describe_exit(code)})")


def _lost(w: _Worker, finished: list, failed: Callable, status: str, reason: str) -> tuple[list, list]:
    held, w.tasks = w.tasks, []
    if len(held) == 1:
        return finished + [(held[0], failed(held[0], status, reason))], []
    return finished, held


RAY_FORWARDED_ENV = ("MENAGERIE_ROOT", "MUJOCO_GL")
"""The driver's environment variables its Ray workers get too (runtime_env): where the G1 model is, which GL."""


def run_ray(
    tasks: list, context, workers: int, address: str | None = None, program: WorkerProgram | None = None
) -> Iterator[tuple[Any, Any]]:
    """Run tasks as Ray tasks: on a local Ray instance with ``workers`` CPUs, or on the cluster at ``address``.

    A task whose node died, or whose result was lost with its node, is submitted again (at most
    :data:`RAY_NODE_LOST` times): it was never yielded, so nothing was committed for it and nothing is
    committed twice. Any other failure of a Ray worker is the task's result (``worker_crashed``), not repeated.
    """
    try:
        import ray
    except ImportError:
        raise InputError("--backend ray needs Ray: pip install 'handprior[ray]'") from None
    program = program or EPISODES
    started_here = not ray.is_initialized()
    if started_here:
        env = {name: os.environ[name] for name in RAY_FORWARDED_ENV if name in os.environ}
        kwargs = {"address": address} if address else {"num_cpus": workers}
        if env:
            kwargs["runtime_env"] = {"env_vars": env}
        ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False, **kwargs)
    # SPREAD: a cluster's nodes share the tasks from the start. max_retries=0: what is repeated is decided here.
    remote_execute = ray.remote(num_cpus=1, max_retries=0, scheduling_strategy="SPREAD")(program.execute)
    context_ref = ray.put(context)
    try:
        pending = {remote_execute.remote(task, context_ref): (task, 0) for task in tasks}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                task, lost = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except (ray.exceptions.NodeDiedError, ray.exceptions.ObjectLostError) as exc:
                    if lost < RAY_NODE_LOST:
                        log.warning("the Ray node running %s was lost (%s); running it again elsewhere",
                                    _describe(task), type(exc).__name__)
                        pending[remote_execute.remote(task, context_ref)] = (task, lost + 1)
                        continue
                    result = program.failed(task, "worker_crashed", _ray_failure(exc))
                except ray.exceptions.RayError as exc:  # the worker died or the task raised past the runner
                    result = program.failed(task, "worker_crashed", _ray_failure(exc))
                yield task, result
    finally:
        if started_here:
            ray.shutdown()


def _describe(task) -> str:
    """A task's fields without its joint values, for a log line."""
    shown = ", ".join(f"{f.name}={getattr(task, f.name)!r}" for f in dataclasses.fields(task) if f.name != "pose_values")
    return f"{type(task).__name__}({shown})"


def _ray_failure(exc: Exception) -> str:
    return f"the Ray worker failed during the episode ({type(exc).__name__}: {exc})"[:2000]


def _ray_execute(task: EpisodeTask, context: worker.WorkerContext) -> EpisodeResult:
    worker.initialize(context)
    return worker.execute(task)


EPISODES = WorkerProgram(
    serve=worker.serve,
    execute=_ray_execute,
    failed=failed_before_start,
    query_timeout_s=lambda context: context.settings.query_timeout_s,
    capacity=lambda context: context.envs_per_worker,
)
"""Closed-loop policy episodes into a rollout store (``eval``): :mod:`handprior.evaluation.worker`."""


def run_tasks(
    tasks: list, context, backend: str, workers: int, address: str | None = None,
    pool: WorkerPool | None = None, program: WorkerProgram | None = None,
) -> Iterator[tuple[Any, Any]]:
    """Dispatch to the backend named ``backend`` (on ``pool`` when one was started for the local backend);
    ``program`` is what the workers run (default :data:`EPISODES`)."""
    program = program or EPISODES
    if backend == "ray":
        return run_ray(tasks, context, workers, address, program)
    if backend != "local":
        raise InputError(f"unknown backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if pool is not None:
        return pool.run(tasks)
    if program.run_here is not None and workers <= 1:
        return run_in_process(tasks, context, program)
    return run_process_pool(tasks, context, max(1, workers), program)
