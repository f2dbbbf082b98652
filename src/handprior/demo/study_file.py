"""The demo's study file (``DEMO_DIR/study.json``, the format of :mod:`handprior.report.study`): which recipes and
checkpoints play which part, built from the demo's design and its picks by :func:`study_document`.

*Recipe* keys name a recipe (``diversification``, ``wrist``, ``augmentation``'s ``before``/``after``/``sham``,
``composition.configurations``); ``seeds`` lists each replicated recipe's checkpoints (``diversified_W`` →
``diversified_W@seed0``, ``…@seed1``, …), so the report can take the checkpoint as the unit of a recipe claim.
*Checkpoint* keys name one checkpoint, the seed-0 one the probes ran on (``swap.policy``; the wrist masks run on it alone).
``augmentation.selection_policies``: the checkpoints the augmented pose was chosen on, which its comparison leaves
out (:func:`~handprior.demo.design.augmentation_split`).

"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from handprior.demo.design import (
    POLICY_AUGMENTED_H,
    POLICY_COUPLED_H,
    POLICY_COUPLED_W,
    POLICY_DIVERSIFIED_H,
    POLICY_DIVERSIFIED_W,
    POLICY_SHAM_H,
    SENSITIVITY_FILES,
    DemoSizes,
    Recipe,
    augmentation_split,
    probe_episode_ranges,
)


@dataclass(frozen=True)
class StudyInputs:
    """What the study file is built from besides the design: the demo's files, its picks and what ran."""

    out: Path
    quick: bool
    picks: dict
    swap: dict
    """``poses swap``'s intervention and control on the biased pose (``intervention``, ``control``)."""
    reverse: dict
    """The same on the source pose (the reverse direction)."""
    swap_files: tuple[Path, ...]
    configurations: dict[str, str]
    """Each Table II configuration of the composition study → the recipe trained as it."""
    sham: bool
    """Whether the sham retrain ran (its poses could be demonstrated)."""


def _within(path: Path, out: Path) -> str:
    """``path`` relative to ``out`` (the study file's folder)."""
    return str(Path(path).relative_to(out))


def study_document(sizes: DemoSizes, recipes: dict[str, Recipe], inputs: StudyInputs) -> dict:
    """The study file's content (see the module docstring); ``recipes``: every recipe trained, by name."""
    out, picks = inputs.out, inputs.picks
    ranges = probe_episode_ranges(sizes)
    selected, compared = augmentation_split(recipes)
    w_checkpoint = recipes[POLICY_DIVERSIFIED_W].first
    named = [POLICY_COUPLED_H, POLICY_COUPLED_W, POLICY_DIVERSIFIED_H, POLICY_DIVERSIFIED_W, POLICY_AUGMENTED_H,
             *([POLICY_SHAM_H] if inputs.sham else []), *inputs.configurations.values()]
    return {
        "title": "handprior demo" + (" (quick)" if inputs.quick else ""),
        "quick": inputs.quick,
        # Paths relative to the study file's folder (DEMO_DIR), as load_study reads them: a relative --out (the
        # default, handprior-demo) would otherwise be prefixed twice, and the directory stays movable.
        "pca_png": "pca.png",
        "pca_json": "pca.json",
        "poses_png": "poses.png",
        "augment_png": "augment_poses.png",
        "swap_files": [_within(p, out) for p in inputs.swap_files],
        "main_episodes": ranges["main"],
        "seeds": {name: list(recipes[name].checkpoints) for name in dict.fromkeys(named) if recipes[name].replicated},
        "diversification": {"before": [POLICY_COUPLED_H, POLICY_COUPLED_W],
                            "after": [POLICY_DIVERSIFIED_H, POLICY_DIVERSIFIED_W]},
        "wrist": {"before": [POLICY_DIVERSIFIED_H], "after": [POLICY_DIVERSIFIED_W]},
        "augmentation": {"pose": picks["weakest_pose"], "before": POLICY_DIVERSIFIED_H, "after": POLICY_AUGMENTED_H,
                         "selection_policies": list(selected), **({"sham": POLICY_SHAM_H} if inputs.sham else {}),
                         **ranges["augmentation"]},
        "swap": {"policy": w_checkpoint, "base": picks["biased_pose"], "source": picks["source_pose"], **inputs.swap,
                 "reverse": inputs.reverse.get("intervention"), "reverse_control": inputs.reverse.get("control"),
                 **ranges["probes"]},
        "wrist_masks": ranges["probes"],
        "sensitivity": {name: f"sensitivity/{file}" for name, file in SENSITIVITY_FILES.items()},
        **({"composition": {"configurations": dict(inputs.configurations)}} if inputs.configurations else {}),
        "notes": [
            f"sizes: {json.dumps(asdict(sizes))}",
            "picks (read from the measurements): " + json.dumps(picks),
            _seeds_note(sizes, selected, compared, inputs),
        ] + (["quick mode: small samples and briefly trained policies; most verdicts are inconclusive "
              "(each finding gives the n it would need)"] if inputs.quick else []),
    }


def _seeds_note(sizes: DemoSizes, selected: tuple[str, ...], compared: tuple[str, ...], inputs: StudyInputs) -> str:
    sham = (f"; the sham retrain adds as many episodes around {inputs.picks.get('sham_pose')}, the pose farthest "
            "from it" if inputs.sham else "; no sham retrain (its poses could not be demonstrated)")
    return (f"training seeds: {sizes.seeds} per A-group recipe, {sizes.eval_episodes} main episodes per checkpoint "
            f"× pose × location; the probes' poses were chosen on the seed-0 checkpoints and the probes ran on them; "
            f"the augmented pose was chosen on {', '.join(selected)} and is compared on {', '.join(compared)}{sham}")

