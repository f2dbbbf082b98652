"""Calibration of the verdicts by simulation: null and planted studies through the report's own findings code.

A simulated study has the demo's design (``handprior.demo``: :func:`design_checkpoints`, :func:`simulate_study`):
K = ``sizes.checkpoints`` checkpoints (``<recipe>@seed<s>``, listed in the study's ``seeds``) of each A-group recipe
— coupled_H, coupled_W, diversified_W seeds 0..K−1, diversified_H seeds 0..K — on :data:`SIM_POSES` × apple
left/center/right × ``sizes.main`` episodes each; the probes' poses chosen on those main episodes of the seed-0
checkpoints, the swaps and wrist masks run on diversified_W's seed-0 checkpoint on fresh confirmation episodes,
and the augmentation at diversified_H@seed0's weakest pose: augmented_H and a sham retrain sham_H, seeds 1..K,
with diversified_H's seeds 1..K (trained apart from the choice) on fresh episodes. It produces the per-episode
arrays the report reads — :class:`~handprior.metrics.cells.EpisodeLabels`, HandPriorScore H and a
:class:`~handprior.report.study.Study` — which :func:`~handprior.report.findings.study_findings` judges exactly as
in ``handprior report``. Only the figures are skipped.

The truths are :mod:`handprior.report.calibration_worlds`'s: a recipe's checkpoints share its truth, and the
``checkpoint`` and planted worlds add each checkpoint's random effects. Per world and id the calibration counts
the studies in which some instance claims an effect, and checks that every tested finding's 95 % interval agrees
with its p (0 outside it exactly when p < 0.05) and that no claim's interval holds 0.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import asdict, dataclass

import numpy as np

from handprior.metrics.cells import EpisodeLabels
from handprior.metrics.replicates import checkpoint_contrast
from handprior.report.calibration_worlds import (
    AUGMENTED,
    COUPLED,
    COUPLED_W,
    DIVERSE_H,
    DIVERSE_W,
    NULL_WORLDS,
    SHAM,
    SIM_POSES,
    SIM_RECIPES,
    World,
    planted_world,
    probe_effects,
    recipe_of,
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
from handprior.vocabulary import APPLE_LOCATIONS, LATERAL_LOCATIONS, SEED_MARK, WRIST_MASK_CONDITIONS

PLANTED = "planted"
"""The world of the paper's effects (:func:`~handprior.report.calibration_worlds.planted_world`)."""


@dataclass(frozen=True)
class SimulationSizes:
    """Episodes per pose × apple location: ``main`` (left/center/right, every policy and pose; also the selection
    episodes of the probes), ``probe`` (confirmation, left/right, swaps and wrist masks), ``augment``
    (confirmation, left/center/right, at the augmented pose); ``checkpoints``, K, the training seeds of each
    A-group recipe (:func:`design_checkpoints`; the composition design trains one per configuration). Episode
    counts are per checkpoint, as ``handprior.demo.DemoSizes``'s."""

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
        shift = np.array([truth.shift(k[0], k[1]) for k in keys])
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


def design_checkpoints(k: int) -> dict[str, tuple[str, ...]]:
    """Each recipe's checkpoints at K = ``k``, as the demo trains them (``handprior.demo.design.study_recipes``,
    which the report may not import; tests/test_verdicts.py checks the two agree): coupled_H, coupled_W and
    diversified_W seeds 0..K−1, diversified_H seeds 0..K (seed 0 chooses the weak pose), augmented_H and sham_H
    seeds 1..K. A recipe trained with seed 0 alone is its own checkpoint; the others' are ``<recipe>@seed<s>``."""
    seeds = {recipe: tuple(range(k)) for recipe in (COUPLED, COUPLED_W, DIVERSE_W)}
    seeds[DIVERSE_H] = tuple(range(k + 1))
    seeds[AUGMENTED] = seeds[SHAM] = tuple(range(1, k + 1))
    return {recipe: (recipe,) if s == (0,) else tuple(f"{recipe}{SEED_MARK}{i}" for i in s)
            for recipe, s in seeds.items()}


