"""The study's vocabulary: the names a pose set, a run, a dataset, the metrics and the report share, each
defined once with one meaning.

This module sits at the bottom of the import graph (it imports nothing from handprior), so every part —
``sim``, ``evaluation``, ``data``, ``metrics``, ``report`` — can use it without importing another part. A new
camera, condition or status is added here and nowhere else.
"""

from __future__ import annotations

from typing import Literal

# --- sides and hands ----------------------------------------------------------------------------------------

Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")
"""The robot's two sides: of an arm, a hand (the physical hands the labeller watches), a wrist camera."""

HAND_ATTEMPTS = ("left", "right", "bimanual")
"""Episode ``hand`` labels that are an attempt: one hand first, or both at the same control step."""
NO_HAND = "none"
"""Episode ``hand`` label: no hand attempted."""
HAND_LABELS = (*HAND_ATTEMPTS, NO_HAND)
"""Every value of an episode's ``hand`` label: the first hand to approach/touch the apple (not a side: it may
be ``bimanual`` or ``none``)."""

HAND_MODE_BIMANUAL = "bimanual"
"""Early hand mode: both grasp sites set off towards the apple together (within the tie steps of the labeller)."""
HAND_MODE_UNDECIDED = "undecided"
"""Early hand mode: no grasp site moved towards the apple by the margin within the decision window."""
HAND_MODES = (*SIDES, HAND_MODE_BIMANUAL, HAND_MODE_UNDECIDED)
"""Every early hand mode (the paper's h ∈ {left, right, bimanual, undecided}): which grasp site first moves
towards the apple within the decision window (``handprior.sim.labels.HandModeTracker``). Not the arrival label
``hand`` (:data:`HAND_LABELS`), which is the first hand to come within 6 cm of the apple at any time. The
paper's hand rates take the single-hand modes (:data:`SIDES`) as denominator; bimanual and undecided episodes
are left out of it and counted beside it."""
HAND_MODE_UNKNOWN = "unknown"
"""What readers show for an episode without an early hand mode (a store written before it was recorded, a
dataset without the field, an infeasible start)."""

# --- apple locations ----------------------------------------------------------------------------------------

AppleLocation = Literal["left", "center", "right"]
APPLE_LOCATIONS: tuple[AppleLocation, ...] = ("left", "center", "right")
"""Where the apple is placed, on the robot's left / in front / on its right; the order of every per-location
array (e.g. μ_x)."""
LATERAL_LOCATIONS: tuple[AppleLocation, ...] = ("left", "right")
"""Apple locations with a side, so a hand can be the wrong one; at ``center`` no hand is wrong."""

# --- cameras ------------------------------------------------------------------------------------------------

HIGH_CAMERA = "cam_high"
"""The egocentric head camera (the paper's H format sees only this one)."""
WRIST_CAMERAS: tuple[str, str] = ("cam_left_wrist", "cam_right_wrist")
"""The wrist cameras, left then right."""
CAMERAS: tuple[str, ...] = (HIGH_CAMERA, *WRIST_CAMERAS)
"""Every camera of the scene, in the order observations, datasets and videos list them."""

# --- masks and conditions -----------------------------------------------------------------------------------

WRIST_MASKS = ("left", "right", "both")
"""Which wrist images are zero-filled (a mask's name)."""
WRIST_MASK_CAMERAS: dict[str, tuple[str, ...]] = {
    "left": (WRIST_CAMERAS[0],),
    "right": (WRIST_CAMERAS[1],),
    "both": WRIST_CAMERAS,
}
"""Mask name → the cameras it zero-fills."""
NO_MASK = "none"
"""The representation row of the full (unmasked) observation."""
REPRESENTATION_MASKS = (NO_MASK, *WRIST_MASKS)
"""Values of the rollout store's representation ``mask`` column."""
REPRESENTATION_NAMES = ("visual", "token", "action", "action_delta")
"""Representations a policy reports per query: visual features, intermediate token, absolute action chunk,
action-delta chunk (Δa of the chunk)."""

