"""What every part of the demo shares: where things are in ``DEMO_DIR``, how a step runs (:mod:`handprior.demo_steps`),
the argument lists of ``train`` and ``eval``, and the trainings side by side."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from handprior import fileio
from handprior.demo.controls import ControlsStudy
from handprior.demo.design import DemoSizes, Recipe, checkpoint_directory, study_recipes
from handprior.demo_steps import DemoStepFailed, StepRunner
from handprior.interventions.pose_swap import swap_conditions_on
from handprior.poses.posefile import load_pose_set


@dataclass
class DemoBase:
    """One demo run in ``out`` (see :mod:`handprior.demo`)."""

    out: Path
    sizes: DemoSizes
    quick: bool
    workers: int
    log: Callable[[str], None] = print
    configs: tuple[str, ...] = ()
    """Table II configurations of the composition study (:func:`parse_configs`); empty: no composition study."""

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        self.poses = self.out / "poses" / "poses.json"
        self.designs = self.out / "poses" / "designs.json"
        self.data = self.out / "data"
        self.policies = self.out / "policies"
        # One rollout store for every evaluation: the probes resume it with more poses, conditions and
        # episodes, so each probe pairs with the baseline episodes by seed and no cell is measured twice.
        self.study_run = self.out / "runs" / "study"
        self.composition_run = self.out / "runs" / "composition"
        # The pose files collected for the augmentation and its sham (δ may shrink: see _collect_augmentation).
        self.extra_poses = {"augment": self.out / "poses" / "augment.json"}
        self.groups = self.out / "groups"
        self.recipes: dict[str, Recipe] = study_recipes(self.sizes)
        self.controls = ControlsStudy(self.out, self.poses, self.data / "diversified", self.policies,
                                      self.out / "runs", self.sizes.controls, self.sizes.image_size,
                                      self.workers) if self.sizes.controls else None
        self.runner = StepRunner(self.out, self.log)

    @property
    def augment_poses(self) -> Path:
        return self.extra_poses["augment"]

    def _step(self, name: str, args: Sequence[str]) -> None:
        """Run ``handprior ARGS`` unless step ``name`` already finished; record the command."""
        self.runner.step(name, args)

    def _steps_side_by_side(self, steps: Sequence[tuple[str, Sequence[str]]], lanes: int) -> None:
        """Independent steps ``(name, args)``: one by one (:meth:`_step`), or ``lanes`` at a time side by side."""
        if lanes <= 1:
            for name, args in steps:
                self._step(name, args)
            return
        self.runner.side_by_side(steps, lanes)

    def _metrics(self, run: Path) -> dict:
        result = subprocess.run(
            [sys.executable, "-m", "handprior", "metrics", str(run), "--json"], capture_output=True, text=True
        )
        if result.returncode != 0:
            raise DemoStepFailed(f"handprior metrics {run} failed: {result.stderr.strip()}")
        return json.loads(result.stdout)

    # -- training -----------------------------------------------------------------------------------------

    def _recipe_trainings(self, recipe: Recipe, data_args: list, steps: int | None = None,
                          prefix: str = "train") -> list[tuple[str, list]]:
        """Every checkpoint of ``recipe`` trained on ``data_args`` (``--dataset …`` or ``--config ID --groups G``)
        for ``steps`` (default ``train_steps``): today one ordinary single-seed ``train`` step per seed, named
        ``<prefix>_<checkpoint>`` and run side by side by :meth:`_train_side_by_side`. The one place that decides
        how a recipe's seeds are trained, so a batched ``train --seeds K --seed S --out policies/<recipe>`` (which
        writes ``seed<s>`` per seed) replaces them here."""
        return [(f"{prefix}_{recipe.checkpoint(seed)}", [
            "train", *data_args, "--out", checkpoint_directory(self.policies, recipe.checkpoint(seed)),
            "--steps", steps or self.sizes.train_steps, "--image-size", self.sizes.image_size, "--seed", seed,
        ]) for seed in recipe.seeds]

    def _train_side_by_side(self, trainings: Sequence[tuple[str, list]]) -> None:
        """Independent trainings, ``workers`` at a time, each with ``workers // lanes`` gradient workers
        (``train --threads``). A training's workers synchronise at every step: on two cores two of them trained the W
        recipe 1.65× as fast as one, two one-worker trainings side by side 2.0× (1.20–1.26× the two-worker rate in
        each round; ``benchmarks/train_throughput.py --side-by-side``, docs/running.md).
        The lanes follow from the whole list, not from what is left of it, so a resumed training keeps the
        ``--threads`` it was started with (``train`` refuses to resume with another)."""
        lanes = min(self.workers, len(trainings))
        if lanes > 1:
            trainings = [(name, [*args, "--threads", max(1, self.workers // lanes)]) for name, args in trainings]
        self._steps_side_by_side(trainings, lanes)

    # -- evaluation ---------------------------------------------------------------------------------------

    def _checkpoints(self, *recipes: str) -> list[str]:
        """Every checkpoint of each of ``recipes``, recipe by recipe."""
        return [c for name in recipes for c in self.recipes[name].checkpoints]

    def _first(self, recipe: str) -> str:
        """The checkpoint of ``recipe`` that the checkpoint-level probes use (seed 0)."""
        return self.recipes[recipe].first

    def _policy_args(self, *checkpoints: str) -> list[str]:
        args: list[str] = []
        for name in checkpoints:
            args += ["--policy", f"{name}=builtin:{checkpoint_directory(self.policies, name)}"]
        return args

    def _eval_args(self, run: Path, episodes: int, locations: str, select: Sequence[str] | None = None) -> list[str]:
        args = ["eval", "--poses", self.poses, "--locations", locations, "--episodes", episodes,
                "--image-size", self.sizes.image_size, "--workers", self.workers, "--out", run]
        if select:
            args += ["--select", ",".join(select)]
        return args

    def _probe_end(self, confirmation: int) -> int:
        """``eval --episodes`` of a probe: the store resumes and adds only indices it lacks, so asking for
        ``eval_episodes + confirmation`` runs the confirmation indices eval_episodes.. on the chosen poses."""
        return self.sizes.eval_episodes + confirmation

    # -- helpers ------------------------------------------------------------------------------------------

    def _pose_values(self) -> dict[str, np.ndarray]:
        return load_pose_set(self.poses).values_by_name()

    def _swap_conditions(self, base: str) -> dict:
        """The names of the swap intervention on ``base`` and of its control, from ``poses swap``'s output."""
        return swap_conditions_on(load_pose_set(self.out / "poses" / "swaps.json").values(), base)

    def _save_json(self, name: str, doc: dict) -> Path:
        path = self.out / name
        fileio.write_json(path, doc)
        return path
