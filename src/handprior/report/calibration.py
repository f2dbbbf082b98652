"""Calibration of the verdicts by simulation: null and planted studies through the report's own findings code.

A simulated study has the demo's design (:data:`SIM_POLICIES` on :data:`SIM_POSES` × apple left/center/right,
then probes at poses chosen from those main episodes and tested on fresh confirmation episodes) and produces the
per-episode arrays the report reads — :class:`~handprior.metrics.cells.EpisodeLabels`, HandPriorScore H and a
:class:`~handprior.report.study.Study` — which :func:`~handprior.report.findings.study_findings` judges exactly as
in ``handprior report``. Only the figures are skipped.

Episode model: success ~ Bernoulli(p); the first hand is right with probability r (else left); H = ±a + N(0, b)
by that hand, clipped to [−1, 1] (a = :data:`HAND_H`, b = :data:`H_NOISE`: a per-episode sd of ≈ 0.38 at r = ½).
``null``: p = ½ and r = ½ in every cell and condition. ``planted``: the paper's effect sizes (:func:`world`).
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import asdict, dataclass

import numpy as np

from handprior.metrics.cells import EpisodeLabels
from handprior.report.evidence import MASK_CONDITION, PAPER_BIAS_POSE
from handprior.report.findings import study_findings
from handprior.report.study import (
    Augmentation,
    Diversification,
    Study,
    Swap,
    WristMasks,
)
from handprior.report.verdicts import CLAIMS, CONTRADICTED, SUPPORTED, TESTED
from handprior.vocabulary import WRIST_MASK_CONDITIONS

COUPLED, DIVERSE_H, DIVERSE_W, AUGMENTED = "coupled_H", "diversified_H", "diversified_W", "augmented_H"
SIM_POLICIES = (COUPLED, DIVERSE_H, DIVERSE_W)
"""The policies of the main evaluation (the demo's); ``augmented_H`` runs only at the augmented pose."""
SIM_POSES = (*(f"pose{i:02d}" for i in range(1, 9)), PAPER_BIAS_POSE, "right_sim", "left_sim", "right_real",
             "left_real", "pose_mean", "diag_a", "diag_b", "diag_c")
"""17 poses, as in the paper's protocol."""
HAND_H, H_NOISE = 0.35, 0.15


@dataclass(frozen=True)
class SimulationSizes:
    """Episodes per pose × apple location: ``main`` (left/center/right, every policy and pose; also the selection
    episodes of the probes), ``probe`` (confirmation, left/right, swaps and wrist masks), ``augment``
    (confirmation, left/center/right, at the augmented pose)."""

    main: int
    probe: int
    augment: int


@dataclass(frozen=True)
class World:
    """Success p and right-hand probability r per (policy, pose, condition[, location])."""

    success: dict
    right: dict

    def p_success(self, policy: str, pose: str, condition: str) -> float:
        return self.success.get((policy, pose, condition), self.success.get((policy, pose, "none"), 0.5))

    def p_right(self, policy: str, pose: str, condition: str, location: str) -> float:
        key = (policy, pose, condition, location)
        return self.right.get(key, self.right.get((policy, pose, "none", location), 0.5))


def world(planted: bool, rng: np.random.Generator) -> World:
    """The simulated truth of the main evaluation. Planted (paper, Results): success spread over poses 38–88 % for
    the H policy (mean 63 %, A1's 63.3 % after diversification) and 30 % at right_real (A1), +15 points with wrist
    cameras (61.5 → 76.8 %) and 60 % for W at teleop_default (A2), 5.8 % before diversification; H_prior at
    teleop_default +0.25 for the W policy (A2), +0.12 for the others (A1); H_target 0.13 elsewhere; W's
    right-hand rate on left targets 0 at right_sim (0/12)."""
    success, right = {}, {}
    if not planted:
        return World(success, right)
    spread = np.linspace(0.38, 0.88, len(SIM_POSES))[rng.permutation(len(SIM_POSES))]
    lean = 0.13 / HAND_H / 2
    for i, pose in enumerate(SIM_POSES):
        success[(COUPLED, pose, "none")] = 0.058
        success[(DIVERSE_H, pose, "none")] = spread[i]
        success[(DIVERSE_W, pose, "none")] = min(spread[i] + 0.15, 0.98)
        for policy in SIM_POLICIES:
            right[(policy, pose, "none", "left")], right[(policy, pose, "none", "right")] = 0.5 - lean, 0.5 + lean
    for policy, prior in ((DIVERSE_W, 0.25), (DIVERSE_H, 0.12), (COUPLED, 0.12)):
        for location in ("left", "center", "right"):
            right[(policy, PAPER_BIAS_POSE, "none", location)] = (prior / HAND_H + 1) / 2
    success[(DIVERSE_W, PAPER_BIAS_POSE, "none")] = 0.60
    success[(DIVERSE_H, "right_real", "none")] = 0.30
    return World(success, right)


def probe_effects(truth: World, biased: str, bias_hand: str, source: str, weak: str) -> World:
    """The planted effects of the probes, at the poses the study picked and on the bias hand it measured there
    (``bias_hand`` on targets of the other side): the swap suppresses that hand at the biased pose (→ 0, paper
    7/8 → 0/4) and its control does nothing; the reverse swap induces it at the source (→ 1, paper 0/12 → 7/7);
    both wrists masked: −40 points of success (60 → 20 %); the wrist on the bias side masked: −57 points of that
    hand's rate (97.1 → 40.5 %); augmentation: 75 % at the weak pose."""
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
    success[(AUGMENTED, weak, "none")] = 0.75
    return World(success, right)


class _Episodes:
    """Episodes accumulated as columns (one entry per committed episode key)."""

    def __init__(self) -> None:
        self.keys: dict[tuple, None] = {}

    def add(self, policy: str, pose: str, condition: str, locations, indices: range) -> None:
        for location in locations:
            for k in indices:
                self.keys[(policy, pose, condition, location, k)] = None

    def draw(self, truth: World, rng: np.random.Generator) -> tuple[EpisodeLabels, np.ndarray]:
        keys = list(self.keys)
        policy, pose, condition, location, index = (np.array(c) for c in zip(*keys))
        p = np.array([truth.p_success(k[0], k[1], k[2]) for k in keys])
        r = np.array([truth.p_right(k[0], k[1], k[2], k[3]) for k in keys])
        success = (rng.random(len(keys)) < p).astype(np.float64)
        is_right = rng.random(len(keys)) < r
        h = np.clip(np.where(is_right, HAND_H, -HAND_H) + rng.normal(0, H_NOISE, len(keys)), -1, 1)
        hand = np.where(is_right, "right", "left")
        crossed = ((hand == "right") & (location == "left")) | ((hand == "left") & (location == "right"))
        labels = EpisodeLabels(policy=policy, pose=pose, condition=condition, apple_location=location,
                               episode_index=index, full_observation=~np.isin(condition, WRIST_MASK_CONDITIONS),
                               ok=np.ones(len(keys), dtype=bool), success=success, hand=hand,
                               wrong_hand=crossed.astype(np.float64), bimanual_indecision=np.zeros(len(keys)))
        return labels, h


def simulate_study(sizes: SimulationSizes, planted: bool, rng: np.random.Generator) -> tuple[EpisodeLabels, np.ndarray,
                                                                                            Study]:
    """One study: the main evaluation, the picks made on it, and the probes on fresh episode indices."""
    lateral, every = ("left", "right"), ("left", "center", "right")
    main = range(sizes.main)
    # The picks are made on the main episodes before any probe runs; the planted probe effects act at the picked
    # poses (where the study intervenes), so the probes are drawn after the picks.
    selection = _Episodes()
    for policy in SIM_POLICIES:
        for pose in SIM_POSES:
            selection.add(policy, pose, "none", every, main)
    truth = world(planted, rng)
    labels, h = selection.draw(truth, rng)
    biased, bias_hand, weak = _picks(labels, h)
    source = "right_sim" if biased != "right_sim" else "left_sim"
    if planted:
        truth = probe_effects(truth, biased, bias_hand, source, weak)
    probes = _Episodes()
    confirm, augment = range(sizes.main, sizes.main + sizes.probe), range(sizes.main, sizes.main + sizes.augment)
    for condition in ("none", f"{biased}+swap", f"{biased}+control", *WRIST_MASK_CONDITIONS):
        probes.add(DIVERSE_W, biased, condition, lateral, confirm)
    for condition in ("none", f"{source}+swap", f"{source}+control"):
        probes.add(DIVERSE_W, source, condition, lateral, confirm)
    probes.add(DIVERSE_H, weak, "none", every, augment)
    probes.add(AUGMENTED, weak, "none", every, range(sizes.main + sizes.augment))
    probe_labels, probe_h = probes.draw(truth, rng)
    study = Study(
        main_episodes=(0, sizes.main),
        diversification=Diversification(before=(COUPLED,), after=(DIVERSE_H,)),
        wrist=Diversification(before=(DIVERSE_H,), after=(DIVERSE_W,)),
        augmentation=Augmentation(weak, DIVERSE_H, AUGMENTED, (0, sizes.main), (augment.start, augment.stop)),
        swap=Swap(intervention=f"{biased}+swap", control=f"{biased}+control", policy=DIVERSE_W, base=biased,
                  source=source, reverse=f"{source}+swap", reverse_control=f"{source}+control",
                  selection_episodes=(0, sizes.main), confirmation_episodes=(confirm.start, confirm.stop)),
        wrist_masks=WristMasks((0, sizes.main), (confirm.start, confirm.stop)),
    )
    return EpisodeLabels.concatenate([labels, probe_labels]), np.concatenate([h, probe_h]), study


def _picks(labels: EpisodeLabels, h: np.ndarray) -> tuple[str, str, str]:
    """The demo's picks on the main episodes: the W policy's largest |H_prior| and the hand it leans to, the H
    policy's lowest success."""
    prior, success = {}, {}
    for pose in SIM_POSES:
        w = (labels.policy == DIVERSE_W) & (labels.pose == pose)
        prior[pose] = (np.mean(h[w & (labels.apple_location == "left")]) +
                       np.mean(h[w & (labels.apple_location == "right")])) / 2
        success[pose] = float(np.mean(labels.success[(labels.policy == DIVERSE_H) & (labels.pose == pose)]))
    biased = max(SIM_POSES, key=lambda pose: abs(prior[pose]))
    return biased, "left" if prior[biased] < 0 else "right", min(SIM_POSES, key=success.get)


PLANTED_SUBJECTS = {
    "pose_dependence": (DIVERSE_H, DIVERSE_W),
    "residual_bias": (DIVERSE_H, DIVERSE_W, COUPLED),
    "teleop_default_bias": (DIVERSE_W,),
    "target_responsiveness": SIM_POLICIES,
}
"""Where an id has several instances, the ones with a planted effect (``teleop_default_bias``: the W policy's
+0.25, the paper's A2; the H policies' +0.12 is listed apart in ``by_subject``)."""


def calibrate(sizes: SimulationSizes, null_studies: int, planted_studies: int, seed: int = 0,
              simulate=simulate_study, findings=study_findings, ids: tuple[str, ...] = TESTED) -> dict:
    """Per finding id of ``ids``: the share of null studies in which some instance is supported / contradicted /
    either, and the share of planted instances supported; ``by_subject`` breaks the planted rates down by policy.
    ``simulate(sizes, planted, rng)`` draws a study's (labels, H, study) and ``findings(labels, H, study,
    with_mde=False)`` judges it (the demo's design and the report's findings unless given)."""
    rng = np.random.default_rng(seed)
    null = defaultdict(lambda: {SUPPORTED: 0, CONTRADICTED: 0, "claim": 0})
    for _ in range(null_studies):
        verdicts = defaultdict(set)
        for f in findings(*simulate(sizes, False, rng), with_mde=False):
            verdicts[f.id].add(f.verdict)
        for finding_id, seen in verdicts.items():
            null[finding_id][SUPPORTED] += SUPPORTED in seen
            null[finding_id][CONTRADICTED] += CONTRADICTED in seen
            null[finding_id]["claim"] += bool(seen & set(CLAIMS))
    planted = defaultdict(lambda: [0, 0])
    by_subject = defaultdict(lambda: [0, 0])
    for _ in range(planted_studies):
        for f in findings(*simulate(sizes, True, rng), with_mde=False):
            if f.id not in ids:
                continue
            policy = f.subject.split(" ")[0]
            by_subject[f"{f.id}: {policy}"][0] += f.verdict == SUPPORTED
            by_subject[f"{f.id}: {policy}"][1] += 1
            if policy in PLANTED_SUBJECTS.get(f.id, (policy,)):
                planted[f.id][0] += f.verdict == SUPPORTED
                planted[f.id][1] += 1
    rates = {}
    for finding_id in ids:
        n = null.get(finding_id)
        p = planted.get(finding_id)
        rates[finding_id] = {
            "null_supported": n[SUPPORTED] / null_studies if n else None,
            "null_contradicted": n[CONTRADICTED] / null_studies if n else None,
            "null_claim": n["claim"] / null_studies if n else None,
            "planted_supported": p[0] / p[1] if p and p[1] else None,
        }
    return {"sizes": asdict(sizes), "null_studies": null_studies, "planted_studies": planted_studies, "seed": seed,
            "model": {"hand_h": HAND_H, "h_noise": H_NOISE, "per_episode_h_sd_at_half": math.hypot(HAND_H, H_NOISE)},
            "rates": rates, "by_subject": {k: v[0] / v[1] for k, v in sorted(by_subject.items()) if v[1]}}
