"""Checks of poses in the built-in simulator: is each a usable start pose, and can the scripted expert finish from it?

Feasibility (:func:`handprior.sim.feasibility.pose_problems`): joint limits, self-collision, and clearance from the
table, plate and floor, and from the apple at each location (left, center, right). The expert check runs
:class:`~handprior.sim.expert.ScriptedExpert` (default hand rule, no variation) once per location and seed, with the
apple jittered as ``handprior collect`` does by default.

This is the one poses module that needs the simulator; it imports it when a :class:`SimulatorChecks` is built, so
importing :mod:`handprior.poses` stays free of MuJoCo. The derivations take its :meth:`SimulatorChecks.problems` as
their ``feasible`` argument.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from handprior.sim.layout import APPLE_JITTER
from handprior.vocabulary import APPLE_LOCATIONS


@dataclass(frozen=True)
class ExpertRun:
    """One scripted-expert episode from a pose: where the apple was, the seed, the outcome, the hand that attempted
    (``left``/``right``/``none``) and the stage the episode ended in."""

    location: str
    seed: int
    success: bool
    hand: str
    stage: str


@dataclass(frozen=True)
class PoseReport:
    """Everything wrong with one pose (empty when it is feasible) and its expert runs (if any were asked for)."""

    name: str
    problems: tuple[str, ...]
    runs: tuple[ExpertRun, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.problems and all(run.success for run in self.runs)


class SimulatorChecks:
    """The PickApple scene without cameras, for feasibility checks and expert runs."""

    def __init__(self, apple_jitter: float = APPLE_JITTER, env=None) -> None:
        """``env``: check in this already built PickApple env instead of building one (its cameras do not matter
        for feasibility; the expert runs would render them)."""
        from handprior.sim.env import PickAppleEnv

        self.env = env if env is not None else PickAppleEnv(cameras=(), render_every=0, apple_jitter=apple_jitter)
        self.embodiment = self.env.embodiment
        self._expert = None

    def problems(self, q: np.ndarray) -> list[str]:
        """Why ``q`` (28 values, radians) cannot start an episode at some apple location; empty when it can.

        Problems that occur only with the apple at one location say so (``… (apple left)``).
        """
        from handprior.sim.feasibility import pose_problems

        env = self.env
        out = pose_problems(env.model, env.index, q, None, self.embodiment)
        for location in APPLE_LOCATIONS:
            with_apple = pose_problems(env.model, env.index, q, location, self.embodiment)
            out += [f"{p} (apple {location})" for p in with_apple if p not in out]
        return out

    def run_expert(self, q: np.ndarray, location: str, seed: int) -> ExpertRun:
        """One scripted-expert episode from ``q`` with the apple at ``location`` (placement jitter seeded)."""
        from handprior.sim.expert import ScriptedExpert

        if self._expert is None:
            self._expert = ScriptedExpert()
        env, expert = self.env, self._expert
        observation, _ = env.reset(seed=seed, options={"pose": np.asarray(q, dtype=float), "apple_location": location})
        expert.reset(seed=seed)
        while True:
            for action in expert.act(observation):
                observation, _, terminated, truncated, info = env.step(action)
                if terminated or truncated:
                    label = info["episode_label"]
                    return ExpertRun(location, seed, bool(label.success), label.hand, label.stage)

    def report(self, name: str, q: np.ndarray, expert_seeds: Iterable[int] = ()) -> PoseReport:
        """Feasibility of ``q`` and, if it is feasible, expert runs for every location × seed."""
        problems = tuple(self.problems(q))
        seeds = list(expert_seeds)
        runs = () if problems else tuple(self.run_expert(q, loc, s) for loc in APPLE_LOCATIONS for s in seeds)
        return PoseReport(name, problems, runs)
