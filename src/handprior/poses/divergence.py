"""Pose maths of the joint swaps: per-joint divergence between two poses, its ranking, copying joints.

Pure functions over 28-D joint vectors; the swap interventions built from them (which joints, the control, the
extension until feasible, names and provenance) are :mod:`handprior.interventions.pose_swap`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from handprior.embodiment import group_indices
from handprior.vocabulary import SIDES, Side

SAME = 1e-9
"""Joints whose values differ by at most this (radians) count as equal: swapping them changes nothing."""


def divergence(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| per joint, radians."""
    return np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))


def most_divergent_arm(a: np.ndarray, b: np.ndarray) -> Side:
    """The arm whose joints differ most in total (the right arm on a tie)."""
    d = divergence(a, b)
    totals = {side: float(d[group_indices(side, "arm")].sum()) for side in SIDES}
    return "left" if totals["left"] > totals["right"] else "right"


def ranked(a: np.ndarray, b: np.ndarray, joints: Sequence[int], descending: bool = True) -> list[int]:
    """``joints`` that differ between ``a`` and ``b``, ordered by divergence (ties by index)."""
    d = divergence(a, b)
    differing = [int(j) for j in joints if d[j] > SAME]
    return sorted(differing, key=lambda j: (-d[j] if descending else d[j], j))


def swapped(base: np.ndarray, source: np.ndarray, joints: Sequence[int]) -> np.ndarray:
    """``base`` with the values of ``joints`` taken from ``source``."""
    out = np.asarray(base, dtype=float).copy()
    idx = list(joints)
    out[idx] = np.asarray(source, dtype=float)[idx]
    return out
