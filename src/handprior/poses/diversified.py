"""The eight diversified start poses ``pose01``…``pose08`` (the paper's diversified P_sim design).

They vary arm height, wrist orientation and bilateral symmetry, each with the apple reachable on both sides.
Values are radians in the 28-D layout of :mod:`handprior.embodiment`; arms are given for the left side and
mirrored (shoulder roll/yaw and wrist roll/yaw flip sign) unless a pose is asymmetric by design.
"""

from __future__ import annotations

import numpy as np

from handprior.embodiment import ARM_MIRROR_SIGNS as _MIRROR_ARM

_LEFT_HALF_CLOSED = np.array([0.0, 0.4, 0.6, -0.5, -0.5, -0.5, -0.5])
"""A relaxed, half-closed Dex3 hand (left-hand joint order); the right hand is its mirror."""


def _arm(shoulder_pitch, shoulder_roll, shoulder_yaw, elbow, wrist_roll=0.0, wrist_pitch=0.0, wrist_yaw=0.0):
    return np.array([shoulder_pitch, shoulder_roll, shoulder_yaw, elbow, wrist_roll, wrist_pitch, wrist_yaw])


def _pose(left_arm, right_arm=None, half_closed_hands: bool = False) -> np.ndarray:
    right_arm = left_arm * _MIRROR_ARM if right_arm is None else right_arm
    left_hand = _LEFT_HALF_CLOSED if half_closed_hands else np.zeros(7)
    right_hand = -left_hand
    right_hand[0] = left_hand[0]  # thumb_0 keeps its sign under the mirror
    return np.concatenate([left_arm, right_arm, left_hand, right_hand])


_HIGH = _arm(-0.4, 0.15, 0.0, -0.6)
_LOW_TURNED = _arm(0.1, 0.2, 0.2, 0.0, 0.0, -0.4, 0.0)

DIVERSIFIED: dict[str, tuple[np.ndarray, str]] = {
    "pose01": (_pose(_arm(0.1, 0.15, 0.0, -0.1)), "low, symmetric, wrists neutral"),
    "pose02": (_pose(_HIGH), "high, symmetric, wrists neutral"),
    "pose03": (_pose(_arm(0.0, 0.12, 0.0, -0.2, 0.8, 0.3, 0.0)), "mid height, wrists rolled outward"),
    "pose04": (_pose(_arm(0.0, 0.15, 0.0, -0.3, 0.0, -0.8, 0.3), half_closed_hands=True), "mid height, wrists pitched down, hands half closed"),
    "pose05": (_pose(_HIGH, _LOW_TURNED * _MIRROR_ARM), "asymmetric: left arm high, right arm low and turned"),
    "pose06": (_pose(_LOW_TURNED, _HIGH * _MIRROR_ARM), "asymmetric: left arm low and turned, right arm high"),
    "pose07": (_pose(_arm(0.0, 0.45, 0.0, -0.3)), "mid height, arms wide"),
    "pose08": (_pose(_arm(-0.3, 0.1, 0.3, 0.3, 0.0, -0.3, 0.0), half_closed_hands=True), "forward and low, upper arms turned in, hands half closed"),
}
"""name → (28 values, description)."""


def diversified_poses() -> dict[str, np.ndarray]:
    """``pose01``…``pose08`` as name → 28-D array (fresh copies)."""
    return {name: values.copy() for name, (values, _) in DIVERSIFIED.items()}