def simulate_study(sizes: SimulationSizes, world: str, rng: np.random.Generator) -> tuple[EpisodeLabels, np.ndarray,
                                                                                          Study]:
    """One study in ``world``: the main evaluation, the picks made on it, the probes on fresh episode indices."""
    lateral, every = LATERAL_LOCATIONS, APPLE_LOCATIONS
    main = range(sizes.main)
    checkpoints = design_checkpoints(sizes.checkpoints)
    # The picks are made on the main episodes before any probe runs; the planted probe effects act at the picked
    # poses (where the study intervenes), so the probes are drawn after the picks.
    selection = _Episodes()
    for checkpoint in (c for recipe in SIM_RECIPES for c in checkpoints[recipe]):
        for pose in SIM_POSES:
            selection.add(checkpoint, pose, "none", every, main)
    truth = draw_world(world, rng).with_checkpoints([c for cs in checkpoints.values() for c in cs], rng)
    labels, h = selection.draw(truth, rng)
    w_policy, h_policy = checkpoints[DIVERSE_W][0], checkpoints[DIVERSE_H][0]
    biased, bias_hand, weak = _picks(labels, h, w_policy, h_policy)
    # The demo's source is the nearest pose (in joints) without the bias; the simulation has no joint geometry,
    # so it takes the paper's source, right_sim.
    source = "right_sim" if biased != "right_sim" else "left_sim"
    if world == PLANTED:
        truth = probe_effects(truth, biased, bias_hand, source, weak)
    probes = _Episodes()
    confirm, augment = range(sizes.main, sizes.main + sizes.probe), range(sizes.main, sizes.main + sizes.augment)
    for condition in ("none", f"{biased}+swap", f"{biased}+control", *WRIST_MASK_CONDITIONS):
        probes.add(w_policy, biased, condition, lateral, confirm)
    for condition in ("none", f"{source}+swap", f"{source}+control"):
        probes.add(w_policy, source, condition, lateral, confirm)
    compared = tuple(c for c in checkpoints[DIVERSE_H] if c != h_policy)
    for checkpoint in compared:
        probes.add(checkpoint, weak, "none", every, augment)
    for checkpoint in (*checkpoints[AUGMENTED], *checkpoints[SHAM]):
        probes.add(checkpoint, weak, "none", every, range(sizes.main + sizes.augment))
    probe_labels, probe_h = probes.draw(truth, rng)
    study = Study(
        main_episodes=(0, sizes.main),
        seeds={recipe: members for recipe, members in checkpoints.items() if members != (recipe,)},
        diversification=Diversification(before=(COUPLED, COUPLED_W), after=(DIVERSE_H, DIVERSE_W)),
        wrist=Diversification(before=(DIVERSE_H,), after=(DIVERSE_W,)),
        augmentation=Augmentation(weak, DIVERSE_H, AUGMENTED, (0, sizes.main), (augment.start, augment.stop),
                                  sham=SHAM, selection_policies=(h_policy,)),
        swap=Swap(intervention=f"{biased}+swap", control=f"{biased}+control", policy=w_policy, base=biased,
                  source=source, reverse=f"{source}+swap", reverse_control=f"{source}+control",
                  selection_episodes=(0, sizes.main), confirmation_episodes=(confirm.start, confirm.stop)),
        wrist_masks=WristMasks((0, sizes.main), (confirm.start, confirm.stop)),
    )
    return EpisodeLabels.concatenate([labels, probe_labels]), np.concatenate([h, probe_h]), study


