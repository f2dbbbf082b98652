"""The controls of the causal test, as demo steps: policies whose hand prior is known, run through the same
``poses swap`` + ``eval`` as the study's policies, into a store of their own (``runs/controls``), never the A-group's.

Two kinds (issue #28, point 4):

* **scripted** (:mod:`handprior.policies.controls`): the scripted expert with a written hand rule — the R3,R5 prior
  hard and at 0.8, the same prior keyed on R0,R6, and a rule that looks only at the apple;
* **learned prior, dose–response**: the built-in policy trained on the diversified set plus ``teleop_episodes``
  demonstrations from ``teleop_default`` with the apple on the left, of which round(p · N) (half up) take the apple
  with the right hand and the rest with the apple-side (left) hand, for each share p of :attr:`ControlsSizes.shares`.
  Each share's demonstrations are two ordinary ``handprior collect`` datasets (``--hand right`` and ``--hand auto``,
  each its own seed); since collect derives a demonstration's seed from (seed, pose, location, k), the dataset of n
  right-hand episodes is the first n of any larger one, so the shares differ only in how many of each.

Every control is then evaluated at teleop_default and right_sim with the paper's swap (R3,R5 from right_sim into
teleop_default and back) and its R0,R6 control, apple on the left: the bias the swap is to remove is the right hand on
left targets. :func:`controls_study_entry` is the study file's ``controls`` key that tells ``handprior report``
which policies are controls (``report/study.py``); the report judges each control's swap findings in a family of its
own and shows them in its "Controls" section, never among the A-group's findings.

:class:`ControlsStudy` only spells commands: :meth:`ControlsStudy.steps` is the list of ``(name, args)`` and
:meth:`ControlsStudy.run` hands each to a ``step(name, args)`` callable (the demo's
:meth:`handprior.demo_steps.StepRunner.step`), so the steps are checked against the CLI, shown in ``commands.sh``
and resumed like every other demo step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from handprior import fileio
from handprior.data.v21 import ALL_CAMERAS
from handprior.demo_steps import DemoStepFailed
from handprior.errors import InputError

BASE_POSE = "teleop_default"
"""Where the learned prior is planted and the swap's base (the paper's)."""
SOURCE_POSE = "right_sim"
"""The swap's source pose (the paper's)."""
SWAP_JOINTS = "R3,R5"
"""The paper's causal handle; ``poses swap --control`` adds the R0,R6 control (the least divergent right-arm
joints for the shipped poses)."""
PRIOR_LOCATION = "left"
"""The apple side of the planted demonstrations and of the evaluation: the bias is the right hand on left targets."""
RIGHT_SEED = 7100
"""``collect --seed`` of the right-hand demonstrations (no other demo collection uses it)."""
APPLE_SIDE_SEED = 7200
"""``collect --seed`` of the apple-side demonstrations."""
CONTROLS_MODULE = "handprior.policies.controls"
KEYED_FACTORY = "KeyedHandPrior"
"""The scripted controls' factory that reads a reference pose (``poses=``); ``AppleOnly`` takes no pose file."""
SCRIPTED_CONTROLS = {
    "ctl_r35": (KEYED_FACTORY, {}, "R3,R5 prior, hard: swap, reverse and contrast supported"),
    "ctl_r35_soft": (KEYED_FACTORY, {"strength": "0.8"}, "R3,R5 prior at 0.8: swap, reverse and contrast "
                                                             "supported"),
    "ctl_r06": (KEYED_FACTORY, {"joints": "R0,R6"}, "R0,R6 prior, hard: contrast contradicted"),
    "ctl_apple": ("AppleOnly", {}, "apple only: no swap finding supported"),
}
"""Scripted control policy name → (factory in :data:`CONTROLS_MODULE`, options, what it must show)."""