NO_CONDITION = "none"
"""The evaluation condition of the full observation at the pose itself (the baseline)."""
WRIST_MASK_CONDITION_PREFIX = "wrist_mask_"
"""Evaluation condition of a mask: this prefix + the mask's name."""
WRIST_MASK_CONDITIONS = tuple(WRIST_MASK_CONDITION_PREFIX + mask for mask in WRIST_MASKS)
"""``wrist_mask_left``, ``wrist_mask_right``, ``wrist_mask_both``. Any other condition but ``none`` is a
counterfactual pose (an intervention named after it)."""

# --- episode outcomes ---------------------------------------------------------------------------------------

POLICY_FAULTS = ("nan_action", "bad_shape", "policy_error")
"""Statuses that record the policy's own behaviour (a non-finite target, a wrong-shape chunk, an exception it
raised): deterministic given the episode's seed, so a resume keeps them."""
INFRASTRUCTURE_FAULTS = ("timeout", "connection_lost", "worker_crashed")
"""Statuses of faults around the policy: a query that took longer than its timeout (usually a remote server),
a lost connection to a server, a worker process that died (exit, signal, OOM kill). They say nothing about
the policy's behaviour."""
RETRIED_BY_DEFAULT = ("timeout", "connection_lost")
"""Faults a resume re-runs without being asked: they usually pass (a server came back). A ``worker_crashed``
episode is re-run only with ``--retry-failed``: a crash usually reproduces (a policy that exits, a segfault),
and re-running it on every resume would only repeat it."""
OK = "ok"
"""The status of an episode that ran to its end (success or not): the only status that is scored."""
INFEASIBLE_POSE = "infeasible_pose"
STATUSES = (OK, *POLICY_FAULTS, *INFRASTRUCTURE_FAULTS, INFEASIBLE_POSE)
"""Episode status; anything but ``ok`` is excluded from scores and counted."""
STAGES = ("reach", "transport", "release", "lift", "done")
"""Task stages in order; an episode's ``stage`` is the furthest reached (``done``: the apple rests on the
plate and the arm is lifted)."""
OUT_OF_REACH = "out_of_reach"
"""Why an episode ended early (its ``early_end``): after the decision window the apple rests on the table beyond
every arm's reach, so neither its success nor any label can change any more (``handprior.sim.labels``)."""
EARLY_END_REASONS = (OUT_OF_REACH,)
"""Every reason an episode may end before its last step although it neither succeeded nor dropped the apple."""

# --- verdicts of the report's findings (rules: handprior.report.verdicts) -------------------------------

SUPPORTED = "supported"
"""The paper's effect, in its direction, significant after the family's Holm correction."""
CONTRADICTED = "contradicted"
"""Significant after correction, against the paper's direction."""
ABSENT = "absent"
"""Not significant, and the 90 % interval lies inside ± the finding's margin (equivalence)."""
INCONCLUSIVE = "inconclusive"
"""None of the others: the sample cannot tell."""
NOT_TESTABLE = "not_testable"
"""The design could not have shown the effect: the bias a hand-rate finding is to change is not there at its base
pose (its precondition failed); says the base rate and why, and never counts as absence."""
MEASURED = "measured"
"""Descriptive only, no test."""
VERDICTS = (SUPPORTED, CONTRADICTED, ABSENT, INCONCLUSIVE, NOT_TESTABLE, MEASURED)
CLAIMS = (SUPPORTED, CONTRADICTED)
"""The verdicts that claim an effect."""

# --- checkpoint files -----------------------------------------------------------------------------------

MIXTURE_FILE = "mixture.json"
"""A built-in checkpoint's training mixture (written by training, read by the report's Table II)."""

# --- training composition (the paper's Table II) ------------------------------------------------------------

TABLE2_CONFIGURATIONS = ("A1", "A2", "B1", "B2", "B3", "C1", "C2", "D", "E")
"""The IDs of the paper's nine training configurations, in Table II order (their mixtures:
``handprior.training.configs``; the report's composition section and findings compare them by these IDs)."""

SEED_MARK = "@seed"
"""A replicated recipe's checkpoint is ``<recipe>@seed<s>`` (``diversified_W@seed0``; the demo stores it in
``policies/<recipe>/seed<s>``): the demo names its checkpoints so and the calibration simulates them so."""
