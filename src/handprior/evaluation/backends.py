"""Where episodes run: in this process, in a local process pool, or on Ray (local or a cluster).

Every backend yields ``(task, result)`` pairs as episodes finish, in completion order; the engine commits them.
Results do not depend on the backend: each episode's randomness comes from its own seed.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Iterable, Iterator

from handprior.evaluation import worker
from handprior.evaluation.grid import EpisodeTask
from handprior.evaluation.rollout import EpisodeResult

BACKENDS = ("local", "ray")


def default_workers() -> int:
    """One worker per available core."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def run_in_process(tasks: Iterable[EpisodeTask], context: worker.WorkerContext) -> Iterator[tuple[EpisodeTask, EpisodeResult]]:
    """Run episodes one after another in this process (``--workers 1``)."""
    worker.initialize(context, single_threaded=False)
    for task in tasks:
        yield task, worker.execute(task)


def run_process_pool(
    tasks: list[EpisodeTask], context: worker.WorkerContext, workers: int
) -> Iterator[tuple[EpisodeTask, EpisodeResult]]:
    """Run episodes on ``workers`` spawned processes (spawn: no GL or torch state is inherited)."""
    spawn = multiprocessing.get_context("spawn")
    in_flight_limit = 2 * workers
    with ProcessPoolExecutor(workers, mp_context=spawn, initializer=worker.initialize, initargs=(context,)) as pool:
        queue = iter(tasks)
        running = {}
        for task in queue:
            running[pool.submit(worker.execute, task)] = task
            if len(running) >= in_flight_limit:
                break
        while running:
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                task = running.pop(future)
                yield task, future.result()
                nxt = next(queue, None)
                if nxt is not None:
                    running[pool.submit(worker.execute, nxt)] = nxt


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
    remote_execute = ray.remote(num_cpus=1)(_ray_execute)
    context_ref = ray.put(context)
    try:
        pending = {remote_execute.remote(task, context_ref): task for task in tasks}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                yield pending.pop(ref), ray.get(ref)
    finally:
        if started_here:
            ray.shutdown()


def _ray_execute(task: EpisodeTask, context: worker.WorkerContext) -> EpisodeResult:
    worker.initialize(context)
    return worker.execute(task)


def run_tasks(
    tasks: list[EpisodeTask], context: worker.WorkerContext, backend: str, workers: int, address: str | None = None
) -> Iterator[tuple[EpisodeTask, EpisodeResult]]:
    """Dispatch to the backend named ``backend``."""
    if backend == "ray":
        return run_ray(tasks, context, workers, address)
    if backend != "local":
        raise ValueError(f"unknown backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if workers <= 1:
        return run_in_process(tasks, context)
    return run_process_pool(tasks, context, workers)
