"""The one episode loop: plan → what the sink still needs → run on a backend → commit each result to the sink.

``eval`` and ``collect`` differ only in their sink and their worker program: ``eval`` commits policy episodes
to the rollout store (:mod:`handprior.evaluation.engine`), ``collect`` commits the scripted expert's
demonstrations to a LeRobot dataset (:mod:`handprior.evaluation.collect`). Both plan with
:mod:`handprior.evaluation.grid` (one seed rule), run on :mod:`handprior.evaluation.backends` (the process
pool, Ray, or this process) and resume through their sink: a sink leaves out of the plan what it already holds,
so running the same plan again after a crash completes it and after it finished adds nothing.

Only the calling process (the driver) commits, so the sink's files need to live only where the driver runs.
"""

from __future__ import annotations

from typing import Any, Protocol, Sequence

from handprior.evaluation.backends import WorkerPool, WorkerProgram, run_tasks


class Sink(Protocol):
    """Where results go, and what decides which planned tasks still run."""

    def pending(self, tasks: Sequence[Any]) -> list[Any]:
        """The tasks of the plan still to run (in the order to run them), e.g. all but the committed ones."""

    def commit(self, task: Any, result: Any) -> None:
        """Keep ``result`` of ``task`` (durably, before the next result); may raise to stop the run."""


def run_plan(
    sink: Sink,
    tasks: Sequence[Any],
    context: Any,
    program: WorkerProgram,
    backend: str = "local",
    workers: int = 1,
    address: str | None = None,
    pool: WorkerPool | None = None,
) -> None:
    """Run the tasks of ``tasks`` that ``sink`` still needs on ``backend`` (``workers`` processes or Ray CPUs,
    the Ray cluster at ``address``, or ``pool`` started ahead) and commit every result to ``sink`` as it
    arrives. Workers run ``program`` with ``context``. If the sink raises, the workers are stopped."""
    pending = sink.pending(tasks)
    if not pending:
        return
    results = run_tasks(pending, context, backend, workers, address, pool, program)
    try:
        for task, result in results:
            sink.commit(task, result)
    finally:
        close = getattr(results, "close", None)
        if close is not None:  # a generator: stops its pool or its Ray tasks now, not when collected
            close()
