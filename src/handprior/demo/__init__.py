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
   before and after pose diversification), each recipe with K training seeds (``DemoSizes.seeds``; diversified-H
   with one more, for the augmentation), ``workers`` trainings side by side (their output in ``DEMO_DIR/logs``);
4. every checkpoint evaluated on the 17 poses × apple left/center/right;
5. the paper's interventions whatever the data say, on each recipe's seed-0 checkpoint: teleop_default ↔
   right_sim swapping R3,R5 and its control (R0,R6), both directions, for the W policies (R3 alone is infeasible
   in this scene); the pose08 ↔ teleop_default swap of the four most divergent arm joints for all four policies;
   then, at the pose where the seed-0 W checkpoint uses a wrong hand most (chosen on the main run by behaviour,
   tested on fresh episodes): the data-driven joint swap with its control (both directions) for the W and H
   checkpoints, and the wrist masks for the W checkpoint;
6. targeted augmentation: two poses at ±δ along PC1 around the weakest pose of diversified-H's seed-0 checkpoint,
   collected, diversified-H retrained with them (augmented_H), and as a sham with as many episodes around the
   pose farthest from it (sham_H), each with seeds 1..K, all evaluated at the weak pose beside diversified-H's
   seeds 1..K, which did not take part in the choice;
7. the PCA pose map, the pose sensitivity (open loop, sweep, risk);
8. the controls of the causal test (:mod:`~handprior.demo.controls`, ``DemoSizes.controls``): scripted hand
   priors and built-in policies trained with planted right-hand demonstrations at teleop_default (the learned
   prior's dose–response), through the paper's R3,R5 swap into ``runs/controls``, never the A-group's store;
9. the HTML report (its "Controls" section judges the controls apart).

With ``configs`` (``demo --configs a,b,c,d,e`` or ``all``), the training-composition study runs right after the
17 poses exist (:mod:`handprior.demo.composition`); A1 and A2 are the A-group's diversified recipes, not trained
again.

Modules: :mod:`~handprior.demo.design` (sizes, seeds, episode ranges), :mod:`~handprior.demo.base` (steps, train
and eval arguments), :mod:`~handprior.demo.probes`, :mod:`~handprior.demo.augment`,
:mod:`~handprior.demo.composition`, :mod:`~handprior.demo.controls`, :mod:`~handprior.demo.study_file` and :mod:`~handprior.demo.pipeline`
(:class:`Demo`). Names are loaded on first use, so ``handprior demo --help`` reads the sizes without numpy.
"""

from __future__ import annotations

import importlib

_HOMES = {
    "design": ("POLICY_COUPLED_H", "POLICY_COUPLED_W", "POLICY_DIVERSIFIED_H", "POLICY_DIVERSIFIED_W",
               "POLICY_AUGMENTED_H", "POLICY_SHAM_H", "EXPERT", "A_GROUP", "W_POLICIES", "SENSITIVITY_FILES",
               "DemoSizes", "QUICK", "FULL", "Recipe", "study_recipes", "probe_episode_ranges"),
    "pipeline": ("Demo",),
    "probes": ("choose_probes", "PAPER_SWAPS"),
    "augment": ("AUGMENT_STEP_SCALES",),
    "composition": ("parse_configs", "table2_groups", "CONFIGURATION_LETTERS", "reused_configurations"),
    "study_file": ("study_document",),
}
_WHERE = {name: module for module, names in _HOMES.items() for name in names}
__all__ = [*_WHERE, "DemoStepFailed"]


def __getattr__(name: str):
    if name == "DemoStepFailed":
        from handprior.demo_steps import DemoStepFailed

        return DemoStepFailed
    if name not in _WHERE:
        raise AttributeError(f"module 'handprior.demo' has no attribute {name!r}")
    return getattr(importlib.import_module(f"handprior.demo.{_WHERE[name]}"), name)
