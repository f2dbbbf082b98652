"""Calibration of the verdicts by simulation: null and planted studies through the report's own findings code.

A simulated study has the demo's design (:data:`SIM_POLICIES` on :data:`SIM_POSES` × apple left/center/right,
then probes at poses chosen from those main episodes and tested on fresh confirmation episodes) and produces the
per-episode arrays the report reads — :class:`~handprior.metrics.cells.EpisodeLabels`, HandPriorScore H and a
:class:`~handprior.report.study.Study` — which :func:`~handprior.report.findings.study_findings` judges exactly as
in ``handprior report``. Only the figures are skipped.

The truths are :mod:`handprior.report.calibration_worlds`'s: five null worlds that look like real policies
(side-asymmetric bimodal H, an H shift without a hand shift, the wrong hand at the floor, checkpoint random
effects) and the planted world of the paper's effect sizes. Per world and id the calibration counts the studies in
which some instance claims an effect, and checks that every tested finding's 95 % interval agrees with its p
(0 outside it exactly when p < 0.05) and that no claim's interval holds 0.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import asdict, dataclass

import numpy as np

from handprior.metrics.cells import EpisodeLabels
from handprior.report.calibration_worlds import (
    AUGMENTED,
    COUPLED,
    DIVERSE_H,
    DIVERSE_W,
    NULL_WORLDS,
    SIM_POLICIES,
    SIM_POSES,
    World,
    planted_world,
    probe_effects,
)
from handprior.report.findings import study_findings
from handprior.report.preconditions import choose_bias_pose
from handprior.report.analyses import MEASURES
from handprior.report.study import (
    Augmentation,
    Diversification,
    Study,
    Swap,
    WristMasks,
)
from handprior.report.verdicts import ABSENT, ALPHA, CLAIMS, NOT_TESTABLE, SUPPORTED, TESTED
from handprior.vocabulary import WRIST_MASK_CONDITIONS

PLANTED = "planted"
"""The world of the paper's effects (:func:`~handprior.report.calibration_worlds.planted_world`)."""


@dataclass(frozen=True)
class SimulationSizes:
    """Episodes per pose × apple location: ``main`` (left/center/right, every policy and pose; also the selection
    episodes of the probes), ``probe`` (confirmation, left/right, swaps and wrist masks), ``augment``
    (confirmation, left/center/right, at the augmented pose); ``checkpoints``, K, the training seeds of each recipe
    in the recipe design (:mod:`handprior.report.recipe_calibration`; the others simulate one checkpoint each).
    Episode counts are per checkpoint."""

    main: int
    probe: int
    augment: int
    checkpoints: int = 1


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
        shift = np.array([truth.h_shift.get((k[0], k[1]), 0.0) for k in keys])
        active = np.where(is_right, truth.h_modes[1], -truth.h_modes[0])
        h = np.clip(active + shift + rng.normal(0, truth.h_noise, len(keys)), -1, 1)
        hand = np.where(is_right, "right", "left")
        crossed = ((hand == "right") & (location == "left")) | ((hand == "left") & (location == "right"))
        labels = EpisodeLabels(policy=policy, pose=pose, condition=condition, apple_location=location,
                               episode_index=index, full_observation=~np.isin(condition, WRIST_MASK_CONDITIONS),
                               ok=np.ones(len(keys), dtype=bool), success=success, hand=hand,
                               wrong_hand=crossed.astype(np.float64), bimanual_indecision=np.zeros(len(keys)))
        return labels, h


def draw_world(name: str, rng: np.random.Generator) -> World:
    """The truth of one study in world ``name`` (:data:`PLANTED` or a key of ``NULL_WORLDS``)."""
    return planted_world(rng) if name == PLANTED else NULL_WORLDS[name].draw(rng)


def simulate_study(sizes: SimulationSizes, world: str, rng: np.random.Generator) -> tuple[EpisodeLabels, np.ndarray,
                                                                                          Study]:
    """One study in ``world``: the main evaluation, the picks made on it, the probes on fresh episode indices."""
    lateral, every = ("left", "right"), ("left", "center", "right")
    main = range(sizes.main)
    # The picks are made on the main episodes before any probe runs; the planted probe effects act at the picked
    # poses (where the study intervenes), so the probes are drawn after the picks.
    selection = _Episodes()
    for policy in SIM_POLICIES:
        for pose in SIM_POSES:
            selection.add(policy, pose, "none", every, main)
    truth = draw_world(world, rng)
    labels, h = selection.draw(truth, rng)
    biased, bias_hand, weak = _picks(labels)
    source = "right_sim" if biased != "right_sim" else "left_sim"
    if world == PLANTED:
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


def _picks(labels: EpisodeLabels) -> tuple[str, str, str]:
    """The demo's picks on the main episodes: the W policy's pose and hand of the strongest wrong-hand use (by
    behaviour: :func:`~handprior.report.preconditions.choose_bias_pose`), the H policy's lowest success."""
    biased, rate = choose_bias_pose(labels, DIVERSE_W)
    success = {pose: float(np.mean(labels.success[(labels.policy == DIVERSE_H) & (labels.pose == pose)]))
               for pose in SIM_POSES}
    return biased, MEASURES[rate.measure][0], min(SIM_POSES, key=success.get)


