"""The demo's pipeline (:class:`Demo`): the steps in order, the decisions between them, and the study file."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from handprior.demo.augment import AugmentSteps
from handprior.demo.composition import CompositionSteps, configuration_recipe, reused_configurations
from handprior.demo.design import (
    A_GROUP,
    EXPERT,
    POLICY_COUPLED_H,
    POLICY_COUPLED_W,
    POLICY_DIVERSIFIED_H,
    POLICY_DIVERSIFIED_W,
)
from handprior.demo.probes import ProbeSteps, choose_probes
from handprior.demo.study_file import StudyInputs, study_document
from handprior.sources import load_sources

A_GROUP_DATA = {POLICY_COUPLED_H: ("coupled", "H"), POLICY_COUPLED_W: ("coupled", "W"),
                POLICY_DIVERSIFIED_H: ("diversified", "H"), POLICY_DIVERSIFIED_W: ("diversified", "W")}
"""Each A-group recipe's training data: the coupled or diversified set (``DEMO_DIR/data/…``), H or W."""


class Demo(ProbeSteps, AugmentSteps, CompositionSteps):
    """One demo run in ``out`` (see :mod:`handprior.demo`)."""

    def run(self) -> Path:
        self.out.mkdir(parents=True, exist_ok=True)
        started = time.perf_counter()
        self._collection_poses()
        self._collect_builtin_datasets()
        self._evaluation_poses()
        if self.configs:
            self._composition()
        # The W trainings first: they take 2.5 times as long, so the H ones follow them side by side.
        self._train_side_by_side([
            training for name in (POLICY_COUPLED_W, POLICY_DIVERSIFIED_W, POLICY_COUPLED_H, POLICY_DIVERSIFIED_H)
            for training in self._recipe_trainings(self.recipes[name], self._a_group_data(name))
        ])
        picks = self._picks(self._evaluate_main())
        self._paper_interventions()
        self._probe_swap(picks)
        self._probe_masks(picks)
        sham = self._augment(picks)
        self._pca()
        self._pose_sensitivity(picks)
        if self.controls:
            self.controls.run(self._step, self._train_side_by_side)
        report = self._report(picks, sham)
        self.log(f"demo finished in {time.perf_counter() - started:.0f} s; report: {report}")
        return report

    def _a_group_data(self, recipe: str) -> list[str]:
        dataset, camera_format = A_GROUP_DATA[recipe]
        return ["--dataset", f"{self.data / dataset}:{camera_format}"]

    def _picks(self, main_run: Path) -> dict:
        """The probes' poses, decided once from the main evaluation's seed-0 checkpoints (later probes add episodes
        to the same store, so deciding again on resume could pick differently)."""
        path = self.out / "picks.json"
        if path.exists():
            return json.loads(path.read_text())
        picks = choose_probes(self._metrics(main_run), self._pose_values(), load_sources([main_run]).labels,
                              self._first(POLICY_DIVERSIFIED_W), self._first(POLICY_DIVERSIFIED_H))
        self._save_json(path.name, picks)
        return picks

    def _evaluation_poses(self) -> None:
        """The 17 poses, derived from the datasets this demo trains on: left_sim, right_sim, teleop_default and
        dataset_mean from its coupled data, left_real / right_real from its real data, synthetic_unseen from the
        PCA of its diversified data (at the full sizes these are the shipped poses)."""
        self._step("poses", ["poses", "build", "--from-dataset", f"coupled={self.data / 'coupled'}",
                             "--from-dataset", f"real={self.data / 'real'}",
                             "--from-dataset", f"training={self.data / 'diversified'}", "--out", self.poses])

    def _collection_poses(self) -> None:
        if not self.designs.exists():
            from handprior.poses.builtin_datasets import DESIGNS
            from handprior.poses.posefile import Pose, PoseSet, save_pose_set

            nominal = PoseSet()
            for design in DESIGNS.values():
                for part in design.parts:
                    for name, values in part.poses.items():
                        if name not in nominal:
                            nominal.add(Pose(name, np.asarray(values), {"method": "nominal", "design": design.name}))
            save_pose_set(nominal, self.designs)

    def _collect_builtin_datasets(self) -> None:
        from handprior.poses.builtin_datasets import DESIGNS

        sizes = {"coupled": self.sizes.coupled_episodes, "diversified": self.sizes.diversified_episodes,
                 "real": self.sizes.real_episodes}
        for design in DESIGNS.values():
            largest = max(part.episodes for part in design.parts)
            for part in design.parts:
                # A smaller size keeps the parts' proportions (e.g. the coupled design's share of right-target
                # starts from the teleoperation default posture, which sets teleop_default − right_sim).
                size = sizes[design.name]
                episodes = part.episodes if size is None else max(1, round(size * part.episodes / largest))
                self._step(f"collect_{design.name}_{part.name}", [
                    "collect", "--poses", self.designs, "--select", ",".join(part.poses),
                    "--locations", ",".join(part.locations), "--episodes", episodes,
                    "--cameras", design.cameras, "--hand", part.hand, "--pose-jitter", part.pose_jitter,
                    "--variation", part.variation, "--seed", part.seed, "--image-size", self.sizes.image_size,
                    "--workers", self.workers, "--out", self.data / design.name,
                ])


    def _evaluate_main(self) -> Path:
        """Every checkpoint of the A group and the scripted expert on the 17 poses × left/center/right."""
        run = self.study_run
        self._step("eval_main", [
            *self._eval_args(run, self.sizes.eval_episodes, "left,center,right"), "--no-representations",
            *self._policy_args(*self._checkpoints(*A_GROUP)), "--policy", f"{EXPERT}=scripted",
        ])
        return run

    def _pca(self) -> None:
        self._step("pca", [
            "poses", "pca", self.poses, *self.extra_poses.values(), "--arms-only",
            "--dataset", self.data / "coupled", "--dataset", self.data / "diversified", "--dataset", self.data / "real",
            "--out", self.out / "pca.png",
        ])

    def _report(self, picks: dict, sham: bool = False) -> Path:
        self._step("render_poses", ["poses", "render", self.poses, "--out", self.out / "poses.png"])
        self._step("render_augment", ["poses", "render", self.augment_poses, "--out", self.out / "augment_poses.png"])
        reused = reused_configurations(self.sizes, self.configs)
        recipes = {**self.recipes, **{c: configuration_recipe(self.sizes, c) for c in self._trained_configurations()}}
        doc = study_document(self.sizes, recipes, StudyInputs(
            out=self.out, quick=self.quick, picks=picks, swap=self._swap_conditions(picks["biased_pose"]),
            reverse=self._swap_conditions(picks["source_pose"]),
            swap_files=tuple(sorted((self.out / "poses").glob("paper_*.json"))),
            configurations={c: reused.get(c, c) for c in self.configs}, sham=sham))
        controls = self.controls.study_entry() if self.controls else None
        if controls:
            doc["controls"] = controls
        study_path = self._save_json("study.json", doc)
        report = self.out / "report.html"
        runs = [self.study_run, *([self.composition_run] if self._trained_configurations() else []),
                *(self.controls.report_runs() if self.controls else [])]
        # A report per set of configurations: adding configurations to a finished demo writes the report again.
        name = "report" + "".join(f"_{c}" for c in self.configs)
        self._step(name, ["report", *runs, "--study", study_path, "--out", report])
        return report

