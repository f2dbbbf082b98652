"""Early hand modes per group of episodes, the paper's hand rates on them, and what makes H (pure functions).

The early hand mode of an episode (``left``, ``right``, ``bimanual``, ``undecided``:
:data:`~handprior.vocabulary.HAND_MODES`; the simulator's labeller records it, docs/metrics.md "Early hand mode")
is which grasp site first moves towards the apple within the decision window. ``hand_mode`` arrays hold those
words, or anything else (``""``, ``unknown``) for an episode without one. ``group`` is an integer per episode
(e.g. a cell), as in :mod:`handprior.metrics.rates`.

- :func:`hand_mode_counts`: the unconditional four-category table per group and apple location, unknowns apart.
- :func:`paper_hand_rate`: the paper's rate — one hand's share among the episodes with a single-hand mode at one
  apple side — with the bimanual, undecided and unknown episodes it leaves out counted beside it.
- :func:`joint_contributions`: each joint's additive share of A_L^(T) and A_R^(T), from the same Δa, σ, ε and λ
  as :mod:`handprior.metrics.handprior_score`.
- :func:`h_sign_agreement` and :func:`activity_bias_without_hand_bias`: whether H's sign and the early hand mode
  tell the same story.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handprior.embodiment import DOF, GROUPS, group_slice
from handprior.metrics.handprior_score import (
    DEFAULT_EPS,
    DEFAULT_LAM,
    DecisionWindow,
    RaggedSteps,
    rms_magnitude,
    window_deltas,
)
from handprior.metrics.rates import Rate, grouped_rate, wilson_interval
from handprior.vocabulary import APPLE_LOCATIONS, HAND_MODE_BIMANUAL, HAND_MODE_UNDECIDED, HAND_MODES, SIDES

ACTIVITY_BIAS_MARGIN = 0.10
"""|H_prior| at or above which H names a bias hand: the margin of the report's ``residual_bias`` finding."""
HAND_BIAS_FLOOR = 0.25
"""The bias hand's early-mode rate on the other side's targets must reach this (Wilson 95 % upper bound) for the
behaviour to possibly carry the bias H shows; the issue's precondition threshold for a testable hand finding."""


@dataclass(frozen=True)
class HandModeCounts:
    """Episodes per group, apple location and early hand mode.

    Attributes:
        counts: (n_groups, 3, 4) in :data:`APPLE_LOCATIONS` × :data:`HAND_MODES` order.
        unknown: (n_groups, 3) episodes without a hand mode (not in ``counts``).
    """

    counts: np.ndarray
    unknown: np.ndarray


def hand_mode_counts(hand_mode: np.ndarray, location: np.ndarray, group: np.ndarray, n_groups: int) -> HandModeCounts:
    """The unconditional four-category table of every group (each episode counted once, whatever its outcome)."""
    hand_mode, location, group = np.asarray(hand_mode), np.asarray(location), np.asarray(group)
    counts = np.zeros((n_groups, len(APPLE_LOCATIONS), len(HAND_MODES)), dtype=np.int64)
    unknown = np.zeros((n_groups, len(APPLE_LOCATIONS)), dtype=np.int64)
    for i, place in enumerate(APPLE_LOCATIONS):
        at = location == place
        for k, mode in enumerate(HAND_MODES):
            counts[:, i, k] = np.bincount(group[at & (hand_mode == mode)], minlength=n_groups)
        unknown[:, i] = np.bincount(group[at & ~np.isin(hand_mode, HAND_MODES)], minlength=n_groups)
    return HandModeCounts(counts=counts, unknown=unknown)


@dataclass(frozen=True)
class PaperHandRate:
    """The paper's hand rate and the episodes it leaves out (arrays per group).

    Attributes:
        rate: k episodes whose early mode is the hand, of n with a single-hand mode (left or right).
        bimanual, undecided, unknown: episodes at that apple side outside the denominator.
    """

    rate: Rate
    bimanual: np.ndarray
    undecided: np.ndarray
    unknown: np.ndarray

    @property
    def left_out(self) -> np.ndarray:
        return self.bimanual + self.undecided + self.unknown


def paper_hand_rate(hand_mode: np.ndarray, location: np.ndarray, *, hand_side: str, apple_side: str,
                    group: np.ndarray, n_groups: int) -> PaperHandRate:
    """``hand_side``'s share of early modes on ``apple_side``-target episodes, among single-hand modes.

    The paper's Table III denominators (8, 4, 10, 9, 12, 7, 12 of ~10–12 runs) count only episodes with a clear
    attempt; here they are those whose early mode names one hand. The rest are counted, not dropped silently.
    """
    hand_mode, location, group = np.asarray(hand_mode), np.asarray(location), np.asarray(group)
    at = location == apple_side
    single = np.isin(hand_mode, SIDES)
    rate = grouped_rate((hand_mode == hand_side).astype(np.float64), at & single, group, n_groups)

    def count(mask: np.ndarray) -> np.ndarray:
        return np.bincount(group[at & mask], minlength=n_groups)

    return PaperHandRate(rate=rate, bimanual=count(hand_mode == HAND_MODE_BIMANUAL),
                         undecided=count(hand_mode == HAND_MODE_UNDECIDED), unknown=count(~np.isin(hand_mode, HAND_MODES)))


