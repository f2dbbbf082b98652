"""The whole study in one pipeline: the paper's diagnosis-and-mitigation loop on the built-in simulator.

Every step is an ordinary ``handprior`` command, run as a subprocess and appended to ``DEMO_DIR/commands.sh``,
so the run can be read, repeated or adapted to your own policy step by step. Each command resumes its own
output, and a finished step leaves a marker in ``DEMO_DIR/.steps/``, so re-running the demo after an
interruption continues where it stopped. Decisions between steps (which pose to intervene on, which pose to
augment) are read from the measurements, never fixed in advance:

1. the nominal collection poses of the built-in designs;
2. demonstrations: the coupled two-pose set (high camera), the diversified eight-pose set (high + wrist), the
   stand-in real set (high camera, teleoperation-like expert); then the 17-pose evaluation set derived from
   these datasets' first frames (``poses build --from-dataset``);
3. the built-in policy trained on coupled-H, coupled-W, diversified-H and diversified-W (the paper's A1 and A2
   before and after pose diversification), ``workers`` trainings side by side (their output in ``DEMO_DIR/logs``);
4. all four evaluated on the 17 poses × apple left/center/right;
5. the paper's interventions whatever the data say: teleop_default ↔ right_sim swapping R3,R5 and its
   control (R0,R6), both directions, for the W policies (R3 alone is infeasible in this scene); the
   pose08 ↔ teleop_default swap of the four most divergent arm joints for all four policies; then, at the pose
   where the W policy uses a wrong hand most (chosen on the main run by behaviour, tested on fresh episodes):
   the data-driven joint swap with its control (both directions) for the W and H policies, and the wrist masks
   for the W policy;
6. targeted augmentation: two poses at ±δ along PC1 around the H policy's weakest pose, collected, the H policy
   retrained with them, and both evaluated again at that pose;
7. the PCA pose map and the HTML report.

With ``configs`` (``demo --configs a,b,c,d,e`` or ``all``), the training-composition study runs right after the
17 poses exist (it needs nothing else of the main study): the stand-in dataset groups (``collect-groups``, with
this demo's diversified and real datasets as P_sim and P_real, which it would otherwise collect again), the
chosen Table II configurations trained by name (``train --config``) and evaluated on the 17 poses ×
left/center/right into their own store ``runs/composition`` (same seed, so episode k pairs with episode k of
the main run); the report reads both stores and its composition section compares them.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from handprior.errors import InputError
from handprior import fileio
from handprior.data.v21 import ALL_CAMERAS
from handprior.demo_steps import DemoStepFailed, StepRunner
from handprior.poses.posefile import load_pose_set
from handprior.sources import load_sources
from handprior.vocabulary import TABLE2_CONFIGURATIONS

POLICY_COUPLED_H = "coupled_H"
POLICY_COUPLED_W = "coupled_W"
POLICY_DIVERSIFIED_H = "diversified_H"
POLICY_DIVERSIFIED_W = "diversified_W"
POLICY_AUGMENTED_H = "augmented_H"
SENSITIVITY_FILES = {"open_loop": "open_loop.json", "risk": "risk.json", "sweep": "sweep/sweep.json"}
"""The pose-sensitivity results under ``DEMO_DIR/sensitivity`` that the report reads (study.json: sensitivity)."""


@dataclass(frozen=True)
class DemoSizes:
    """How big each part of the study is (episodes are per pose × apple location unless stated).

    Attributes:
        coupled_episodes: per part and location of the coupled design (``None``: the design's own, 306 in all).
        diversified_episodes: pose01–08 × apple left/right.
        real_episodes: the stand-in real set.
        augment_episodes: each augmentation pose × apple left/right.
        train_steps: optimiser steps of each built-in policy.
        eval_episodes: each policy × the 17 poses × left/center/right (indices 0..eval_episodes−1: the main
            evaluation, on which the probes' poses are chosen).
        probe_episodes: swaps and wrist masks, per pose × apple left/right, on fresh episode indices after the
            main evaluation's (the confirmation episodes: only these enter the probes' verdicts).
        augment_eval_episodes: before/after at the augmented pose, per location, fresh indices likewise.
        image_size: camera images, pixels (collection and evaluation).
    """

    coupled_episodes: int | None
    diversified_episodes: int
    real_episodes: int
    augment_episodes: int
    train_steps: int
    eval_episodes: int
    probe_episodes: int
    augment_eval_episodes: int
    image_size: int = 64
    config_train_steps: int | None = None
    """Optimiser steps of each Table II configuration (``None``: ``train_steps``): nine policies to train."""
    quick_groups: bool = True
    """The composition study's auxiliary tasks at ``collect-groups --quick`` sizes instead of the full ones (13
    tasks × 48 episodes); P_sim and P_real are the demo's diversified and real datasets either way."""


