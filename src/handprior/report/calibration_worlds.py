"""The simulated truths the verdicts are calibrated in: null worlds that look like real policies, and the planted
world of the paper's effect sizes.

Episode model (:class:`World`): success ~ Bernoulli(p); the first hand is right with probability r (else left);
per-episode H = +m_R (right arm active) or −m_L (left arm active), plus N(0, noise), plus a shift, clipped to
[−1, 1]. The null worlds (:data:`NULL_WORLDS`), each with the ids whose effect it does contain (``effects``; every
other tested id is null there and must claim in at most 5 % of studies):

* ``mirror`` — r = ½, H = ±0.35 + N(0, 0.15), success ½: the symmetric world of the first calibration.
* ``asymmetric`` — every policy takes the apple-side hand 80 % of the time on both sides, H bimodal at −0.79
  (left arm active) / +0.77 (right arm active) with noise 0.03: the pooled σ of two real arms differ, so the modes'
  magnitudes do (issue 27). H_prior is −0.01: no bias a test at these sizes should claim. H_target > 0 (effect).
* ``h_shift`` — H shifted by +0.25 at teleop_default for every policy while the hand stays r = ½: an activity bias
  without a hand bias (issue 28). residual_bias and teleop_default_bias see a real H effect; no hand finding may.
* ``floor`` — the apple-side hand 98 % of the time (the wrong hand at the floor, as the demo's W policies at
  teleop_default): the swap and same-side mask findings are not testable, and must never read ``absent``. With
  nearly one mode per side, H is tight (noise 0.03), and the arms' asymmetry is a real H_prior of −0.01 that the
  test of the mean does see: residual_bias / teleop_default_bias claims there are true and say "much smaller than
  the paper's" (4 % of its 0.25).
* ``checkpoint`` — success ½, r = ½, with checkpoint random effects (:data:`CHECKPOINT_SPREAD`): each trained
  checkpoint (``<recipe>@seed<s>``) offsets its success by N(0, σ) overall and N(0, σ_pose) per pose, σ drawn per
  study from 4–6 points and σ_pose from 10–15, and its hand probability by a lean N(0, 0.05); the checkpoints of
  one recipe share its truth (none) and differ by their draws only. The per-checkpoint findings whose subject is
  one checkpoint's profile see those draws as the real effects they are — pose_dependence (its pose offsets),
  pose_policy_interaction (17 checkpoints' pose profiles differ, within a recipe too) and residual_bias (its lean
  is an H_prior) — and so do the composition findings but diagnostic_robustness (one checkpoint per
  configuration, a pose its unit). The recipe findings must not: with K ≥ 2 checkpoints a recipe their unit is the
  checkpoint, whose draw is the noise they test against. At K = 1 (:meth:`NullWorld.effects_at`) the augmentation
  compares one augmented_H checkpoint with one sham_H checkpoint and teleop_default_bias tests coupled_H's one
  checkpoint, which do differ (diversification and wrist_benefit still have diversified_H's two checkpoints).

The planted world carries checkpoint effects too (:data:`PLANTED_SPREAD`: 5 points overall, 10 per pose, lean
0.05), so its recipe findings' power is that of the paper's effects with a between-checkpoint SD of 5 points.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from handprior.report.evidence import MASK_CONDITION, PAPER_BIAS_POSE
from handprior.vocabulary import SEED_MARK

COUPLED, COUPLED_W, DIVERSE_H, DIVERSE_W = "coupled_H", "coupled_W", "diversified_H", "diversified_W"
AUGMENTED, SHAM = "augmented_H", "sham_H"
SIM_RECIPES = (COUPLED, COUPLED_W, DIVERSE_H, DIVERSE_W)
"""The recipes of the main evaluation (the demo's A group); augmented_H and sham_H run only at the augmented
pose."""


def recipe_of(policy: str) -> str:
    """The recipe whose truth a checkpoint ``policy`` shares."""
    return policy.partition(SEED_MARK)[0]
SIM_POSES = (*(f"pose{i:02d}" for i in range(1, 9)), PAPER_BIAS_POSE, "right_sim", "left_sim", "right_real",
             "left_real", "pose_mean", "diag_a", "diag_b", "diag_c")
"""17 poses, as in the paper's protocol."""
HAND_H, H_NOISE = 0.35, 0.15
ASYMMETRIC_MODES, ASYMMETRIC_NOISE = (0.79, 0.77), 0.03
"""|H| with the left / the right arm active in the asymmetric worlds (issue 27's measured 0.79 vs 0.77)."""
APPLE_SIDE_HAND, FLOOR_HAND = 0.80, 0.98
H_SHIFT = 0.25
CHECKPOINT_SD, CHECKPOINT_POSE_SD = 0.05, 0.12
"""The composition design's checkpoint effects (:func:`checkpoint_success`: one checkpoint per configuration)."""


@dataclass(frozen=True)
class CheckpointSpread:
    """Each checkpoint's random effects: success N(0, σ) overall plus N(0, σ_pose) per pose, σ and σ_pose drawn
    once per study uniformly from ``sd`` and ``pose_sd``; a lean N(0, ``lean_sd``) added to its hand probability."""

    sd: tuple[float, float]
    pose_sd: tuple[float, float]
    lean_sd: float


CHECKPOINT_SPREAD = CheckpointSpread((0.04, 0.06), (0.10, 0.15), 0.05)
PLANTED_SPREAD = CheckpointSpread((0.05, 0.05), (0.10, 0.10), 0.05)


@dataclass(frozen=True)
class World:
    """Success p and right-hand probability r per (recipe, pose, condition[, location]), shared by a recipe's
    checkpoints, plus each checkpoint's random effects; the H model."""

    success: dict
    right: dict
    h_modes: tuple[float, float] = (HAND_H, HAND_H)
    h_noise: float = H_NOISE
    h_shift: dict = field(default_factory=dict)
    """(recipe, pose) → added to every episode's H there."""
    spread: CheckpointSpread | None = None
    """The checkpoints' random effects this world draws (:meth:`with_checkpoints`); ``None``: none."""
    offsets: dict = field(default_factory=dict)
    """(checkpoint, pose) → its success offset (drawn)."""
    leans: dict = field(default_factory=dict)
    """checkpoint → its hand probability's lean (drawn)."""

    def p_success(self, policy: str, pose: str, condition: str) -> float:
        recipe = recipe_of(policy)
        p = self.success.get((recipe, pose, condition), self.success.get((recipe, pose, "none"), 0.5))
        offset = self.offsets.get((policy, pose), 0.0)
        return float(np.clip(p + offset, 0.02, 0.98)) if offset else p

    def p_right(self, policy: str, pose: str, condition: str, location: str) -> float:
        recipe = recipe_of(policy)
        r = self.right.get((recipe, pose, condition, location), self.right.get((recipe, pose, "none", location), 0.5))
        lean = self.leans.get(policy, 0.0)
        return float(np.clip(r + lean, 0.0, 1.0)) if lean else r

    def shift(self, policy: str, pose: str) -> float:
        return self.h_shift.get((recipe_of(policy), pose), 0.0)

    def with_checkpoints(self, checkpoints, rng: np.random.Generator) -> World:
        """This world with the random effects of ``checkpoints`` drawn (itself without a ``spread``)."""
        if self.spread is None:
            return self
        sd, pose_sd = rng.uniform(*self.spread.sd), rng.uniform(*self.spread.pose_sd)
        offsets, leans = {}, {}
        for checkpoint in checkpoints:
            for pose, offset in zip(SIM_POSES, rng.normal(0, sd) + rng.normal(0, pose_sd, len(SIM_POSES))):
                offsets[(checkpoint, pose)] = float(offset)
            leans[checkpoint] = float(rng.normal(0, self.spread.lean_sd))
        return dataclasses.replace(self, offsets=offsets, leans=leans)


def _apple_side(rate: float) -> dict:
    """Every policy at every pose takes the apple-side hand with probability ``rate`` (center: either)."""
    return {(policy, pose, "none", location): r for policy in (*SIM_RECIPES, AUGMENTED, SHAM) for pose in SIM_POSES
            for location, r in (("left", 1 - rate), ("right", rate))}


def _mirror(rng: np.random.Generator) -> World:
    return World({}, {})


def _asymmetric(rng: np.random.Generator) -> World:
    return World({}, _apple_side(APPLE_SIDE_HAND), ASYMMETRIC_MODES, ASYMMETRIC_NOISE)


def _h_shift(rng: np.random.Generator) -> World:
    return World({}, {}, h_shift={(recipe, PAPER_BIAS_POSE): H_SHIFT for recipe in SIM_RECIPES})


def _floor(rng: np.random.Generator) -> World:
    return World({}, _apple_side(FLOOR_HAND), ASYMMETRIC_MODES, ASYMMETRIC_NOISE)


def checkpoint_success(policies, rng: np.random.Generator) -> dict:
    """Success ½ plus each checkpoint's random effect: N(0, 0.05) overall and N(0, 0.12) per pose."""
    success = {}
    for policy in policies:
        overall = rng.normal(0, CHECKPOINT_SD)
        for pose in SIM_POSES:
            success[(policy, pose, "none")] = float(np.clip(0.5 + overall + rng.normal(0, CHECKPOINT_POSE_SD),
                                                            0.02, 0.98))
    return success


def _checkpoint(rng: np.random.Generator) -> World:
    return World({}, {}, spread=CHECKPOINT_SPREAD)


@dataclass(frozen=True)
class NullWorld:
    """A world without the paper's effects: how to draw its truth, and the ids whose effect it does contain."""

    draw: object
    effects: tuple[str, ...]
    description: str
    one_checkpoint_effects: tuple[str, ...] = ()
    """Ids whose effect the world contains only at K = 1 checkpoint per recipe (a recipe finding that then compares
    single checkpoints)."""

    def effects_at(self, checkpoints: int) -> tuple[str, ...]:
        """The ids with an effect in a design of ``checkpoints`` (K) checkpoints per recipe."""
        return self.effects + (self.one_checkpoint_effects if checkpoints == 1 else ())


NULL_WORLDS = {
    "mirror": NullWorld(_mirror, (), "r = ½, H = ±0.35 + N(0, 0.15), success ½"),
    "asymmetric": NullWorld(_asymmetric, ("target_responsiveness",),
                            "apple-side hand 80 % on both sides, bimodal H at −0.79 / +0.77 (noise 0.03)"),
    "h_shift": NullWorld(_h_shift, ("residual_bias", "teleop_default_bias"),
                         "H +0.25 at teleop_default, hand unchanged (r = ½)"),
    "floor": NullWorld(_floor, ("target_responsiveness", "residual_bias", "teleop_default_bias"),
                       "apple-side hand 98 %: the wrong hand at the floor, bimodal asymmetric H (its H_prior −0.01 "
                       "from the arms' asymmetry is real, and at noise 0.03 the mean's test sees it)"),
    "checkpoint": NullWorld(_checkpoint, ("pose_dependence", "pose_policy_interaction", "residual_bias",
                                          "auxiliary_natural_ratio", "sim_ratio_reweighting", "wrist_zero_fill"),
                            "success ½, no recipe effect; each checkpoint's random effects: success N(0, 4–6 points) "
                            "overall and N(0, 10–15 points) per pose, hand lean N(0, 0.05)",
                            ("augmentation", "teleop_default_bias")),
}
"""The null worlds of the calibration, by name."""


def planted_world(rng: np.random.Generator) -> World:
    """The paper's effects (Results): success spread over poses 38–88 % for the H policy (mean 63 %, A1's 63.3 %
    after diversification) and 30 % at right_real (A1), +15.3 points with wrist cameras (61.5 → 76.8 %) and 60 % for
    W at teleop_default (A2), 5.8 % before diversification (coupled_W as coupled_H: the paper gives no A2 number
    before diversification); H_prior at teleop_default +0.25 for diversified_W (A2), +0.12 for the others (A1);
    H_target 0.13 elsewhere. Every checkpoint adds :data:`PLANTED_SPREAD`'s random effects."""
    success, right = {}, {}
    spread = np.linspace(0.38, 0.88, len(SIM_POSES))[rng.permutation(len(SIM_POSES))]
    lean = 0.13 / HAND_H / 2
    for i, pose in enumerate(SIM_POSES):
        success[(COUPLED, pose, "none")] = success[(COUPLED_W, pose, "none")] = 0.058
        success[(DIVERSE_H, pose, "none")] = spread[i]
        success[(DIVERSE_W, pose, "none")] = min(spread[i] + 0.153, 0.98)
        for policy in SIM_RECIPES:
            right[(policy, pose, "none", "left")], right[(policy, pose, "none", "right")] = 0.5 - lean, 0.5 + lean
    for policy, prior in ((DIVERSE_W, 0.25), (DIVERSE_H, 0.12), (COUPLED, 0.12), (COUPLED_W, 0.12)):
        for location in ("left", "center", "right"):
            right[(policy, PAPER_BIAS_POSE, "none", location)] = (prior / HAND_H + 1) / 2
    success[(DIVERSE_W, PAPER_BIAS_POSE, "none")] = 0.60
    success[(DIVERSE_H, "right_real", "none")] = 0.30
    return World(success, right, spread=PLANTED_SPREAD)


def probe_effects(truth: World, biased: str, bias_hand: str, source: str, weak: str) -> World:
    """The planted effects of the probes, at the poses the study picked and on the bias hand it measured there
    (``bias_hand`` on targets of the other side): the swap suppresses that hand at the biased pose (→ 0, paper
    7/8 → 0/4) and its control does nothing; the reverse swap induces it at the source (→ 1, paper 0/12 → 7/7);
    both wrists masked: −40 points of success (60 → 20 %); the wrist on the bias side masked: −57 points of that
    hand's rate (97.1 → 40.5 %); at the weak pose, the sham retrain succeeds as diversified_H and augmented_H
    45 points more (the paper's 30 → 75 %)."""
    success, right = dict(truth.success), dict(truth.right)
    side = "left" if bias_hand == "right" else "right"

    def bias_rate(pose: str, condition: str, rate: float) -> None:
        right[(DIVERSE_W, pose, condition, side)] = rate if bias_hand == "right" else 1 - rate

    base = truth.p_right(DIVERSE_W, biased, "none", side)
    base = base if bias_hand == "right" else 1 - base
    success[(DIVERSE_W, biased, MASK_CONDITION["both"])] = max(truth.p_success(DIVERSE_W, biased, "none") - 0.40, 0.0)
    bias_rate(biased, MASK_CONDITION[bias_hand], max(base - 0.566, 0.0))
    bias_rate(biased, f"{biased}+swap", 0.0)
    bias_rate(source, f"{source}+swap", 1.0)
    sham = truth.success.get((DIVERSE_H, weak, "none"), 0.5)
    success[(SHAM, weak, "none")], success[(AUGMENTED, weak, "none")] = sham, min(sham + 0.45, 0.98)
    return dataclasses.replace(truth, success=success, right=right)