def _picks(labels: EpisodeLabels, h: np.ndarray, w_policy: str, h_policy: str) -> tuple[str, str, str]:
    """The demo's picks on the main episodes (``handprior.demo.probes.choose_probes``): ``w_policy``'s pose and
    hand of the strongest wrong-hand use (by behaviour: :func:`~handprior.report.preconditions.choose_bias_pose`),
    ``h_policy``'s lowest success, ties to the larger |H_prior|, then to the name."""
    biased, rate = choose_bias_pose(labels, w_policy)

    def weakness(pose: str) -> tuple[float, float, str]:
        at = (labels.policy == h_policy) & (labels.pose == pose)
        sides = [h[at & (labels.apple_location == side)].mean() for side in ("left", "right")]
        return float(labels.success[at].mean()), -abs(float(np.mean(sides))), pose

    return biased, MEASURES[rate.measure][0], min(SIM_POSES, key=weakness)


PLANTED_SUBJECTS = {
    "pose_dependence": (DIVERSE_H, DIVERSE_W),
    "residual_bias": SIM_RECIPES,
    "teleop_default_bias": (DIVERSE_W,),
    "target_responsiveness": SIM_RECIPES,
}
"""Where an id has several instances, the recipes whose instances (their checkpoints') have a planted effect
(``teleop_default_bias``: diversified_W's +0.25, the paper's A2; the H policies' +0.12 is listed apart in
``by_subject``)."""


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
                policy = recipe_of(f.subject.split(" ")[0])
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
        "design_version": DESIGN_VERSION, "sizes": asdict(sizes), "null_studies": null_studies,
        "planted_studies": planted_studies, "seed": seed,
        "worlds": {w: {"description": world_info[w].description if w in world_info else "",
                       "effects": list(world_info[w].effects_at(sizes.checkpoints)) if w in world_info else [],
                       "claim": share(tallies[w], tallies[w].claim),
                       "not_testable": share(tallies[w], tallies[w].not_testable),
                       "absent": share(tallies[w], tallies[w].absent),
                       "disagreements": {i: tallies[w].disagreements.get(i, 0) for i in ids}}
                   for w in (*worlds, PLANTED)},
        "planted": {i: (planted.supported[i][0] / planted.supported[i][1] if planted.supported.get(i, [0, 0])[1]
                        else None) for i in ids},
        "by_subject": {k: v[0] / v[1] for k, v in sorted(planted.supported.items()) if ":" in k and v[1]},
    }


def recipe_test_level(checkpoints: int, episodes: int, runs: int, seed: int) -> dict:
    """The level of the recipe test alone (:func:`~handprior.metrics.replicates.checkpoint_contrast`, a Student t
    on K + K checkpoint means) as the augmentation uses it: ``episodes`` shared episodes per checkpoint at one
    pose, success ½ everywhere, no checkpoint effect. Cheap enough for many more runs than the studies of
    :func:`calibrate`, so a recipe cell above 5 % can be told from Monte-Carlo error (``claimed``: the share of
    runs with p < α)."""
    rates = np.random.default_rng(seed).binomial(episodes, 0.5, (runs, 2, checkpoints)) / episodes
    claimed = sum(checkpoint_contrast([after, before], [1.0, -1.0]).test.p_value < ALPHA for before, after in rates)
    return {"checkpoints_per_recipe": checkpoints, "episodes_per_checkpoint": episodes, "success": 0.5,
            "runs": runs, "claimed": claimed / runs}


def null_claim_rate(result: dict, world: str, finding_id: str) -> float | None:
    """The share of ``world``'s studies in which ``finding_id`` claims, or ``None`` when the world contains that
    effect (or did not run it)."""
    entry = result["worlds"].get(world)
    if entry is None or finding_id in entry["effects"]:
        return None
    return entry["claim"].get(finding_id)


DESIGN_VERSION = 2
"""The version of the calibrated design and tests, stored with every calibration (``design_version``): raise it
when a test, a world or the simulated design changes, so a stored table measured on another one says so in the
report instead of passing for this code's. 2: K checkpoints per recipe as the full demo trains them, the
interaction's parametric-bootstrap p, H_target's bootstrap-t (1, unversioned: one checkpoint per recipe)."""

MONTE_CARLO_LIMIT = 0.07
"""A null claim rate above this fails the calibration (5 % plus the Monte-Carlo error of ~200 studies)."""
