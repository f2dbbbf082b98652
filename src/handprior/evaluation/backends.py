"""Where episodes run: in a local pool of worker processes, or on Ray (local or a cluster).

Every backend yields ``(task, result)`` pairs as episodes finish, in completion order; the engine commits them.
Results do not depend on the backend: each episode's randomness comes from its own seed.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any, Iterator

from handprior.evaluation import worker
from handprior.evaluation.grid import EpisodeTask
from handprior.evaluation.rollout import (
    EpisodeResult,
    failed_before_start,
    query_timeout_reason,
)

BACKENDS = ("local", "ray")


def default_workers() -> int:
    """One worker per available core."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


@dataclass
class _Worker:
    """One pool process, its end of the task pipe, the deadline it announces for its current query, and the
    tasks it holds (up to ``envs_per_worker``; exactly one while it re-runs a task alone)."""

    process: multiprocessing.process.BaseProcess
    connection: Connection
    deadline: Any
    tasks: list[EpisodeTask] = field(default_factory=list)
    alone: bool = False
    used: bool = False


def _start_worker(spawn, context: worker.WorkerContext, single_threaded: bool) -> _Worker:
    ours, theirs = spawn.Pipe()
    deadline = spawn.RawValue("d", 0.0)
    process = spawn.Process(target=worker.serve, args=(theirs, deadline, context, single_threaded), daemon=True)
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

    Each worker holds up to ``context.envs_per_worker`` episodes. When one holding several dies or is killed,
    which of them caused it is unknown: each of them is run again *alone* on a worker (after the others
    drained), so only the episode that crashes on its own is recorded, and its companions complete as they
    would have (episodes are deterministic given their seed).
    """

    def __init__(self, context: worker.WorkerContext, workers: int):
        self.context = context
        self._spawn = multiprocessing.get_context("spawn")
        self._single_threaded = workers > 1  # a lone worker may use every core (e.g. torch's intra-op threads)
        self._workers = [self._start() for _ in range(max(1, workers))]

    def _start(self) -> _Worker:
        return _start_worker(self._spawn, self.context, self._single_threaded)

    def run(self, tasks: list[EpisodeTask]) -> Iterator[tuple[EpisodeTask, EpisodeResult]]:
        """Run ``tasks``; yields ``(task, result)`` in completion order."""
        pool, queue, suspects = self._workers, deque(tasks), deque()
        capacity, timeout_s = self.context.envs_per_worker, self.context.settings.query_timeout_s
        for w in pool:
            _assign(w, queue, suspects, capacity)
        while any(w.tasks for w in pool):
            busy = [w for w in pool if w.tasks]
            ready = set(wait([w.connection for w in busy] + [w.process.sentinel for w in busy], timeout=0.2))
            for i, w in enumerate(pool):
                if not w.tasks:
                    continue
                finished, lost = _collect(w, ready, timeout_s)
                suspects.extend(lost)
                if not w.process.is_alive():  # it died or was killed: a fresh worker takes the next episodes
                    pool[i] = self._start()
                yield from finished
            for w in pool:
                _assign(w, queue, suspects, capacity)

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
    tasks: list[EpisodeTask], context: worker.WorkerContext, workers: int
) -> Iterator[tuple[EpisodeTask, EpisodeResult]]:
    """Run episodes on a :class:`WorkerPool` of ``workers`` processes started for them."""
    if not tasks:
        return
    with WorkerPool(context, min(workers, len(tasks))) as pool:
        yield from pool.run(tasks)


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


def _collect(w: _Worker, ready: set, timeout_s: float) -> tuple[list[tuple[EpisodeTask, EpisodeResult]], list]:
    """The episodes ``w`` finished since the last look, and the tasks to re-run alone (those it held when it
    died or was killed holding several); a lone task of a dead or killed worker is recorded as its fault."""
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
        return _lost(w, finished, "timeout",
                     f"{query_timeout_reason(timeout_s)}; its worker did not respond and was killed")
    code = _stop(w, grace_s=10.0)  # its pipe can close a moment before the process has exited
    return _lost(w, finished, "worker_crashed", f"the worker process died during the episode ({describe_exit(code)})")


def _lost(w: _Worker, finished: list, status: str, reason: str) -> tuple[list, list]:
    held, w.tasks = w.tasks, []
    if len(held) == 1:
        return finished + [(held[0], failed_before_start(held[0], status, reason))], []
    return finished, held


def run_ray(
    tasks: list[EpisodeTask], context: worker.WorkerContext, workers: int, address: str | None = None
) -> Iterator[tuple[EpisodeTask, EpisodeResult]]:
    """Run episodes as Ray tasks: on a local Ray instance with ``workers`` CPUs, or on the cluster at ``address``."""
    try:
        import ray
    except ImportError:
        raise ValueError("--backend ray needs Ray: pip install 'handprior[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        kwargs = {"address": address} if address else {"num_cpus": workers}
        ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False, **kwargs)
    remote_execute = ray.remote(num_cpus=1, max_retries=0)(_ray_execute)  # a crash is recorded, not repeated
    context_ref = ray.put(context)
    try:
        pending = {remote_execute.remote(task, context_ref): task for task in tasks}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                task = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayError as exc:  # the worker died or the task raised past the runner
                    reason = f"the Ray worker failed during the episode ({type(exc).__name__}: {exc})"
                    result = failed_before_start(task, "worker_crashed", reason[:2000])
                yield task, result
    finally:
        if started_here:
            ray.shutdown()


def _ray_execute(task: EpisodeTask, context: worker.WorkerContext) -> EpisodeResult:
    worker.initialize(context)
    return worker.execute(task)


def run_tasks(
    tasks: list[EpisodeTask], context: worker.WorkerContext, backend: str, workers: int, address: str | None = None,
    pool: WorkerPool | None = None,
) -> Iterator[tuple[EpisodeTask, EpisodeResult]]:
    """Dispatch to the backend named ``backend`` (on ``pool`` when one was started for the local backend)."""
    if backend == "ray":
        return run_ray(tasks, context, workers, address)
    if backend != "local":
        raise ValueError(f"unknown backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if pool is not None:
        return pool.run(tasks)
    return run_process_pool(tasks, context, max(1, workers))
