"""The scripted expert of every task: PickApple's :class:`~handprior.sim.expert.ScriptedExpert` with a task's motion.

The phase machine, the hand rule, the mink IK (frame task on the grasp site, posture task, idle arm frozen or
parked) and the finger profiles are PickApple's; a :class:`Motion` sets the phase sequence and the parameters
that differ between tasks, and adds one phase:

``stroke``  the grasp site moves by a displacement, slowly: a fixed one (``stroke``; e.g. pull a drawer 10 cm
            towards the robot, press a button 2 cm down) or the one that takes the object to ``stroke_goal``
            (push or slide an object to a mark: the object's offset from the goal plus ``stroke_overshoot``
            along it, re-measured at every query, so the hand pushes until the object is there).

Approach and contact points (``pre_grasp_offset``, ``grasp_offset``) are relative to the object slot's position,
in the hand's heading frame (x along the fingers' heading, y sideways, z up) for grasps, or, with
``offsets_frame="stroke"``, in the stroke's frame (x along the stroke's horizontal direction; the world frame for
a vertical stroke), so that a push starts behind the object whatever the hand's heading.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from handprior.sim import expert as pick
from handprior.sim.tasks.base import Motion, Task

_SCALARS = ("phases", "gripping_phases", "palm_tilt_deg", "lift_height", "place_xy")


class TaskExpert(pick.ScriptedExpert):
    """:class:`~handprior.sim.expert.ScriptedExpert` following a task's :class:`Motion` (see the module)."""

    def __init__(self, motion: Motion, **kwargs) -> None:
        super().__init__(**kwargs)
        self.motion = motion
        # A motion's None means PickApple's value (the class attribute stays).
        for name in _SCALARS:
            if getattr(motion, name) is not None:
                setattr(self, name, getattr(motion, name))
        for name in ("pre_grasp_offset", "grasp_offset"):
            if getattr(motion, name) is not None:
                setattr(self, name, np.asarray(getattr(motion, name), dtype=float))
        if motion.place_surface_z is not None:
            self.release_z = motion.place_surface_z + motion.object_half_height + pick.RELEASE_CLEARANCE
        if motion.closed_hand is not None:
            self.closed_hand = {side: np.asarray(v, dtype=float) for side, v in motion.closed_hand.items()}

    def provenance(self) -> dict:
        return {**super().provenance(), "motion": {f.name: _plain(getattr(self.motion, f.name)) for f in fields(Motion)}}

    def act(self, observation) -> np.ndarray:
        # A push is closed-loop: at every query its target follows the object's measured offset from the goal.
        plan = self._plan
        if plan is not None and plan.phase == "stroke" and self.motion.stroke_goal is not None:
            q = np.asarray(observation["agent_pos"], dtype=float)
            plan.target = self._phase_target("stroke", q, np.asarray(observation["environment_state"], dtype=float))
        return super().act(observation)

    def _stroke_vector(self, apple: np.ndarray) -> np.ndarray:
        m = self.motion
        if m.stroke is not None:
            return np.asarray(m.stroke, dtype=float)
        goal = np.asarray(m.stroke_goal, dtype=float)
        goal = np.where(np.isnan(goal), apple[:2], goal)  # NaN: that coordinate stays
        return np.array([goal[0] - apple[0], goal[1] - apple[1], 0.0])

    def _stroke_frame(self, apple: np.ndarray) -> np.ndarray:
        vector = self._stroke_vector(apple)
        if np.hypot(vector[0], vector[1]) < 1e-9:
            return np.eye(3)
        return self._heading_frame(float(np.arctan2(vector[1], vector[0])))

    def _phase_target(self, phase: str, q: np.ndarray, apple: np.ndarray) -> np.ndarray | None:
        m = self.motion
        if m.offsets_frame == "stroke" and phase in ("approach", "descend"):
            offset = self.pre_grasp_offset if phase == "approach" else self.grasp_offset
            return apple + self._stroke_frame(apple) @ offset
        if phase == "stroke":
            site = self._site_position(q, self._plan.hand)
            vector = self._stroke_vector(apple)
            length = float(np.linalg.norm(vector))
            overshoot = vector / length * m.stroke_overshoot if length > 0 else 0.0
            return site + vector + overshoot
        return super()._phase_target(phase, q, apple)

    def _speed(self) -> float:
        if self._plan.phase == "stroke":
            return pick.SLOW_SPEED * self._plan.speed_scale
        return super()._speed()


def task_expert(task: Task, chunk: int, hand: str | None = None, variation: float = 0.0,
                seed: int = 0) -> pick.ScriptedExpert:
    """A task's scripted expert: PickApple's :class:`~handprior.sim.expert.ScriptedExpert` itself for an unchanged
    motion, else a :class:`TaskExpert` with the task's motion. (Here, not a method of ``Task``: the scene imports
    the task registry, and the expert imports the scene.)"""
    if task.motion == Motion():
        return pick.ScriptedExpert(hand=hand, chunk=chunk, variation=variation, seed=seed)
    return TaskExpert(task.motion, hand=hand, chunk=chunk, variation=variation, seed=seed)


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list, np.ndarray)):
        return [_plain(v) for v in value]
    return value