QUICK = DemoSizes(
    coupled_episodes=6, diversified_episodes=3, real_episodes=2, augment_episodes=3,
    train_steps=1000, eval_episodes=1, probe_episodes=3, augment_eval_episodes=4,
)
"""``demo --quick``: the same pipeline at sizes that finish in about 20 minutes on 2 cores (policies are weak)."""
FULL = DemoSizes(
    coupled_episodes=None, diversified_episodes=19, real_episodes=24, augment_episodes=19,
    train_steps=4000, eval_episodes=14, probe_episodes=20, augment_eval_episodes=20, quick_groups=False,
)
"""The paper's dataset sizes (306 coupled, 304 diversified episodes). Evaluation sizes from ``handprior plan``
(docs/report.md, "Sizes of the full demo"): 14 per pose × location detect teleop_default's H_prior +0.25 (A2)
against 0 with 80 % power after Holm over 3 policies (per-episode H sd 0.38); 20 confirmation episodes per side
detect the both-wrist mask's 60 → 20 % (40 pairs, 28 needed) and the same-side mask's 87.5 → 31 % (20 pairs, 15
needed) and the swap's 87.5 → 0 % (8 needed); 20 per location at the augmented pose detect 30 → 75 % (60 pairs,
24 needed)."""


@dataclass
class Demo:
    """One demo run in ``out`` (see the module docstring)."""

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
        self.augment_poses = self.out / "poses" / "augment.json"  # the augmentation poses collected (δ may shrink)
        self.groups = self.out / "groups"
        self.runner = StepRunner(self.out, self.log)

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

    # -- the pipeline -------------------------------------------------------------------------------------

    def run(self) -> Path:
        self.out.mkdir(parents=True, exist_ok=True)
        started = time.perf_counter()
        self._collection_poses()
        self._collect_builtin_datasets()
        self._evaluation_poses()
        if self.configs:
            self._composition()
        # The W trainings first: they take 2.5 times as long, so the H pair follows them side by side.
        self._train_side_by_side([
            self._train_step(POLICY_COUPLED_W, [f"{self.data / 'coupled'}:W"]),
            self._train_step(POLICY_DIVERSIFIED_W, [f"{self.data / 'diversified'}:W"]),
            self._train_step(POLICY_COUPLED_H, [f"{self.data / 'coupled'}:H"]),
            self._train_step(POLICY_DIVERSIFIED_H, [f"{self.data / 'diversified'}:H"]),
        ])
        picks = self._picks(self._evaluate_main())
        self._paper_interventions()
        self._probe_swap(picks)
        self._probe_masks(picks)
        self._augment(picks)
        self._pca()
        self._pose_sensitivity(picks)
        report = self._report(picks)
        self.log(f"demo finished in {time.perf_counter() - started:.0f} s; report: {report}")
        return report

    def _picks(self, main_run: Path) -> dict:
        """The probes' poses, decided once from the main evaluation (later probes add episodes to the same
        store, so deciding again on resume could pick differently)."""
        path = self.out / "picks.json"
        if path.exists():
            return json.loads(path.read_text())
        picks = choose_probes(self._metrics(main_run), self._pose_values(), load_sources([main_run]).labels)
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

    def _train_step(self, name: str, datasets: list[str]) -> tuple[str, list]:
        args = ["train", "--out", self.policies / name, "--steps", self.sizes.train_steps,
                "--image-size", self.sizes.image_size]
        for dataset in datasets:
            args += ["--dataset", dataset]
        return f"train_{name}", args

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

    def _composition(self) -> None:
        """The training-composition study: the groups, each chosen configuration trained by name, and all of them
        evaluated on the 17 poses × left/center/right (one step per set of configurations: the store resumes and
        adds only the policies it lacks)."""
        # P_sim and P_real are the diversified and real designs this demo has collected already: reuse them.
        self._step("collect_groups", ["collect-groups", "--out", self.groups, *(["--quick"] if self.sizes.quick_groups
                                                                               else []),
                                      "--reuse", f"P_sim={self.data / 'diversified'}",
                                      "--reuse", f"P_real={self.data / 'real'}",
                                      "--workers", self.workers, "--image-size", self.sizes.image_size])
        groups = self._save_json("groups/table2_groups.json", table2_groups(self.groups))
        self._train_side_by_side([(f"train_config_{name}", [
            "train", "--config", name, "--groups", groups, "--out", self.policies / name,
            "--steps", self.sizes.config_train_steps or self.sizes.train_steps,
            "--image-size", self.sizes.image_size,
        ]) for name in self.configs])
        self._step(f"eval_composition_{'-'.join(self.configs)}", [
            *self._eval_args(self.composition_run, self.sizes.eval_episodes, "left,center,right"),
            "--no-representations", *self._policy_args(*self.configs),
        ])

    def _policy_args(self, *names: str) -> list[str]:
        args: list[str] = []
        for name in names:
            args += ["--policy", f"{name}=builtin:{self.policies / name}"]
        return args

    def _eval_args(self, run: Path, episodes: int, locations: str, select: Sequence[str] | None = None) -> list[str]:
        args = ["eval", "--poses", self.poses, "--locations", locations, "--episodes", episodes,
                "--image-size", self.sizes.image_size, "--workers", self.workers, "--out", run]
        if select:
            args += ["--select", ",".join(select)]
        return args

    def _evaluate_main(self) -> Path:
        run = self.study_run
        self._step("eval_main", [
            *self._eval_args(run, self.sizes.eval_episodes, "left,center,right"), "--no-representations",
            *self._policy_args(*A_GROUP), "--policy", f"{EXPERT}=scripted",
        ])
        return run

    def _paper_interventions(self) -> None:
        """The paper's joint-level interventions, run for the W policies whatever the main run shows (Table III),
        and the four-joint pose08 ↔ teleop_default swap for every A-group policy (its transfer, Table IV)."""
        for name, base, source, joints, policies, exact in PAPER_SWAPS:
            swaps = self.out / "poses" / f"paper_{name}.json"
            if joints is None:  # the paper's "four arm joints with the largest absolute position differences"
                joints = ["--joints", ",".join(self._most_divergent_arm_joints(base, source, 4))]
            skipped = self.out / ".steps" / f"paper_swap_{name}.skipped"
            if skipped.exists():  # decided once, like the picks: a resume does not try again
                self.log(f"[skip] paper intervention {name}: {skipped.read_text().strip()}")
                continue
            try:
                self._step(f"paper_swap_{name}", ["poses", "swap", "--base", base, "--source", source, *joints,
                                                  "--both-directions", "--poses", self.poses, "--out", swaps])
            except DemoStepFailed as exc:
                # Poses derived from small datasets can admit no feasible swap; the shipped ones do.
                fileio.write_text(skipped, f"{exc}\n")
                self.log(f"[skip] paper intervention {name}: {exc}")
                continue
            if exact and _extended(swaps):  # it became another row's swap; the report shows why this row is empty
                self.log(f"[skip] paper intervention {name}: infeasible alone, `poses swap` extended its joints")
                continue
            self._step(f"eval_paper_{name}", [
                *self._eval_args(self.study_run, self.sizes.probe_episodes, "left,right", [base, source]),
                "--interventions", swaps, "--no-representations", *self._policy_args(*policies),
            ])

    def _most_divergent_arm_joints(self, a: str, b: str, k: int) -> list[str]:
        from handprior.embodiment import short_name
        from handprior.embodiment import ARM_INDICES
        from handprior.poses.divergence import ranked

        values = self._pose_values()
        return [short_name(j) for j in ranked(values[a], values[b], ARM_INDICES)[:k]]

    def _probe_swap(self, picks: dict) -> None:
        swaps = self.out / "poses" / "swaps.json"
        self._step("swap_poses", ["poses", "swap", "--base", picks["biased_pose"], "--source", picks["source_pose"],
                                  "--k", 2, "--control", "--both-directions", "--poses", self.poses, "--out", swaps])
        self._step("eval_swap", [
            *self._eval_args(self.study_run, self._probe_end(self.sizes.probe_episodes), "left,right",
                             [picks["biased_pose"], picks["source_pose"]]),
            "--interventions", swaps, "--no-representations",
            *self._policy_args(POLICY_DIVERSIFIED_W, POLICY_DIVERSIFIED_H),
        ])

    def _probe_masks(self, picks: dict) -> None:
        self._step("eval_masks", [
            *self._eval_args(self.study_run, self._probe_end(self.sizes.probe_episodes), "left,right",
                             [picks["biased_pose"]]),
            "--mask", "none,left,right,both", *self._policy_args(POLICY_DIVERSIFIED_W),
        ])

    def _augment(self, picks: dict) -> None:
        weak = picks["weakest_pose"]
        augment_data = self._collect_augmentation(weak)
        self._step(*self._train_step(POLICY_AUGMENTED_H, [f"{self.data / 'diversified'}:H", f"{augment_data}:H"]))
        self._step("eval_augment", [
            *self._eval_args(self.study_run, self._probe_end(self.sizes.augment_eval_episodes), "left,center,right",
                             [weak]),
            "--no-representations", *self._policy_args(POLICY_DIVERSIFIED_H, POLICY_AUGMENTED_H),
        ])

    def _collect_augmentation(self, weak: str) -> Path:
        """Demonstrations at ±δ along PC1 around ``weak`` (PCA of the 14 arm joints: the augmentation moves the
        arm configuration, and the hands keep their values, since a start pose's open hand sits on its joint
        limits). When the expert cannot demonstrate from one of the poses, δ shrinks by
        :data:`AUGMENT_STEP_SCALES`; each failure is recorded once, so a resume does not retry it. Sets
        :attr:`augment_poses` to the pose file collected and returns the dataset."""
        delta = None
        for scale in AUGMENT_STEP_SCALES:
            tag = "" if scale == 1 else f"_{scale:g}delta"
            poses, data = self.out / "poses" / f"augment{tag}.json", self.data / f"augment{tag}"
            self._step(f"augment_poses{tag}", [
                "poses", "augment", "--around", weak, "--pc", 1, "--arms-only", "--poses", self.poses,
                "--dataset", self.data / "diversified", *([] if delta is None else ["--delta", delta * scale]),
                "--out", poses,
            ])
            failed = self.out / ".steps" / f"collect_augment{tag}.failed"
            if not failed.exists():
                try:
                    self._step(f"collect_augment{tag}", [
                        "collect", "--poses", poses, "--locations", "left,right",
                        "--episodes", self.sizes.augment_episodes, "--cameras", ALL_CAMERAS, "--seed", 6500,
                        "--image-size", self.sizes.image_size, "--workers", self.workers, "--out", data,
                    ])
                    self.augment_poses = poses
                    return data
                except DemoStepFailed as exc:
                    fileio.write_text(failed, f"{exc}\n")
            self.log(f"[skip] augmentation at {scale:g} δ around {weak}: the expert cannot demonstrate from "
                     f"every pose of {poses.name} ({failed.read_text().strip()})")
            delta = delta or json.loads(poses.read_text())["poses"][0]["provenance"]["delta"]
        raise DemoStepFailed(f"the expert cannot demonstrate from the augmentation poses around {weak} at any of "
                             f"{', '.join(f'{scale:g} δ' for scale in AUGMENT_STEP_SCALES)} (δ = {delta:.3f} rad)")

    def _pose_sensitivity(self, picks: dict) -> None:
        """Open-loop joint sensitivity of the W policy at the biased pose, validated by single-joint swaps (top-3
        and bottom-3 joints) closed loop; a PCA-plane sweep; distance to the training support against success."""
        out = self.out / "sensitivity"
        w = f"{POLICY_DIVERSIFIED_W}=builtin:{self.policies / POLICY_DIVERSIFIED_W}"
        biased, source = picks["biased_pose"], picks["source_pose"]
        swaps = out / "validation_swaps.json"
        self._step("sensitivity", ["sensitivity", "--policy", w, "--pose", biased, "--poses", self.poses,
                                   "--source", source, "--validation-swaps", swaps,
                                   "--out", out / SENSITIVITY_FILES["open_loop"]])
        self._step("eval_sensitivity_swaps", [
            *self._eval_args(self.study_run, self.sizes.probe_episodes, "left,right", [biased, source]),
            "--interventions", swaps, "--no-representations", *self._policy_args(POLICY_DIVERSIFIED_W),
        ])
        # The map scales with the probes: 3×3 at tiny sizes, 5×5 for --quick (3 probe episodes), 7×7 × 2 in full.
        side = 3 + 2 * min(2, self.sizes.probe_episodes // 3)
        grid, episodes = f"{side}x{side}", 1 + self.sizes.probe_episodes // 10
        self._step("sweep", ["sweep", "--policy", w, "--plane", "pc1,pc2", "--grid", grid, "--episodes", episodes,
                             "--dataset", self.data / "diversified", "--poses", self.poses,
                             "--image-size", self.sizes.image_size, "--workers", self.workers, "--out", out / "sweep"])
        self._step("risk", ["poses", "risk", self.poses, "--dataset", self.data / "diversified",
                            "--run", self.study_run, "--policy", POLICY_DIVERSIFIED_W, "--policy", POLICY_DIVERSIFIED_H,
                            "--held-out", out / "sweep" / "run", "--out", out / SENSITIVITY_FILES["risk"]])
    def _probe_end(self, confirmation: int) -> int:
        """``eval --episodes`` of a probe: the store resumes and adds only indices it lacks, so asking for
        ``eval_episodes + confirmation`` runs the confirmation indices eval_episodes.. on the chosen poses."""
        return self.sizes.eval_episodes + confirmation

    def _pca(self) -> None:
        self._step("pca", [
            "poses", "pca", self.poses, self.augment_poses, "--arms-only",
            "--dataset", self.data / "coupled", "--dataset", self.data / "diversified", "--dataset", self.data / "real",
            "--out", self.out / "pca.png",
        ])

    def _report(self, picks: dict) -> Path:
        ranges = probe_episode_ranges(self.sizes)
        reverse = self._swap_conditions(picks["source_pose"])
        poses_png, augment_png = self.out / "poses.png", self.out / "augment_poses.png"
        self._step("render_poses", ["poses", "render", self.poses, "--out", poses_png])
        self._step("render_augment", ["poses", "render", self.augment_poses, "--out", augment_png])
        study = {
            "title": "handprior demo" + (" (quick)" if self.quick else ""),
            "quick": self.quick,
            "pca_png": str(self.out / "pca.png"),
            "pca_json": str(self.out / "pca.json"),
            "poses_png": str(poses_png),
            "augment_png": str(augment_png),
            "swap_files": [str(p) for p in sorted((self.out / "poses").glob("paper_*.json"))],
            "main_episodes": ranges["main"],
            "diversification": {"before": [POLICY_COUPLED_H, POLICY_COUPLED_W],
                                "after": [POLICY_DIVERSIFIED_H, POLICY_DIVERSIFIED_W]},
            "wrist": {"before": [POLICY_DIVERSIFIED_H], "after": [POLICY_DIVERSIFIED_W]},
            "augmentation": {"pose": picks["weakest_pose"], "before": POLICY_DIVERSIFIED_H, "after": POLICY_AUGMENTED_H,
                             **ranges["augmentation"]},
            "swap": {"policy": POLICY_DIVERSIFIED_W, "base": picks["biased_pose"], "source": picks["source_pose"],
                     **self._swap_conditions(picks["biased_pose"]),
                     "reverse": reverse.get("intervention"), "reverse_control": reverse.get("control"),
                     **ranges["probes"]},
            "wrist_masks": ranges["probes"],
            "sensitivity": {name: str(self.out / "sensitivity" / file) for name, file in SENSITIVITY_FILES.items()},
            **({"composition": {"configurations": {name: name for name in self.configs}}} if self.configs else {}),
            "notes": [
                f"sizes: {json.dumps(asdict(self.sizes))}",
                "picks (read from the measurements): " + json.dumps(picks),
            ] + (["quick mode: small samples and briefly trained policies; most verdicts are inconclusive "
                  "(each finding gives the n it would need)"] if self.quick else []),
        }
        study_path = self._save_json("study.json", study)
        report = self.out / "report.html"
        runs = [self.study_run, *([self.composition_run] if self.configs else [])]
        # A report per set of configurations: adding configurations to a finished demo writes the report again.
        name = "report" + "".join(f"_{c}" for c in self.configs)
        self._step(name, ["report", *runs, "--study", study_path, "--out", report])
        return report

    # -- helpers ------------------------------------------------------------------------------------------

    def _pose_values(self) -> dict[str, np.ndarray]:
        return load_pose_set(self.poses).values_by_name()

    def _swap_conditions(self, base: str) -> dict:
        """The names of the swap intervention on ``base`` and of its control, from ``poses swap``'s output."""
        names = {}
        for pose in load_pose_set(self.out / "poses" / "swaps.json").values():
            if pose.provenance.get("method") == "swap" and pose.provenance.get("base") == base:
                names["control" if pose.provenance.get("control") else "intervention"] = pose.name
        return names

    def _save_json(self, name: str, doc: dict) -> Path:
        path = self.out / name
        fileio.write_json(path, doc)
        return path


def probe_episode_ranges(sizes: DemoSizes) -> dict:
    """Half-open episode-index ranges: ``main`` (the main evaluation, which chooses the probes' poses), and for
    the probes (swaps, wrist masks) and the augmentation their selection (= main) and confirmation ranges."""
    main = [0, sizes.eval_episodes]

    def confirmed(n: int) -> dict:
        return {"selection_episodes": main, "confirmation_episodes": [sizes.eval_episodes, sizes.eval_episodes + n]}

    return {"main": main, "probes": confirmed(sizes.probe_episodes),
            "augmentation": confirmed(sizes.augment_eval_episodes)}


EXPERT = "expert"
"""The scripted expert's name in the main run: the reference column of Fig. 2a (what is achievable per pose)."""
A_GROUP = (POLICY_COUPLED_H, POLICY_COUPLED_W, POLICY_DIVERSIFIED_H, POLICY_DIVERSIFIED_W)
"""The paper's A group: A1 (high camera) and A2 (high + wrist cameras), before and after pose diversification."""
W_POLICIES = (POLICY_COUPLED_W, POLICY_DIVERSIFIED_W)
AUGMENT_STEP_SCALES = (1.0, 0.5, 0.25)
"""Multiples of ``poses augment``'s default δ tried in turn when the expert cannot demonstrate from an augmentation
pose (e.g. PC1 + δ from teleop_default leaves the expert's reach): the poses stay on the component, nearer the
weak pose."""
PAPER_SWAPS = (
    # teleop_default ↔ right_sim: R3,R5 (intervention) with the control (the two least divergent right-arm
    # joints: R0,R6 for the shipped poses), both directions.
    ("r3_r5", "teleop_default", "right_sim", ["--joints", "R3,R5", "--control"], W_POLICIES, False),
    # The paper's third row, R3 alone: evaluated only if feasible as such; for the shipped poses either direction
    # puts the right hand into the table, `poses swap` extends it to R3,R5 (the row above), and Table III shows
    # the row with that reason (from the swap file).
    ("r3", "teleop_default", "right_sim", ["--joints", "R3"], W_POLICIES, True),
    # pose08 ↔ teleop_default: the four most divergent arm joints of both arms (None: computed from the poses),
    # extended if a direction is infeasible (the paper's were R3,R5,L0,L6), for every A-group policy.
    ("pose08", "pose08", "teleop_default", None, A_GROUP, False),
)
"""The paper's interventions: (step name, base pose, source pose, ``poses swap`` joint options, policies, exact:
evaluated only when ``poses swap`` did not have to extend the joints)."""


def _extended(swap_file: Path) -> bool:
    """Did ``poses swap`` add joints to make the swaps of ``swap_file`` feasible (its provenance says)?"""
    return any(pose.provenance.get("extended") for pose in load_pose_set(swap_file).values())


CONFIGURATION_LETTERS = {letter: tuple(c for c in TABLE2_CONFIGURATIONS if c[0].lower() == letter)
                         for letter in dict.fromkeys(c[0].lower() for c in TABLE2_CONFIGURATIONS)}
"""``demo --configs`` letters → the Table II configurations of that group (a: A1, A2; b: B1–B3; c: C1, C2; d; e)."""


def parse_configs(text: str) -> tuple[str, ...]:
    """``a,b,c,d,e`` (group letters, any subset and order), single IDs (``A1``, ``c1``) or ``all`` → the
    configurations in Table II order (``ValueError`` names what is neither a group nor an ID)."""
    tokens = [part.strip() for part in text.split(",") if part.strip()]
    if [t.lower() for t in tokens] == ["all"]:
        return TABLE2_CONFIGURATIONS
    ids = {c.lower(): c for c in TABLE2_CONFIGURATIONS}
    unknown = [t for t in tokens if t.lower() not in CONFIGURATION_LETTERS and t.lower() not in ids]
    if unknown or not tokens:
        raise InputError(f"--configs {text!r}: {', '.join(map(repr, unknown)) or 'nothing'} is not a configuration "
                         f"group or ID; give letters among {','.join(CONFIGURATION_LETTERS)}, IDs among "
                         f"{','.join(TABLE2_CONFIGURATIONS)} (comma-separated) or all")
    chosen = {c for t in tokens for c in CONFIGURATION_LETTERS.get(t.lower(), (ids.get(t.lower()),)) if c}
    return tuple(c for c in TABLE2_CONFIGURATIONS if c in chosen)


def table2_groups(root: Path) -> dict[str, list[str]]:
    """The ``train --groups`` file of the groups ``collect-groups`` wrote under ``root``: each group's dataset
    paths (``groups.json`` lists them as ``--dataset PATH:FORMAT``; a configuration decides the formats)."""
    from handprior.designs.groups import load_manifest

    manifest = load_manifest(root)
    return {group: [arg.rpartition(":")[0] for arg in row["dataset_args"]] for group, row in manifest["groups"].items()}


def choose_probes(metrics: dict, poses: dict[str, np.ndarray], labels) -> dict:
    """The probes' poses, by behaviour on the main run's ``labels`` (``sources.load_sources([run]).labels``),
    except the augmentation's, read from ``metrics`` (its ``handprior.metrics/1`` document).

    * ``biased_pose``: the W policy's pose whose wrong-hand rate has the largest lower 95 % bound
      (:func:`~handprior.report.preconditions.choose_bias_pose`), not the largest |H_prior| (joint activity).
    * ``source_pose``: the pose nearest to it in the 14 arm joints among those where the same hand's rate is at
      most half the biased pose's (the paper swapped teleop_default with the nearby, unbiased right_sim), else
      the nearest.
    * ``weakest_pose``: the pose with the lowest success of the diversified H policy (the paper's right_real
      for A1); ties go to the larger |H_prior|, then to the name.
    """
    from handprior.report.analyses import select
    from handprior.report.preconditions import bias_rate, choose_bias_pose

    try:
        biased, bias = choose_bias_pose(labels, POLICY_DIVERSIFIED_W)
    except ValueError as exc:
        raise DemoStepFailed(f"the main run cannot choose a probe pose: {exc}") from exc
    rates = {p: bias_rate(labels, select(labels, POLICY_DIVERSIFIED_W, p, "none"), bias.measure)
             for p in sorted(set(labels.pose.tolist())) if p != biased and p in poses}
    candidates = [p for p, r in rates.items() if r.n and r.rate <= bias.rate / 2] or list(rates)
    source = min(candidates, key=lambda p: float(np.linalg.norm(poses[p][:14] - poses[biased][:14])))
    h_cells = {c["pose"]: c for c in metrics["cells"] if c["condition"] == "none" and c["policy"] == POLICY_DIVERSIFIED_H}
    weakest = min(
        sorted(h_cells),
        key=lambda p: (h_cells[p]["success_rate"] if h_cells[p]["success_rate"] is not None else 1.0,
                       -abs(h_cells[p]["h_prior"] or 0.0)),
    )
    return {"biased_pose": biased, "bias_measure": bias.measure, "biased_rate": bias.text(), "source_pose": source,
            "source_rate": rates[source].text(), "weakest_pose": weakest,
            "weakest_success": h_cells[weakest]["success_rate"]}
