"""Calibration of the recipe findings with replicated training, as :mod:`handprior.report.calibration` does for the
one-checkpoint design: null and planted studies through the report's own findings code.

Design: K checkpoints (``<recipe>@seed<s>``, named in the study's ``seeds``) of each main recipe — coupled_H,
diversified_H, diversified_W — on the 17 poses × apple left/center/right × ``sizes.main`` episodes; the weak pose is
chosen on diversified_H@seed0 alone (``augmentation.selection_policies``), and K checkpoints each of augmented_H
and of the sham retrain sham_H run there on ``sizes.augment`` fresh episodes per location: the augmentation finding
is augmented − sham. Every checkpoint carries its training draw's random effects: success offsets N(0, σ) overall
(σ drawn from 4–6 points per study, :data:`CHECKPOINT_SD_RANGE`; 5 points planted) and N(0, 0.10) per pose, and a
right-hand lean N(0, 0.05) in its hand probability.

* ``recipe_null`` — no recipe effect: every recipe succeeds at ½ at every pose, its hand r = ½; the checkpoints
  differ by their draws only. The recipe findings (diversification, wrist_benefit, augmentation,
  teleop_default_bias) must claim in ≤ 5 % of studies.
* ``planted`` — the paper's recipe effects: coupled_H 5.8 %, diversified_H 38–88 % over the poses, diversified_W
  +15.3 points, augmented_H +45 points over the sham at the weak pose; H_prior at teleop_default +0.25 for
  diversified_W.
"""

from __future__ import annotations

import numpy as np

from handprior.metrics.cells import EpisodeLabels
from handprior.report.calibration import PLANTED, SimulationSizes, _Episodes, calibrate
from handprior.report.calibration_worlds import HAND_H, SIM_POSES, NullWorld, World
from handprior.report.evidence import PAPER_BIAS_POSE
from handprior.report.findings import study_findings
from handprior.report.study import Augmentation, Diversification, Study

RECIPE_IDS = ("diversification", "wrist_benefit", "augmentation", "teleop_default_bias")
MAIN_RECIPES = ("coupled_H", "diversified_H", "diversified_W")
AUGMENTED, SHAM = "augmented_H", "sham_H"
CHECKPOINT_SD_RANGE = (0.04, 0.06)
PLANTED_CHECKPOINT_SD, POSE_SD, LEAN_SD = 0.05, 0.10, 0.05
RECIPE_WORLDS = {
    "recipe_null": NullWorld(None, (), "K checkpoints per recipe, no recipe effect: success ½, "
                             "checkpoint offsets N(0, 4–6 points) overall and N(0, 10 points) per pose, hand lean "
                             "N(0, 0.05)"),
}


def seeds(recipe: str, k: int) -> tuple[str, ...]:
    return tuple(f"{recipe}@seed{s}" for s in range(k))


def _recipe_success(planted: bool, rng: np.random.Generator) -> dict:
    """recipe → success per pose (no checkpoint effect yet)."""
    if not planted:
        return {r: np.full(len(SIM_POSES), 0.5) for r in MAIN_RECIPES}
    spread = np.linspace(0.38, 0.88, len(SIM_POSES))[rng.permutation(len(SIM_POSES))]
    return {"coupled_H": np.full(len(SIM_POSES), 0.058), "diversified_H": spread,
            "diversified_W": np.minimum(spread + 0.153, 0.98)}


def _truth(recipes: dict, planted: bool, k: int, rng: np.random.Generator) -> World:
    sd = PLANTED_CHECKPOINT_SD if planted else rng.uniform(*CHECKPOINT_SD_RANGE)
    success, right = {}, {}
    for recipe, rates in recipes.items():
        prior = {"diversified_W": 0.25}.get(recipe, 0.0) if planted else 0.0
        for checkpoint in seeds(recipe, k):
            offset = rng.normal(0, sd) + rng.normal(0, POSE_SD, len(SIM_POSES))
            lean = rng.normal(0, LEAN_SD)
            for pose, p in zip(SIM_POSES, np.clip(rates + offset, 0.02, 0.98)):
                success[(checkpoint, pose, "none")] = float(p)
                r = (prior / HAND_H + 1) / 2 if pose == PAPER_BIAS_POSE else 0.5
                for location in ("left", "center", "right"):
                    right[(checkpoint, pose, "none", location)] = float(np.clip(r + lean, 0.0, 1.0))
    return World(success, right)


def simulate_recipe_study(sizes: SimulationSizes, world: str, rng: np.random.Generator):
    """One study with K checkpoints per recipe in ``world`` (``planted`` or ``recipe_null``): (labels, H, study)."""
    planted = world == PLANTED
    every = ("left", "center", "right")
    recipes = _recipe_success(planted, rng)
    main = _Episodes()
    for recipe in MAIN_RECIPES:
        for checkpoint in seeds(recipe, sizes.checkpoints):
            for pose in SIM_POSES:
                main.add(checkpoint, pose, "none", every, range(sizes.main))
    truth = _truth(recipes, planted, sizes.checkpoints, rng)
    labels, h = main.draw(truth, rng)
    chooser = seeds("diversified_H", sizes.checkpoints)[0]
    weak = min(SIM_POSES, key=lambda pose: float(np.mean(labels.success[(labels.policy == chooser)
                                                                        & (labels.pose == pose)])))
    base = float(recipes["diversified_H"][SIM_POSES.index(weak)])
    retrained = {SHAM: np.full(len(SIM_POSES), base),
                 AUGMENTED: np.full(len(SIM_POSES), min(base + 0.45, 0.98) if planted else base)}
    retrained_truth = _truth(retrained, False, sizes.checkpoints, rng)
    probes = _Episodes()
    confirm = range(sizes.main, sizes.main + sizes.augment)
    for recipe in retrained:
        for checkpoint in seeds(recipe, sizes.checkpoints):
            probes.add(checkpoint, weak, "none", every, confirm)
    probe_labels, probe_h = probes.draw(retrained_truth, rng)
    study = Study(
        main_episodes=(0, sizes.main),
        seeds={r: seeds(r, sizes.checkpoints) for r in (*MAIN_RECIPES, AUGMENTED, SHAM)},
        diversification=Diversification(before=("coupled_H",), after=("diversified_H",)),
        wrist=Diversification(before=("diversified_H",), after=("diversified_W",)),
        augmentation=Augmentation(weak, "diversified_H", AUGMENTED, (0, sizes.main), (confirm.start, confirm.stop),
                                  sham=SHAM, selection_policies=(chooser,)),
    )
    return EpisodeLabels.concatenate([labels, probe_labels]), np.concatenate([h, probe_h]), study


def calibrate_recipes(sizes: SimulationSizes, null_studies: int, planted_studies: int, seed: int = 0) -> dict:
    """The recipe design's null and planted rates (:func:`~handprior.report.calibration.calibrate`'s form)."""
    result = calibrate(sizes, null_studies, planted_studies, seed, simulate=simulate_recipe_study,
                       findings=study_findings, ids=RECIPE_IDS, worlds=tuple(RECIPE_WORLDS), world_info=RECIPE_WORLDS)
    result["checkpoints"] = sizes.checkpoints
    result["design"] = (f"K = {sizes.checkpoints} checkpoints per recipe (coupled_H, diversified_H, diversified_W) on 17 "
                        "poses × 3 locations × the main episodes; the weak pose chosen on diversified_H@seed0, "
                        f"augmented_H and sham_H ({sizes.checkpoints} each) at it on the augmentation episodes "
                        "(handprior.report.recipe_calibration)")
    return result