@dataclass(frozen=True)
class ControlsSizes:
    """How big the controls are.

    Attributes:
        teleop_episodes: N, the planted demonstrations per learned-prior policy (teleop_default × left apple).
        train_steps: optimiser steps of each learned-prior policy.
        episodes: evaluation episodes per policy × pose × condition (apple left).
        shares: the right-hand shares p of the planted demonstrations, one learned-prior policy each.
        scripted: whether the scripted controls run too.
    """

    teleop_episodes: int
    train_steps: int
    episodes: int
    shares: tuple[float, ...] = (0.0, 0.25, 0.5, 1.0)
    scripted: bool = True

    def __post_init__(self) -> None:
        bad = [p for p in self.shares if not 0.0 <= p <= 1.0]
        if bad or not self.shares:
            raise InputError(f"ControlsSizes.shares: every share must lie in [0, 1] (got {list(self.shares)})")
        for name in ("teleop_episodes", "train_steps", "episodes"):
            if getattr(self, name) < 1:
                raise InputError(f"ControlsSizes.{name} must be at least 1 (got {getattr(self, name)})")


def right_count(share: float, n: int) -> int:
    """round(share · n), halves up: the right-hand demonstrations of a share."""
    return int(math.floor(share * n + 0.5))


def prior_policy(share: float) -> str:
    """The learned-prior policy of a share: ``prior_025`` for 25 %."""
    return f"prior_{round(100 * share):03d}"


