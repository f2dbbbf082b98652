"""The probes: the paper's joint swaps (Tables III and IV), the data-driven swap and the wrist masks at the pose
the W policy is most biased at, and the pose sensitivity there. They are *checkpoint* findings (one trained
policy's response), so they run on each recipe's seed-0 checkpoint, and :func:`choose_probes` chooses their poses
on the main run's seed-0 checkpoints."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from handprior import fileio
from handprior.demo.base import DemoBase
from handprior.demo.design import (
    A_GROUP,
    POLICY_DIVERSIFIED_H,
    POLICY_DIVERSIFIED_W,
    SENSITIVITY_FILES,
    W_POLICIES,
)
from handprior.demo_steps import DemoStepFailed
from handprior.poses.posefile import load_pose_set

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
evaluated only when ``poses swap`` did not have to extend the joints); each runs on its recipes' seed-0
checkpoints."""


def _extended(swap_file: Path) -> bool:
    """Did ``poses swap`` add joints to make the swaps of ``swap_file`` feasible (its provenance says)?"""
    return any(pose.provenance.get("extended") for pose in load_pose_set(swap_file).values())


class ProbeSteps(DemoBase):
    """The probe steps of :class:`~handprior.demo.pipeline.Demo`, each on the seed-0 checkpoint of its recipes."""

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
                "--interventions", swaps, "--no-representations", *self._policy_args(*map(self._first, policies)),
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
            *self._policy_args(self._first(POLICY_DIVERSIFIED_W), self._first(POLICY_DIVERSIFIED_H)),
        ])

    def _probe_masks(self, picks: dict) -> None:
        self._step("eval_masks", [
            *self._eval_args(self.study_run, self._probe_end(self.sizes.probe_episodes), "left,right",
                             [picks["biased_pose"]]),
            "--mask", "none,left,right,both", *self._policy_args(self._first(POLICY_DIVERSIFIED_W)),
        ])


    def _pose_sensitivity(self, picks: dict) -> None:
        """Open-loop joint sensitivity of the W policy at the biased pose, validated by single-joint swaps (top-3
        and bottom-3 joints) closed loop; a PCA-plane sweep; distance to the training support against success."""
        out = self.out / "sensitivity"
        w_checkpoint, h_checkpoint = self._first(POLICY_DIVERSIFIED_W), self._first(POLICY_DIVERSIFIED_H)
        w = self._policy_args(w_checkpoint)[1]
        biased, source = picks["biased_pose"], picks["source_pose"]
        swaps = out / "validation_swaps.json"
        self._step("sensitivity", ["sensitivity", "--policy", w, "--pose", biased, "--poses", self.poses,
                                   "--source", source, "--validation-swaps", swaps,
                                   "--out", out / SENSITIVITY_FILES["open_loop"]])
        self._step("eval_sensitivity_swaps", [
            *self._eval_args(self.study_run, self.sizes.probe_episodes, "left,right", [biased, source]),
            "--interventions", swaps, "--no-representations", *self._policy_args(w_checkpoint),
        ])
        # The map scales with the probes: 3×3 at tiny sizes, 5×5 for --quick (3 probe episodes), 7×7 × 2 in full.
        side = 3 + 2 * min(2, self.sizes.probe_episodes // 3)
        grid, episodes = f"{side}x{side}", 1 + self.sizes.probe_episodes // 10
        self._step("sweep", ["sweep", "--policy", w, "--plane", "pc1,pc2", "--grid", grid, "--episodes", episodes,
                             "--dataset", self.data / "diversified", "--poses", self.poses,
                             "--image-size", self.sizes.image_size, "--workers", self.workers, "--out", out / "sweep"])
        self._step("risk", ["poses", "risk", self.poses, "--dataset", self.data / "diversified",
                            "--run", self.study_run, "--policy", w_checkpoint, "--policy", h_checkpoint,
                            "--held-out", out / "sweep" / "run", "--out", out / SENSITIVITY_FILES["risk"]])


def choose_probes(metrics: dict, poses: dict[str, np.ndarray], labels, w_policy: str, h_policy: str) -> dict:
    """The probes' poses, by behaviour on the main run's ``labels`` (``sources.load_sources([run]).labels``),
    except the augmentation's, read from ``metrics`` (its ``handprior.metrics/1`` document). They are chosen on
    one checkpoint of each recipe (the demo passes the seed-0 checkpoints, ``w_policy`` = ``diversified_W@seed0``
    and ``h_policy`` = ``diversified_H@seed0`` when the recipes are replicated): the probes that test them run on
    those checkpoints, and the augmentation is compared on diversified_H checkpoints trained apart from ``h_policy``.

    * ``biased_pose``: ``w_policy``'s pose whose wrong-hand rate has the largest lower 95 % bound
      (:func:`~handprior.report.preconditions.choose_bias_pose`), not the largest |H_prior| (joint activity).
    * ``source_pose``: the pose nearest to it in the 14 arm joints among those where the same hand's rate is at
      most half the biased pose's (the paper swapped teleop_default with the nearby, unbiased right_sim), else
      the nearest.
    * ``weakest_pose``: the pose with the lowest success of ``h_policy`` (the paper's right_real
      for A1); ties go to the larger |H_prior|, then to the name.
    * ``sham_pose``: the pose farthest from the weakest in the 14 arm joints, around which the augmentation's
      sham adds as many demonstrations (what adding episodes does when they are not at the weak pose).
    """
    from handprior.report.analyses import select
    from handprior.report.preconditions import bias_rate, choose_bias_pose

    try:
        biased, bias = choose_bias_pose(labels, w_policy)
    except ValueError as exc:
        raise DemoStepFailed(f"the main run cannot choose a probe pose: {exc}") from exc
    rates = {p: bias_rate(labels, select(labels, w_policy, p, "none"), bias.measure)
             for p in sorted(set(labels.pose.tolist())) if p != biased and p in poses}
    candidates = [p for p, r in rates.items() if r.n and r.rate <= bias.rate / 2] or list(rates)
    source = min(candidates, key=lambda p: float(np.linalg.norm(poses[p][:14] - poses[biased][:14])))
    h_cells = {c["pose"]: c for c in metrics["cells"] if c["condition"] == "none" and c["policy"] == h_policy}
    weakest = min(
        sorted(h_cells),
        key=lambda p: (h_cells[p]["success_rate"] if h_cells[p]["success_rate"] is not None else 1.0,
                       -abs(h_cells[p]["h_prior"] or 0.0)),
    )
    far = [p for p in sorted(h_cells) if p != weakest and p in poses] or [weakest]
    sham = max(far, key=lambda p: float(np.linalg.norm(poses[p][:14] - poses[weakest][:14])))
    return {"biased_pose": biased, "bias_measure": bias.measure, "biased_rate": bias.text(), "source_pose": source,
            "source_rate": rates[source].text(), "weakest_pose": weakest,
            "weakest_success": h_cells[weakest]["success_rate"], "sham_pose": sham}
