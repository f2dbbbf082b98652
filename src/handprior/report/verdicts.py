"""The study's verdict vocabulary and its pre-specified findings: one definition, imported by the report, the
calibration benchmark, the tests and the docs.

A verdict is decided by one rule (:func:`decide`) from a pre-specified test:

* ``supported`` — the paper's effect, in its direction, significant after family-wise (Holm) correction
  (adjusted p < :data:`ALPHA`, two-sided);
* ``contradicted`` — significant after correction, against the paper's direction;
* ``absent`` — not significant, and an equivalence test shows the effect is smaller than the finding's margin
  (the 90 % interval inside (−margin, margin): two one-sided tests at 5 %);
* ``inconclusive`` — none of these: the sample cannot tell;
* ``not_testable`` — the design could not have shown the effect: a hand-rate finding whose bias is not there at
  its base pose (:mod:`handprior.report.preconditions`); it says the base rate and why, and its test leaves the
  family;
* ``measured`` — descriptive only, no test.

The words are defined in :mod:`handprior.vocabulary`.

"No significant difference" is never absence. A family is every finding with the same id in one report (e.g.
``residual_bias``: every policy × pose), so under no effect a study claims a given id with probability ≤ α.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from handprior.metrics.hand_modes import ACTIVITY_BIAS_MARGIN
from handprior.metrics.power import DEFAULT_ALPHA, DEFAULT_POWER
from handprior.metrics.significance import DEFAULT_PERMUTATIONS
from handprior.vocabulary import (  # noqa: F401  (the verdict words, re-exported beside their rule)
    ABSENT,
    CLAIMS,
    CONTRADICTED,
    INCONCLUSIVE,
    MEASURED,
    NOT_TESTABLE,
    SUPPORTED,
    VERDICTS,
)

ALPHA = DEFAULT_ALPHA
"""Two-sided family-wise significance level of every finding."""
POWER = DEFAULT_POWER
"""The power at which each finding's minimum detectable effect (MDE) is given."""

SUCCESS_MARGIN = 0.15
"""Equivalence margin of a success difference (rate units: 15 points) where the paper's effect is ≥ 30 points;
smaller paper effects get their own margin in their spec."""
HAND_RATE_MARGIN = 0.15
"""Equivalence margin of a hand-attempt rate difference (the paper's are 57–100 points)."""
H_MARGIN = ACTIVITY_BIAS_MARGIN
"""Equivalence margin of H_prior (the paper's 0.25); the hand-mode check reads H as naming a hand from the same
value on."""
REPLICATED = ("; with K ≥ 2 checkpoints per recipe (study.json seeds) a t test on checkpoint means, the checkpoint "
              "the unit (report/recipes.py)")
"""How a recipe finding is tested with replicated training."""
MAX_MARGIN_FRACTION = 0.5
"""Every margin is at most this fraction of the paper's effect: "absent" must rule out an effect half the paper's
size, or a paper-sized effect is called absent too often (with the margin equal to the effect: about half the
time)."""


@dataclass(frozen=True)
class FindingSpec:
    """One pre-specified finding.

    Attributes:
        id: the finding id (stable; report.json and the calibration use it).
        topic: a short label.
        claim: the paper's claim that the test checks (empty for ``measured`` findings).
        test: how the effect is estimated and tested.
        family: which tests are corrected together (Holm).
        direction: the sign of the paper's effect on ``effect`` (+1 / −1); ``0``: either sign supports it
            (omnibus and "exists" claims); ``None``: measured, no test.
        margin: the equivalence margin (``None``: no equivalence test, so never ``absent``).
        unit: ``rate`` (fractions, printed as points) or ``H``.
        paper_effect: the paper's effect size in ``unit``, the target of "you would need n = …".
    """

    id: str
    topic: str
    claim: str
    test: str
    family: str
    direction: int | None
    margin: float | None
    unit: str
    paper_effect: float | None = None