def joint_contributions(steps: RaggedSteps, sigma: np.ndarray, window: DecisionWindow,
                        lam: float = DEFAULT_LAM, eps: float = DEFAULT_EPS) -> np.ndarray:
    """(E, 28): joint j's additive share of its side's activity A_S^(T), per episode.

    With z_j = Δa_j / (σ_j + ε), M^G = sqrt(mean_{j∈G} z_j²) splits exactly as Σ_{j∈G} z_j² / (d_G M^G), so
    joint j of group G contributes w_G z_j² / (d_G M^G) at a step (w_arm = 1, w_hand = λ; nothing when M^G = 0)
    and the window mean of that. The 14 contributions of a side sum to :func:`side_activity`'s A_S (NaN rows for
    an episode with no step in the window).
    """
    deltas = window_deltas(steps, window)
    sigma = np.asarray(sigma, dtype=np.float64)
    magnitude = rms_magnitude(deltas.delta, sigma, eps)
    z_sq = np.square(deltas.delta / (sigma + eps))
    per_step = np.zeros_like(z_sq)
    for i, side in enumerate(SIDES):
        for k, group in enumerate(GROUPS):
            block = group_slice(side, group)
            m = magnitude[:, i, k]
            weight = (1.0 if group == "arm" else lam) / (block.stop - block.start)
            with np.errstate(invalid="ignore", divide="ignore"):
                per_step[:, block] = np.where(m[:, None] > 0, weight * z_sq[:, block] / m[:, None], 0.0)
    totals = np.zeros((steps.n_episodes, DOF))
    np.add.at(totals, deltas.episode, per_step)
    with np.errstate(invalid="ignore", divide="ignore"):
        return totals / deltas.counts[:, None]


def h_sign_agreement(h: np.ndarray, hand_mode: np.ndarray, group: np.ndarray, n_groups: int) -> Rate:
    """Per group: episodes whose H sign names the hand of their single-hand early mode (H > 0 and ``right``, or
    H < 0 and ``left``), of those with a single-hand mode and a finite, non-zero H."""
    h, hand_mode = np.asarray(h, dtype=np.float64), np.asarray(hand_mode)
    eligible = np.isin(hand_mode, SIDES) & np.isfinite(h) & (h != 0)
    agree = ((h > 0) & (hand_mode == "right")) | ((h < 0) & (hand_mode == "left"))
    return grouped_rate(agree.astype(np.float64), eligible, group, n_groups)


@dataclass(frozen=True)
class ActivityHandCheck:
    """H's bias hand at a pose against the early hand modes.

    Attributes:
        h_prior: the pose's H_prior.
        bias_hand: the hand H names (``right`` for H_prior > 0), or ``None`` when |H_prior| < the margin.
        rate: the bias hand's paper rate on the other side's targets (k, n).
        upper95: the rate's Wilson 95 % upper bound (NaN when n = 0).
        flagged: H names a bias hand and its upper bound lies below the floor: activity bias without a hand bias.
    """

    h_prior: float
    bias_hand: str | None
    rate: Rate
    upper95: float
    flagged: bool


def activity_bias_without_hand_bias(h_prior: float, hand_mode: np.ndarray, location: np.ndarray,
                                    margin: float = ACTIVITY_BIAS_MARGIN,
                                    floor: float = HAND_BIAS_FLOOR) -> ActivityHandCheck:
    """Whether a pose's H_prior shows a hand bias its early hand modes do not (one pose's episodes).

    H is unsigned joint activity: a policy that pulls one arm back towards its training range moves that arm
    whichever side the apple is on, and H_prior then leans to that side while the other hand takes its own apples.
    Flagged when |H_prior| ≥ ``margin`` and the bias hand's early-mode rate on the other side's targets (the
    paper's rate, single-hand modes) has a Wilson 95 % upper bound below ``floor``. With no such episode
    (n = 0) nothing can be said and the check is not flagged.
    """
    bias_hand = None if not np.isfinite(h_prior) or abs(h_prior) < margin else ("right" if h_prior > 0 else "left")
    other_side = {"right": "left", "left": "right", None: "left"}[bias_hand]
    measured = paper_hand_rate(hand_mode, location, hand_side=bias_hand or "right", apple_side=other_side,
                               group=np.zeros(len(np.asarray(hand_mode)), dtype=np.int64), n_groups=1).rate[0]
    upper = float(wilson_interval(measured.k, measured.n)[1]) if int(measured.n) else float("nan")
    flagged = bias_hand is not None and int(measured.n) > 0 and upper < floor
    return ActivityHandCheck(h_prior=float(h_prior), bias_hand=bias_hand, rate=measured, upper95=upper,
                             flagged=bool(flagged))
