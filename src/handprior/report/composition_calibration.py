"""Calibration of the training-composition findings by simulation, as :mod:`handprior.report.calibration` does
for the others: null and planted studies of the composition design through the report's own findings code.

Design: the nine Table II configurations (policies named by their IDs) on :data:`~.calibration.SIM_POSES` ×
apple left/center/right × ``sizes.main`` episodes (the demo's ``runs/composition``), with a study naming them in
``composition.configurations``. Null worlds (:data:`COMPOSITION_WORLDS`): success ½ everywhere, or ½ with checkpoint
random effects. ``planted``: the paper's success per configuration
on the diversified and the diagnostic poses (:data:`PAPER_SUCCESS`), plus a pose effect shared by every
configuration (±10 points). The hand is left or right with probability ½ (no composition finding reads it).
"""

from __future__ import annotations

import numpy as np

from handprior.metrics.cells import DIVERSIFIED_POSES
from handprior.report.calibration import PLANTED, SimulationSizes, _Episodes, calibrate
from handprior.report.calibration_worlds import SIM_POSES, World, checkpoint_success
from handprior.report.findings import judged_composition
from handprior.report.study import Composition, Study
from handprior.vocabulary import TABLE2_CONFIGURATIONS

COMPOSITION_IDS = ("auxiliary_natural_ratio", "sim_ratio_reweighting", "wrist_zero_fill", "diagnostic_robustness")
PAPER_SUCCESS = {
    # (diversified poses, diagnostic poses): the paper's diversified-pose means, and the diagnostic mean that with
    # them gives its overall 17-pose mean (8 diversified + 9 diagnostic poses, 20 rollouts each).
    "A1": (0.569, 0.656), "A2": (0.812, 0.729), "B1": (0.656, 0.605), "B2": (0.456, 0.356), "B3": (0.400, 0.260),
    "C1": (0.788, 0.828), "C2": (0.500, 0.500), "D": (0.744, 0.500), "E": (0.744, 0.706),
}
"""Planted success per configuration (C2: not reported in the paper's text, 50 %)."""
POSE_EFFECT = 0.10


def planted_world(rng: np.random.Generator) -> World:
    offsets = np.linspace(-POSE_EFFECT, POSE_EFFECT, len(SIM_POSES))[rng.permutation(len(SIM_POSES))]
    success = {}
    for configuration, (diversified, diagnostic) in PAPER_SUCCESS.items():
        for pose, offset in zip(SIM_POSES, offsets):
            base = diversified if pose in DIVERSIFIED_POSES else diagnostic
            success[(configuration, pose, "none")] = float(np.clip(base + offset, 0.02, 0.98))
    return World(success, {})


COMPOSITION_WORLDS = ("mirror", "checkpoint")
"""The null worlds of the composition design: success ½ everywhere, and success ½ with each configuration's
checkpoint random effects (which its findings, comparing one checkpoint per configuration, do see)."""


def simulate_composition(sizes: SimulationSizes, world: str, rng: np.random.Generator):
    """One composition study in ``world`` (``planted`` or one of :data:`COMPOSITION_WORLDS`): (labels, H, study)."""
    episodes = _Episodes()
    for configuration in TABLE2_CONFIGURATIONS:
        for pose in SIM_POSES:
            episodes.add(configuration, pose, "none", ("left", "center", "right"), range(sizes.main))
    truths = {PLANTED: planted_world, "checkpoint": lambda r: World(checkpoint_success(TABLE2_CONFIGURATIONS, r), {}),
              "mirror": lambda r: World({}, {})}
    labels, h = episodes.draw(truths[world](rng), rng)
    study = Study(main_episodes=(0, sizes.main),
                  composition=Composition({c: c for c in TABLE2_CONFIGURATIONS}))
    return labels, h, study


def calibrate_composition(sizes: SimulationSizes, null_studies: int, planted_studies: int, seed: int = 0) -> dict:
    """:func:`~handprior.report.calibration.calibrate` on the composition design, for :data:`COMPOSITION_IDS`."""
    return calibrate(sizes, null_studies, planted_studies, seed, simulate=simulate_composition,
                     findings=judged_composition, ids=COMPOSITION_IDS, worlds=COMPOSITION_WORLDS)
