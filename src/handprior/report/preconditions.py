"""Preconditions of the hand-rate findings, and the behaviour that chooses their probe pose.

A swap or a same-side wrist mask is to *remove* a hand bias (the paper: right-hand use on left targets at
teleop_default, 7/8 → 0/4). Where that bias is not there, no outcome could support the claim, and "no change"
says nothing about the handle: such a finding is ``not_testable``, with the base rate, never ``absent``.

The rule: the bias hand's rate at the base pose — the rate on the *selection* episodes when the study names them
(independent of the confirmation episodes the test uses), else over both arms of the test's pairs (a sum that the
null's within-pair exchange leaves unchanged, so conditioning on it does not bias the test) — must have a lower
Wilson 95 % bound of at least :data:`BIAS_FLOOR`. The reverse swap is to *induce* the bias at the source pose, so
it also needs room there: the source's upper bound at most 1 − :data:`BIAS_FLOOR`.

Why 25 %: a complete suppression from a base rate r is a paired difference of −r; the exact McNemar power at the
demo's 20 confirmation pairs and α/2 (two swap policies) is 0.21 at r = 0.25 and 0.09 at r = 0.20
(``metrics.power.paired_power``), and 0.57 / 0.90 at 28 / 40 pairs for r = 0.25. Below the floor even the paper's
full effect would mostly go unseen; at a lower bound of 25 % the point rate is typically ≥ 40 % (power 0.75 at 20
pairs).

The probe pose is chosen by the same behaviour (:func:`choose_bias_pose`): the pose and hand with the largest
lower bound of a wrong-hand rate on the selection episodes — not the largest |H_prior|, which measures joint
activity and can lean without any hand leaning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handprior.metrics.cells import EpisodeLabels
from handprior.metrics.hand_modes import HAND_BIAS_FLOOR
from handprior.metrics.rates import wilson_interval
from handprior.report.analyses import MEASURES, hand_outcome, select

BIAS_FLOOR = HAND_BIAS_FLOOR
"""The bias hand's lower 95 % bound at the base pose below which a hand-rate finding is not testable (the same
threshold the hand-mode check uses for "no hand bias")."""
PAPER_MEASURE = "right_hand_left_target"
"""The paper's bias measure (ties go to it)."""


@dataclass(frozen=True)
class BiasRate:
    """The bias hand's rate of one policy at one pose: ``k`` of ``n`` eligible episodes, with its Wilson 95 %
    interval."""

    measure: str
    k: int
    n: int
    lower: float
    upper: float

    @property
    def rate(self) -> float:
        return self.k / self.n if self.n else float("nan")

    def text(self) -> str:
        hand, side = MEASURES[self.measure]
        if not self.n:
            return f"no {side}-target episode with a hand attempt"
        return (f"{hand}-hand rate on {side}-target episodes {self.k}/{self.n} = {100 * self.rate:.0f} % "
                f"(95 % interval {100 * self.lower:.0f}–{100 * self.upper:.0f} %)")


def bias_rate(labels: EpisodeLabels, chosen: np.ndarray, measure: str) -> BiasRate:
    """The rate of ``measure`` over the ``chosen`` episodes (eligible ones: a hand attempted on its side)."""
    eligible, outcome = hand_outcome(labels, measure)
    mask = chosen & eligible
    k, n = int(np.sum(outcome[mask])), int(np.sum(mask))
    lo, hi = (float(x) for x in wilson_interval(k, n)) if n else (0.0, 1.0)
    return BiasRate(measure, k, n, lo, hi)


def strongest_bias(labels: EpisodeLabels, chosen: np.ndarray) -> BiasRate:
    """Of the two wrong-hand measures, the one with the larger lower bound over ``chosen`` (ties: the paper's)."""
    rates = [bias_rate(labels, chosen, m) for m in (PAPER_MEASURE, *(m for m in MEASURES if m != PAPER_MEASURE))]
    return max(rates, key=lambda r: r.lower)


def base_reason(base: BiasRate, pose: str, where: str) -> str:
    """Why a finding whose bias is to be removed at ``pose`` is not testable ("" when it is)."""
    if base.n and base.lower >= BIAS_FLOOR:
        return ""
    return (f"at {pose}{where} the {base.text()}: its lower bound is below {100 * BIAS_FLOOR:.0f} %, so the bias "
            "this test is to remove is not there and no outcome could support the paper's claim")


def source_reason(source: BiasRate, pose: str, where: str) -> str:
    """Why a finding that is to induce the bias at ``pose`` is not testable ("" when it is)."""
    if source.n and source.upper <= 1 - BIAS_FLOOR:
        return ""
    return (f"at the source pose {pose}{where} the {source.text()}: its upper bound is above "
            f"{100 * (1 - BIAS_FLOOR):.0f} % (or nothing was measured), so there is no room to induce the bias")


def choose_bias_pose(labels: EpisodeLabels, policy: str, episodes: np.ndarray | None = None) -> tuple[str, BiasRate]:
    """The probe pose of ``policy`` by behaviour on the selection episodes (``episodes``: a mask, default all of
    the policy's full-observation episodes): the pose whose strongest wrong-hand rate has the largest lower bound
    (ties: the larger point rate, then the first name)."""
    base = select(labels, policy, None, "none") & (np.ones(len(labels.policy), bool) if episodes is None else episodes)
    poses = sorted(set(labels.pose[base].tolist()))
    if not poses:
        raise ValueError(f"no full-observation episodes of policy {policy!r} to choose a probe pose from")
    rates = {pose: strongest_bias(labels, base & (labels.pose == pose)) for pose in poses}
    pose = max(poses, key=lambda p: (rates[p].lower, np.nan_to_num(rates[p].rate)))
    return pose, rates[pose]
