"""Behaviour rates per group of episodes, with Wilson 95 % intervals.

Binary per-episode labels are float arrays: 1.0 / 0.0, NaN where the source lacks the label (such episodes
leave the denominator). Hands are the strings of :data:`~handprior.vocabulary.HAND_LABELS`; apple locations
those of :data:`~handprior.vocabulary.APPLE_LOCATIONS`. ``group`` is an integer per episode (e.g. a cell);
every function returns one :class:`Rate` per group.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handprior.vocabulary import HAND_ATTEMPTS, HAND_LABELS, LATERAL_LOCATIONS

Z_95 = 1.959963984540054
"""Standard-normal quantile of 0.975."""


@dataclass(frozen=True)
class Rate:
    """k successes out of n trials (arrays or scalars).

    Attributes:
        k: successes.
        n: trials.
    """

    k: np.ndarray
    n: np.ndarray

    @property
    def value(self) -> np.ndarray:
        """k / n; NaN where n = 0."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.asarray(self.k, dtype=np.float64) / self.n

    @property
    def ci95(self) -> tuple[np.ndarray, np.ndarray]:
        """Wilson 95 % interval (lo, hi)."""
        return wilson_interval(self.k, self.n)

    def __getitem__(self, index) -> Rate:
        return Rate(k=np.asarray(self.k)[index], n=np.asarray(self.n)[index])

    def as_json(self) -> dict:
        """A scalar rate as JSON: k, n, k/n and the Wilson 95 % interval (rate and interval ``None`` when n = 0)."""
        if not int(self.n):
            return {"k": int(self.k), "n": 0, "rate": None, "ci95": None}
        lo, hi = self.ci95
        return {"k": int(self.k), "n": int(self.n), "rate": float(self.value), "ci95": [float(lo), float(hi)]}

    def sum(self, members: np.ndarray) -> Rate:
        """Pool the groups selected by ``members`` (boolean or index array) into one rate."""
        return Rate(k=np.asarray(self.k)[members].sum(), n=np.asarray(self.n)[members].sum())


def wilson_interval(k, n, z: float = Z_95) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval for a binomial proportion p̂ = k/n.

    centre = (p̂ + z²/2n) / (1 + z²/n), half-width = z sqrt(p̂(1−p̂)/n + z²/4n²) / (1 + z²/n); NaN where n = 0.
    """
    k = np.asarray(k, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        denominator = 1 + z * z / n
        centre = (p + z * z / (2 * n)) / denominator
        half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    # The bounds contain p̂ exactly (rounding can put p̂ = 1 a hair above the upper bound).
    return np.clip(np.minimum(centre - half, p), 0.0, 1.0), np.clip(np.maximum(centre + half, p), 0.0, 1.0)


def grouped_rate(outcome: np.ndarray, eligible: np.ndarray, group: np.ndarray, n_groups: int) -> Rate:
    """Per group: k = Σ outcome, n = number of eligible episodes whose outcome is known (not NaN)."""
    outcome = np.asarray(outcome, dtype=np.float64)
    keep = np.asarray(eligible, dtype=bool) & np.isfinite(outcome)
    group = np.asarray(group)[keep]
    k = np.bincount(group, weights=outcome[keep], minlength=n_groups).round().astype(np.int64)
    return Rate(k=k, n=np.bincount(group, minlength=n_groups))


def success_rate(success: np.ndarray, group: np.ndarray, n_groups: int) -> Rate:
    """Task success (grasp → transport → release on the plate → arm lifted) over episodes that report it."""
    return grouped_rate(success, np.ones(len(success), dtype=bool), group, n_groups)


def hand_attempt_rate(
    hand: np.ndarray, location: np.ndarray, *, hand_side: str, apple_side: str, group: np.ndarray, n_groups: int
) -> Rate:
    """Rate of ``hand_side``-hand attempts on episodes with the apple at ``apple_side``.

    The paper's intervention tables use the right-hand rate on left-target episodes and the left-hand rate on
    right-target episodes. The denominator is the episodes at ``apple_side`` in which some hand attempted
    (``hand`` is ``left``, ``right`` or ``bimanual``; not ``none``, not unknown).
    """
    hand = np.asarray(hand)
    attempted = np.isin(hand, HAND_ATTEMPTS)
    outcome = (hand == hand_side).astype(np.float64)
    return grouped_rate(outcome, attempted & (np.asarray(location) == apple_side), group, n_groups)


def wrong_hand_rate(wrong_hand: np.ndarray, location: np.ndarray, group: np.ndarray, n_groups: int) -> Rate:
    """Wrong-hand crossing: the attempting hand is contralateral to the apple, over left/right-target episodes."""
    lateral = np.isin(np.asarray(location), LATERAL_LOCATIONS)
    return grouped_rate(wrong_hand, lateral, group, n_groups)


def bimanual_indecision_rate(indecision: np.ndarray, group: np.ndarray, n_groups: int) -> Rate:
    """Both hands approached within the decision window and neither committed, over episodes that report it."""
    return grouped_rate(indecision, np.ones(len(indecision), dtype=bool), group, n_groups)


def contralateral_hand(hand: np.ndarray, location: np.ndarray) -> np.ndarray:
    """The wrong-hand label derived from ``hand`` and the apple side, for sources that only record the hand.

    1.0 when a single hand attempted on the side opposite a left/right apple, 0.0 when the hand is known and not
    contralateral, NaN when the hand is unknown (empty string or missing) or the apple is at the centre.
    """
    hand = np.asarray(hand)
    location = np.asarray(location)
    crossed = ((hand == "right") & (location == "left")) | ((hand == "left") & (location == "right"))
    known = np.isin(hand, HAND_LABELS) & np.isin(location, LATERAL_LOCATIONS)
    return np.where(known, crossed.astype(np.float64), np.nan)
