"""The task registry of the built-in simulator: PickApple (the target task) and the auxiliary tasks.

``TASKS`` maps each task's name to its :class:`~handprior.sim.tasks.base.Task`: PickApple first, then the seven
pick-type tasks (:mod:`handprior.sim.tasks.pick`) and the six non-pick tasks
(:mod:`handprior.sim.tasks.nonpick`). The name is what ``handprior collect --task``, ``handprior sim check
--task`` and the env's ``task`` argument take; docs/tasks.md describes every task.

Importing this package imports no MuJoCo: task definitions are data until a scene is built.
"""

from __future__ import annotations

from handprior.errors import UnknownNameError
from handprior.sim.tasks.base import TASK_KINDS, Task, TaskKind
from handprior.sim.tasks.nonpick import AUXILIARY_NONPICK_TASKS
from handprior.sim.tasks.pick import AUXILIARY_PICK_TASKS, PICK_APPLE, TARGET_TASK

TASKS: dict[str, Task] = {t.name: t for t in (PICK_APPLE, *AUXILIARY_PICK_TASKS, *AUXILIARY_NONPICK_TASKS)}
"""Every task by name, the target task first."""


def get_task(name: str | Task) -> Task:
    """The task called ``name`` (a :class:`Task` is returned as is); an unknown name is a ``KeyError`` listing
    the known ones."""
    if isinstance(name, Task):
        return name
    if name not in TASKS:
        raise UnknownNameError(f"unknown task {name!r}: known tasks are {', '.join(TASKS)}")
    return TASKS[name]


def task_names(kind: TaskKind | None = None, auxiliary: bool = False) -> tuple[str, ...]:
    """Task names in registry order, optionally only one kind and/or only the auxiliary tasks."""
    return tuple(
        name for name, task in TASKS.items()
        if (kind is None or task.kind == kind) and not (auxiliary and name == TARGET_TASK)
    )


__all__ = ["TARGET_TASK", "TASKS", "TASK_KINDS", "Task", "TaskKind", "get_task", "task_names"]