@dataclass(frozen=True)
class ControlsStudy:
    """The controls of one demo: its files (``out`` is the demo directory) and sizes.

    ``poses``: the demo's pose file (holds teleop_default and right_sim); ``diversified``: its diversified W
    dataset; ``policies``: where its checkpoints go; ``runs``: the folder of its stores (the controls' is
    ``runs/controls``)."""

    out: Path
    poses: Path
    diversified: Path
    policies: Path
    runs: Path
    sizes: ControlsSizes
    image_size: int = 64
    workers: int = 2

    @property
    def store(self) -> Path:
        return Path(self.runs) / "controls"

    @property
    def skipped(self) -> Path:
        """Where a failed swap step is recorded (the demo's ``.steps`` folder)."""
        return Path(self.out) / ".steps" / "controls_swap_poses.skipped"

    @property
    def swaps(self) -> Path:
        return Path(self.out) / "poses" / "controls_swaps.json"

    def dataset(self, hand: str, n: int) -> Path:
        return Path(self.out) / "data" / "controls" / f"teleop_{hand}_{n}"

    def run(self, step: Callable[[str, Sequence], None],
            trainings: Callable[[list[tuple[str, list]]], None] | None = None) -> Path | None:
        """Run every step through ``step(name, args)``, the trainings through ``trainings(steps)`` when given (the
        demo's ``_train_side_by_side``), else one by one through ``step``; returns the controls' store, or ``None``
        when ``poses swap`` found no feasible R3,R5 swap between the demo's poses (recorded in :attr:`skipped`;
        then nothing else runs and :meth:`study_entry` is ``None``)."""
        train = self._train_steps()
        if self.skipped.exists():  # decided once, like the demo's paper interventions: a resume does not retry
            return None
        try:
            step(*self._swap_step())
        except DemoStepFailed as exc:
            # Poses derived from small datasets can admit no feasible swap; the shipped ones do.
            fileio.write_text(self.skipped, f"{exc}\n")
            return None
        for name, args in self._collect_steps():
            step(name, args)
        if trainings is None:
            for name, args in train:
                step(name, args)
        else:
            trainings(train)
        for name, args in self._eval_steps():
            step(name, args)
        return self.store

    def steps(self) -> list[tuple[str, list]]:
        """Every step in order: the swap poses, the planted demonstrations, the trainings, the evaluations."""
        return [self._swap_step(), *self._collect_steps(), *self._train_steps(), *self._eval_steps()]

    def _swap_step(self) -> tuple[str, list]:
        return "controls_swap_poses", ["poses", "swap", "--base", BASE_POSE, "--source", SOURCE_POSE,
                                       "--joints", SWAP_JOINTS, "--control", "--both-directions",
                                       "--poses", self.poses, "--out", self.swaps]

    def _counts(self) -> list[tuple[float, int, int]]:
        n = self.sizes.teleop_episodes
        return [(p, right_count(p, n), n - right_count(p, n)) for p in self.sizes.shares]

    def _collect_steps(self) -> list[tuple[str, list]]:
        wanted = dict.fromkeys((hand, k) for _, right, apple in self._counts()
                               for hand, k in (("right", right), ("apple", apple)) if k)
        return [(f"controls_collect_{hand}_{k}", [
            "collect", "--poses", self.poses, "--select", BASE_POSE, "--locations", PRIOR_LOCATION,
            "--episodes", k, "--cameras", ALL_CAMERAS, "--hand", "right" if hand == "right" else "auto",
            "--seed", RIGHT_SEED if hand == "right" else APPLE_SIDE_SEED, "--image-size", self.image_size,
            "--workers", self.workers, "--out", self.dataset(hand, k),
        ]) for hand, k in wanted]

    def _train_steps(self) -> list[tuple[str, list]]:
        steps = []
        for share, right, apple in self._counts():
            name = prior_policy(share)
            args = ["train", "--out", self.policies / name, "--steps", self.sizes.train_steps,
                    "--image-size", self.image_size, "--dataset", f"{self.diversified}:W"]
            for hand, k in (("right", right), ("apple", apple)):
                if k:
                    args += ["--dataset", f"{self.dataset(hand, k)}:W"]
            steps.append((f"train_{name}", args))
        return steps

    def _eval_args(self) -> list:
        return ["eval", "--poses", self.poses, "--select", f"{BASE_POSE},{SOURCE_POSE}",
                "--interventions", self.swaps, "--locations", PRIOR_LOCATION, "--episodes", self.sizes.episodes,
                "--image-size", self.image_size, "--workers", self.workers, "--no-representations",
                "--out", self.store]

    def _eval_steps(self) -> list[tuple[str, list]]:
        steps = []
        if self.sizes.scripted:
            policies = []
            for name, (factory, options, _) in SCRIPTED_CONTROLS.items():
                if factory == KEYED_FACTORY:  # its reference is the demo's teleop_default, not the shipped one
                    options = {**options, "poses": self.poses}
                query = "&".join(f"{k}={v}" for k, v in options.items())
                policies += ["--policy", f"{name}=python:{CONTROLS_MODULE}:{factory}" + (f"?{query}" if query else "")]
            steps.append(("eval_controls_scripted", [*self._eval_args(), *policies]))
        learned = []
        for share in self.sizes.shares:
            learned += ["--policy", f"{prior_policy(share)}=builtin:{self.policies / prior_policy(share)}"]
        steps.append(("eval_controls_learned", [*self._eval_args(), *learned]))
        return steps

    def study_entry(self) -> dict | None:
        """The study file's ``controls`` key (``report/study.py``); ``None`` when the controls did not run."""
        if self.skipped.exists() or not self.swaps.exists():
            return None
        return controls_study_entry(self.sizes, self.swaps)

    def report_runs(self) -> list[Path]:
        """The stores ``handprior report`` should read besides the study's: the controls' (if they ran)."""
        return [self.store] if self.study_entry() is not None else []


def controls_study_entry(sizes: ControlsSizes, swaps: Path) -> dict:
    """``{"scripted": {policy: what it must show}, "learned_prior": {policy: share}, "swap": {...}}``: the swap's
    condition names as ``poses swap`` writes them into ``swaps`` (read from the file when it exists)."""
    return {
        "scripted": {name: expect for name, (_, _, expect) in SCRIPTED_CONTROLS.items()} if sizes.scripted else {},
        "learned_prior": {prior_policy(p): p for p in sizes.shares},
        "swap": {"base": BASE_POSE, "source": SOURCE_POSE, **swap_conditions(swaps)},
    }


def swap_conditions(swaps: Path) -> dict[str, str]:
    """The intervention, control, reverse and reverse-control condition names of the controls' swap file."""
    from handprior.interventions.pose_swap import swap_conditions_on
    from handprior.poses.posefile import load_pose_set

    poses = list(load_pose_set(swaps).values())
    reverse = swap_conditions_on(poses, SOURCE_POSE)
    names = {**swap_conditions_on(poses, BASE_POSE), "reverse": reverse.get("intervention"),
             "reverse_control": reverse.get("control")}
    return {k: v for k, v in names.items() if v}