PLANTED_SUBJECTS = {
    "pose_dependence": (DIVERSE_H, DIVERSE_W),
    "residual_bias": (DIVERSE_H, DIVERSE_W, COUPLED),
    "teleop_default_bias": (DIVERSE_W,),
    "target_responsiveness": SIM_POLICIES,
}
"""Where an id has several instances, the ones with a planted effect (``teleop_default_bias``: the W policy's
+0.25, the paper's A2; the H policies' +0.12 is listed apart in ``by_subject``)."""


@dataclass
class _Tally:
    """Counts over the studies of one world."""

    studies: int = 0
    claim: dict = None
    supported: dict = None
    not_testable: dict = None
    absent: dict = None
    disagreements: dict = None
    seen: set = None

    def __post_init__(self):
        self.seen = set()
        self.claim, self.supported = defaultdict(int), defaultdict(lambda: [0, 0])
        self.not_testable, self.absent, self.disagreements = defaultdict(int), defaultdict(int), defaultdict(int)


def _disagrees(f) -> bool:
    """A tested finding whose 95 % interval and p disagree (0 outside the interval exactly when p < α), or a
    claim whose interval holds 0."""
    if f.ci95 is None or f.p_value is None or None in f.ci95:
        return False
    holds = f.ci95[0] <= 0 <= f.ci95[1]
    return holds == (f.p_value < ALPHA) or (f.verdict in CLAIMS and holds)


def calibrate(sizes: SimulationSizes, null_studies: int, planted_studies: int, seed: int = 0,
              simulate=simulate_study, findings=study_findings, ids: tuple[str, ...] = TESTED,
              worlds: tuple[str, ...] = tuple(NULL_WORLDS), world_info: dict = NULL_WORLDS) -> dict:
    """Per world of ``worlds`` (``null_studies`` each) and id of ``ids``: the share of studies in which some
    instance claims an effect (``claim``; the ids in the world's ``effects`` do have one), is not testable, is
    absent, and the number of findings whose interval disagrees with its p; per id the share of planted instances supported
    (``planted``; ``by_subject`` by policy). ``simulate(sizes, world, rng)`` draws a study's (labels, H, study)
    and ``findings(labels, H, study, with_mde=False)`` judges it; ``world_info``: each world's description and
    effects (:class:`~handprior.report.calibration_worlds.NullWorld`)."""
    rng = np.random.default_rng(seed)
    tallies = {}
    for world in (*worlds, PLANTED):
        tally = tallies[world] = _Tally()
        for _ in range(planted_studies if world == PLANTED else null_studies):
            tally.studies += 1
            judged = [f for f in findings(*simulate(sizes, world, rng), with_mde=False) if f.id in ids]
            tally.seen |= {f.id for f in judged}
            for finding_id in {f.id for f in judged if f.verdict in CLAIMS}:
                tally.claim[finding_id] += 1
            for finding_id in {f.id for f in judged if f.verdict == NOT_TESTABLE}:
                tally.not_testable[finding_id] += 1
            for finding_id in {f.id for f in judged if f.verdict == ABSENT}:
                tally.absent[finding_id] += 1
            for f in judged:
                tally.disagreements[f.id] += _disagrees(f)
                policy = f.subject.split(" ")[0]
                if world == PLANTED:
                    for key in (f"{f.id}: {policy}", f.id):
                        if key == f.id and policy not in PLANTED_SUBJECTS.get(f.id, (policy,)):
                            continue
                        tally.supported[key][0] += f.verdict == SUPPORTED
                        tally.supported[key][1] += 1

    def share(tally: _Tally, counts: dict) -> dict:
        """Per id, the share of the world's studies; None for an id the design never produced there."""
        return {i: counts.get(i, 0) / tally.studies if tally.studies and i in tally.seen else None for i in ids}

    planted = tallies[PLANTED]
    return {
        "sizes": asdict(sizes), "null_studies": null_studies, "planted_studies": planted_studies, "seed": seed,
        "worlds": {w: {"description": world_info[w].description if w in world_info else "",
                       "effects": list(world_info[w].effects) if w in world_info else [],
                       "claim": share(tallies[w], tallies[w].claim),
                       "not_testable": share(tallies[w], tallies[w].not_testable),
                       "absent": share(tallies[w], tallies[w].absent),
                       "disagreements": {i: tallies[w].disagreements.get(i, 0) for i in ids}}
                   for w in (*worlds, PLANTED)},
        "planted": {i: (planted.supported[i][0] / planted.supported[i][1] if planted.supported.get(i, [0, 0])[1]
                        else None) for i in ids},
        "by_subject": {k: v[0] / v[1] for k, v in sorted(planted.supported.items()) if ":" in k and v[1]},
    }


def null_claim_rate(result: dict, world: str, finding_id: str) -> float | None:
    """The share of ``world``'s studies in which ``finding_id`` claims, or ``None`` when the world contains that
    effect (or did not run it)."""
    entry = result["worlds"].get(world)
    if entry is None or finding_id in entry["effects"]:
        return None
    return entry["claim"].get(finding_id)


MONTE_CARLO_LIMIT = 0.07
"""A null claim rate above this fails the calibration (5 % plus the Monte-Carlo error of ~200 studies)."""
