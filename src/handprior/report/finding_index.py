"""What the summaries at the top of the report need to know about a finding besides its numbers: the paper's
question it answers, its unit (a checkpoint or a training recipe), the policies and pose it names, its anchor on
the page, its effect in words, and the n that would detect the paper's effect.
"""

from __future__ import annotations

import hashlib
import json
import math
import re

from handprior.report.findings import Finding
from handprior.report.seed_records import CHECKPOINT, RECIPE
from handprior.report.verdicts import FINDINGS, INCONCLUSIVE

QUESTIONS = (
    ("sample", "the sample", ("sample_size", "selection_episodes")),
    ("pose_dependence", "pose dependence", ("pose_dependence", "pose_policy_interaction")),
    ("bias", "hand bias", ("residual_bias", "teleop_default_bias", "target_responsiveness")),
    ("diversification", "pose diversification", ("diversification",)),
    ("wrist", "wrist cameras", ("wrist_benefit", "wrist_mask_both_success", "wrist_mask_same_side", "mask_ordering",
                                "action_vs_action_delta")),
    ("augmentation", "targeted augmentation", ("augmentation",)),
    ("interventions", "joint interventions", ("swap_intervention", "swap_reverse", "swap_contrast",
                                                     "paper_swap_r3_r5", "paper_swap_r3", "paper_swap_control",
                                                     "paper_reverse_r3_r5", "paper_reverse_control",
                                                     "paper_pose08_swap")),
    ("composition", "training composition", ("auxiliary_natural_ratio", "sim_ratio_reweighting", "wrist_zero_fill",
                                              "diagnostic_robustness")),
)
"""(key, label, finding ids) in the paper's order; an id in none of them is listed under "other"."""
OTHER = ("other", "other findings")


def question(finding_id: str) -> tuple[str, str]:
    """(key, label) of the paper's question a finding answers."""
    return next(((key, label) for key, label, ids in QUESTIONS if finding_id in ids), OTHER)


def finding_unit(f: Finding) -> str:
    """What a finding is about and the unit of its test, in words: ``checkpoint`` (one trained policy's response),
    ``recipe · K = 3 checkpoints`` (a recipe finding whose unit is the checkpoint) or ``recipe · 1 checkpoint`` (a
    recipe finding from one checkpoint per recipe: its interval holds the episodes' variation only)."""
    if f.scope != RECIPE:
        return CHECKPOINT
    k = f.recipe.k if f.recipe is not None else 1
    return f"{RECIPE} · K = {k} checkpoints" if k >= 2 else f"{RECIPE} · 1 checkpoint"


def anchor(f: Finding) -> str:
    """The element id of a finding's row at the top of the page (safe for any subject)."""
    return "finding-" + hashlib.sha256(json.dumps([f.id, f.subject]).encode()).hexdigest()[:12]


_SEPARATORS = re.compile(r"\s*(?:→|,|\(|\)|\s)\s*")


def policies_named(f: Finding, known: list[str]) -> list[str]:
    """The policies of ``known`` that the finding's subject names (``A1 → A2``, ``A2 at teleop_default``), and for
    a recipe finding the checkpoints it compared (its subject names recipes: ``coupled_H → diversified_H``)."""
    head = f.subject.split(" at ")[0]
    tokens = set(_SEPARATORS.split(head))
    if f.recipe is not None:
        tokens |= {c for _, members in f.recipe.groups for c in members}
    return [p for p in known if p in tokens or p == head]


def pose_named(f: Finding) -> str | None:
    """The pose of a subject ``POLICY at POSE`` (``None`` when the subject names none)."""
    return f.subject.split(" at ", 1)[1] if " at " in f.subject else None


def effect_text(value: float | None, unit: str) -> str:
    if value is None or not math.isfinite(value):
        return "—"
    return f"{100 * value:+.1f} pts" if unit == "rate" else f"{value:+.2f}"


def interval_text(ci: tuple[float, float] | list | None, unit: str) -> str:
    if ci is None or not all(x is not None and math.isfinite(x) for x in ci):
        return ""
    scale, digits = (100, 0) if unit == "rate" else (1, 2)
    return f"[{scale * ci[0]:+.{digits}f}, {scale * ci[1]:+.{digits}f}]"


def paper_effect(finding_id: str) -> float | None:
    """The paper's effect in the finding's direction (unsigned for an either-sign claim); ``None`` if it has none."""
    spec = FINDINGS.get(finding_id)
    if spec is None or spec.paper_effect is None:
        return None
    return spec.paper_effect * (spec.direction or 1)


def needed_n(f: Finding) -> int | None:
    """The n at which the finding's test would detect the paper's effect with the report's power (the MDE shrinks
    as 1/√n), or ``None`` when it is already detectable or unknown."""
    spec = FINDINGS.get(f.id)
    target = None if spec is None else spec.paper_effect
    if f.mde is None or not f.n or not target or f.mde <= target:
        return None
    return math.ceil(f.n * (f.mde / target) ** 2)


def undecided_text(f: Finding) -> str:
    """Why an inconclusive finding decides nothing, and what n would."""
    n = needed_n(f)
    spec = FINDINGS.get(f.id)
    mde = "" if f.mde is None else f"its MDE is {effect_text(f.mde, f.unit).lstrip('+')} at n = {f.n}"
    if f.verdict != INCONCLUSIVE:
        return mde
    if n is None:
        return mde or "the test has too few episodes"
    return f"{mde}; the paper's effect ({effect_text(spec.paper_effect, f.unit).lstrip('+')}) needs n ≈ {n}"