_SPECS = (
    FindingSpec("sample_size", "sample size", "", "episodes per cell (descriptive)", "—", None, None, "episodes"),
    FindingSpec("pose_dependence", "pose-dependent success",
                "success depends on the initial pose (policy-specific variation)",
                f"χ² homogeneity of success over every pose, p from {DEFAULT_PERMUTATIONS} permutations within apple "
                "location × episode index; effect: SD of the poses' success rates", "all policies (Holm over policies)", 0,
                SUCCESS_MARGIN / 2, "rate", 0.15),
    FindingSpec("pose_policy_interaction", "initial-pose × policy interaction",
                "the same pose gives markedly different success across policies",
                "weighted two-way additive fit of arcsine-stabilised success rates (pose + policy); residual χ² with "
                "(poses−1)(policies−1) df; effect: RMS interaction in success points", "one test", 0, None, "rate",
                0.15),
    FindingSpec("residual_bias", "residual hand bias",
                "some initial poses carry a residual hand bias H_prior ≠ 0",
                "per pose, H_prior = ½ μ_left + ½ μ_right; p from the symmetric bootstrap-t of that mean (each side "
                "resampled within itself, 9999 draws, Welch's se), the interval that test inverted, so they agree; "
                "the lead is the pose with the smallest adjusted p; absent: every pose's 90 % interval "
                "inside ±0.10",
                "every policy × pose (Holm)", 0, H_MARGIN, "H", 0.25),
    FindingSpec("teleop_default_bias", "right-hand bias at teleop_default",
                "teleop_default shows a residual right-hand bias (H_prior > 0)",
                "H_prior at teleop_default, the same bootstrap-t test of the mean and its inverted interval "
                "(two-sided, so one-sided at 2.5 % in the paper's direction); per recipe: with K ≥ 2 checkpoints, "
                "a one-sample t of their H_prior values", "all policies (Holm)",
                1, H_MARGIN, "H", 0.25),
    FindingSpec("target_responsiveness", "target responsiveness",
                "the first hand follows the apple side (H_target > 0 over the poses)",
                "Welch t of the mean over poses of H_target = ½ μ_right − ½ μ_left", "all policies (Holm)", 1,
                0.06, "H", 0.13),
    FindingSpec("diversification", "pose diversification",
                "pose diversification raises mean success (A1 5.8 % → 63.3 %, A2 14.2 % → 72.5 %)",
                "paired success difference after − before (same pose, apple side, episode index), exact McNemar, "
                "its exact interval (Clopper–Pearson of the discordant direction × share)" + REPLICATED,
                "every before/after pair (Holm)", 1, SUCCESS_MARGIN, "rate", 0.575),
    FindingSpec("augmentation", "targeted augmentation",
                "augmentation around a weak pose raises its success (30 % → 75 %)",
                "paired success difference at the augmented pose on confirmation episodes only, exact McNemar; "
                "augmented − sham when the study names a sham retrain, on checkpoints the pose was not chosen on"
                + REPLICATED,
                "one test", 1, SUCCESS_MARGIN, "rate", 0.45),
    FindingSpec("wrist_benefit", "wrist cameras",
                "wrist observations raise success (A1 61.5 % → A2 76.8 %)",
                "paired success difference with − without wrist cameras over the shared poses, exact McNemar"
                + REPLICATED,
                "every policy pair (Holm)", 1, 0.075, "rate", 0.153),
    FindingSpec("swap_intervention", "joint swap at the biased pose",
                "swapping the most divergent joints suppresses the bias hand (7/8 → 0/4)",
                "paired difference of the bias-hand rate, intervention − none, at the base pose on confirmation "
                "episodes, exact McNemar", "all swap policies (Holm)", -1, HAND_RATE_MARGIN, "rate", 0.875),
    FindingSpec("swap_reverse", "reverse joint swap",
                "the reverse swap induces the bias hand at the source pose (0/12 → 7/7)",
                "paired difference of the bias-hand rate, reverse swap − none, at the source pose on confirmation "
                "episodes, exact McNemar", "all swap policies (Holm)", 1, HAND_RATE_MARGIN, "rate", 1.0),
    FindingSpec("swap_contrast", "joint swap against its control",
                "the swap acts and the control swap does not (intervention 0/4 vs control 9/9)",
                "paired difference of the bias-hand rate, intervention − control (same episode index), exact McNemar",
                "all swap policies (Holm)", -1, HAND_RATE_MARGIN, "rate", 1.0),
    # The paper's pre-specified rows (report/paper_row_findings.py): every episode of their cells counts.
    FindingSpec("paper_swap_r3_r5", "Table III: teleop_default ← right_sim R3,R5",
                "swapping R3,R5 from right_sim into teleop_default suppresses the right hand on left targets (7/8 → "
                "0/4)", "paired difference of the right-hand rate on left targets, swap − none, at teleop_default, "
                "exact McNemar", "every policy that ran it (Holm)", -1, HAND_RATE_MARGIN, "rate", 0.875),
    FindingSpec("paper_swap_r3", "Table III: teleop_default ← right_sim R3 alone",
                "swapping R3 alone lowers the right hand on left targets (7/8 → 3/10)",
                "paired difference of the right-hand rate on left targets, swap − none, at teleop_default, "
                "exact McNemar", "every policy that ran it (Holm)", -1, HAND_RATE_MARGIN, "rate", 0.575),
    FindingSpec("paper_swap_control", "Table III: R3,R5 against the control R0,R6 at teleop_default",
                "the R3,R5 swap acts and the control R0,R6 does not (0/4 vs 9/9)",
                "paired difference of the right-hand rate on left targets, R3,R5 swap − R0,R6 swap (same episode "
                "index), exact McNemar", "every policy that ran it (Holm)", -1, HAND_RATE_MARGIN, "rate", 1.0),
    FindingSpec("paper_reverse_r3_r5", "Table III: right_sim ← teleop_default R3,R5",
                "swapping R3,R5 from teleop_default into right_sim induces the right hand on left targets (0/12 → "
                "7/7)", "paired difference of the right-hand rate on left targets, swap − none, at right_sim, exact "
                "McNemar", "every policy that ran it (Holm)", 1, HAND_RATE_MARGIN, "rate", 1.0),
    FindingSpec("paper_reverse_control", "Table III: the reverse R3,R5 against its control R0,R6",
                "the reverse R3,R5 swap induces the bias and its control R0,R6 does not (7/7 vs 0/12)",
                "paired difference of the right-hand rate on left targets at right_sim, R3,R5 swap − R0,R6 swap, "
                "exact McNemar", "every policy that ran it (Holm)", 1, HAND_RATE_MARGIN, "rate", 1.0),
    FindingSpec("paper_pose08_swap", "Table IV: pose08 ← teleop_default, four joints",
                "swapping the four most divergent arm joints from teleop_default into pose08 removes the left hand on "
                "right targets (B1 4/14 → 0/12, C2 11/13 → 1/9)",
                "paired difference of the left-hand rate on right targets, swap − none, at pose08, exact McNemar",
                "every policy that ran it (Holm)", -1, HAND_RATE_MARGIN, "rate", 0.735),
    FindingSpec("wrist_mask_both_success", "both-wrist mask",
                "masking both wrist cameras lowers success (to 20 %)",
                "paired success difference, both masked − none, exact McNemar", "every masked policy × pose (Holm)",
                -1, SUCCESS_MARGIN, "rate", 0.40),
    FindingSpec("wrist_mask_same_side", "same-side wrist mask",
                "masking the wrist on the bias side lowers that hand's rate (97.1 % → 40.5 %)",
                "paired difference of the bias-hand rate, that wrist masked − none, exact McNemar",
                "every masked policy × pose (Holm)", -1, HAND_RATE_MARGIN, "rate", 0.566),
    FindingSpec("auxiliary_natural_ratio", "auxiliary data under natural sampling",
                "adding auxiliary data under natural sampling lowers success as the sim ratio falls (A1 61.5 % → B1 "
                "62.9 % → B2 40.3 % → B3 32.6 %)",
                "linear trend of success over A1 → B1 → B2 → B3 (slope per step, each configuration weighing the "
                "same), Mantel's stratified trend test (outcomes exchangeable within pose × apple location × episode "
                "index: the exact permutation mean and variance, normal p); absent: the slope's 90 % interval inside "
                "±5 points per step", "one test", -1,
                SUCCESS_MARGIN / 3, "rate", 0.109),
    FindingSpec("sim_ratio_reweighting", "sim-ratio reweighting",
                "reweighting the sim ratio to 45.5 % raises success (B2 40.3 % → D 61.5 %)",
                "paired success difference D − B2 over the shared poses, exact McNemar", "one test", 1,
                0.10, "rate", 0.212),
    FindingSpec("wrist_zero_fill", "wrist streams with zero-fill",
                "wrist streams, zero-filled where missing, raise success (B1 62.9 % → C1 80.9 %, D 61.5 % → E 72.4 %)",
                "paired success difference C1 − B1 and E − D over the shared poses, exact McNemar",
                "both pairs (Holm)", 1, 0.05, "rate", 0.109),
    FindingSpec("diagnostic_robustness", "diversified means hiding diagnostic robustness",
                "similar diversified-pose means can hide different diagnostic-pose robustness (D and E: 74.4 % on "
                "the diversified poses; overall 61.5 % vs 72.4 %)",
                "E − D paired success difference at the diagnostic poses minus that at the diversified poses, each "
                "pose's mean difference one value (Welch t)", "one test", 1, 0.10, "rate", 0.206),
    FindingSpec("mask_ordering", "mask ordering of action-delta distances", "",
                "mean cosine distances (descriptive, no interval)", "—", None, None, "distance"),
    FindingSpec("action_vs_action_delta", "action vs action-delta distances", "",
                "mean cosine distances (descriptive, no interval)", "—", None, None, "distance"),
    FindingSpec("selection_episodes", "episodes used to choose a pose", "",
                "the comparison on the episodes that chose the pose (regression to the mean: not a test)", "—",
                None, None, "rate"),
)
FINDINGS: dict[str, FindingSpec] = {spec.id: spec for spec in _SPECS}
"""Every finding id, in report order."""
TESTED = tuple(spec.id for spec in _SPECS if spec.direction is not None)
"""The ids that come from a test (the calibration measures these)."""


def decide(spec: FindingSpec, estimate: float, p_adjusted: float, ci90: tuple[float, float] | None) -> str:
    """The verdict of one finding (see the module docstring)."""
    if spec.direction is None:
        return MEASURED
    if math.isfinite(p_adjusted) and p_adjusted < ALPHA:
        if spec.direction == 0 or math.copysign(1, estimate) == spec.direction:
            return SUPPORTED
        return CONTRADICTED
    if (spec.margin is not None and ci90 is not None and all(math.isfinite(x) for x in ci90)
            and -spec.margin < ci90[0] and ci90[1] < spec.margin):
        return ABSENT
    return INCONCLUSIVE
