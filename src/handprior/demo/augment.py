"""Targeted augmentation with its controls (issue #27.4): demonstrations at ±δ along PC1 around the weakest pose
of diversified_H's seed-0 checkpoint, diversified_H retrained with them (augmented_H), and a *sham* retrain with
as many added episodes at ±δ around the pose farthest from the weak one (sham_H); augmented_H and sham_H are
compared with the diversified_H checkpoints trained apart from the choice (:func:`~handprior.demo.design.
augmentation_split`), at the weak pose, on fresh episode indices."""

from __future__ import annotations

import json
from pathlib import Path

from handprior import fileio
from handprior.data.v21 import ALL_CAMERAS
from handprior.demo.base import DemoBase
from handprior.demo.design import POLICY_AUGMENTED_H, POLICY_SHAM_H, augmentation_split
from handprior.demo_steps import DemoStepFailed

AUGMENT_STEP_SCALES = (1.0, 0.5, 0.25)
"""Multiples of ``poses augment``'s default δ tried in turn when the expert cannot demonstrate from an augmentation
pose (e.g. PC1 + δ from teleop_default leaves the expert's reach): the poses stay on the component, nearer the
weak pose."""
AUGMENT_SEED = 6500
"""``collect --seed`` of the augmentation's and the sham's demonstrations."""


class AugmentSteps(DemoBase):
    """The augmentation steps of :class:`~handprior.demo.pipeline.Demo`."""

    def _augment(self, picks: dict) -> bool:
        """Collect, retrain (augmented_H and, when its poses can be demonstrated, sham_H, each with the seeds of
        :func:`~handprior.demo.design.study_recipes`) and evaluate at the weak pose; whether the sham ran."""
        weak = picks["weakest_pose"]
        diversified = ["--dataset", f"{self.data / 'diversified'}:H"]
        augment_data = self._collect_augmentation(weak)
        trainings = self._recipe_trainings(self.recipes[POLICY_AUGMENTED_H], [*diversified, "--dataset", f"{augment_data}:H"])
        sham_data = self._collect_sham(picks.get("sham_pose"))
        if sham_data is not None:
            trainings += self._recipe_trainings(self.recipes[POLICY_SHAM_H], [*diversified, "--dataset", f"{sham_data}:H"])
        self._train_side_by_side(trainings)
        _, compared = augmentation_split(self.recipes)
        retrained = self._checkpoints(POLICY_AUGMENTED_H, *([POLICY_SHAM_H] if sham_data is not None else []))
        self._step("eval_augment", [
            *self._eval_args(self.study_run, self._probe_end(self.sizes.augment_eval_episodes), "left,center,right",
                             [weak]),
            "--no-representations", *self._policy_args(*compared, *retrained),
        ])
        return sham_data is not None

    def _collect_sham(self, far: str | None) -> Path | None:
        """The sham's demonstrations around ``far`` (``picks.json``'s ``sham_pose``; ``None`` in picks made before
        the sham existed), or ``None`` when the expert cannot demonstrate there at any δ (recorded once)."""
        skipped = self.out / ".steps" / "sham.skipped"
        if far is None or skipped.exists():
            self.log(f"[skip] sham retrain: {skipped.read_text().strip() if far else 'no sham_pose in picks.json'}")
            return None
        try:
            return self._collect_augmentation(far, "sham")
        except DemoStepFailed as exc:
            fileio.write_text(skipped, f"{exc}\n")
            self.log(f"[skip] sham retrain: {exc}")
            return None

    def _collect_augmentation(self, around: str, kind: str = "augment") -> Path:
        """Demonstrations at ±δ along PC1 around ``around`` (PCA of the 14 arm joints: the augmentation moves the
        arm configuration, and the hands keep their values, since a start pose's open hand sits on its joint
        limits); ``kind`` names the files (``augment`` or ``sham``). When the expert cannot demonstrate from one
        of the poses, δ shrinks by :data:`AUGMENT_STEP_SCALES`; each failure is recorded once, so a resume does
        not retry it. Sets ``extra_poses[kind]`` to the pose file collected and returns the dataset."""
        delta = None
        for scale in AUGMENT_STEP_SCALES:
            tag = kind + ("" if scale == 1 else f"_{scale:g}delta")
            poses, data = self.out / "poses" / f"{tag}.json", self.data / tag
            self._step(f"{kind}_poses{tag[len(kind):]}", [
                "poses", "augment", "--around", around, "--pc", 1, "--arms-only", "--poses", self.poses,
                "--dataset", self.data / "diversified", *([] if delta is None else ["--delta", delta * scale]),
                "--out", poses,
            ])
            failed = self.out / ".steps" / f"collect_{tag}.failed"
            if not failed.exists():
                try:
                    self._step(f"collect_{tag}", [
                        "collect", "--poses", poses, "--locations", "left,right",
                        "--episodes", self.sizes.augment_episodes, "--cameras", ALL_CAMERAS, "--seed", AUGMENT_SEED,
                        "--image-size", self.sizes.image_size, "--workers", self.workers, "--out", data,
                    ])
                    self.extra_poses[kind] = poses
                    return data
                except DemoStepFailed as exc:
                    fileio.write_text(failed, f"{exc}\n")
            self.log(f"[skip] {kind} at {scale:g} δ around {around}: the expert cannot demonstrate from "
                     f"every pose of {poses.name} ({failed.read_text().strip()})")
            delta = delta or json.loads(poses.read_text())["poses"][0]["provenance"]["delta"]
        raise DemoStepFailed(f"the expert cannot demonstrate from the {kind} poses around {around} at any of "
                             f"{', '.join(f'{scale:g} δ' for scale in AUGMENT_STEP_SCALES)} (δ = {delta:.3f} rad)")
