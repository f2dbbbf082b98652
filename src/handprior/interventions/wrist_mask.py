"""Wrist-camera masks: zero-filled wrist images, as a gymnasium observation wrapper and as a pure function.

The paper's masking conditions replace the left, right or both wrist images with zeros while the policy still
receives the high camera and the state. Closed loop, a masked condition is its own set of rollouts
(:class:`WristMask` around the env); open loop, the runner applies :func:`mask_observation` to a copy of each
baseline observation to measure how the policy's representations move.
"""

from __future__ import annotations

from typing import Mapping

import gymnasium as gym
import numpy as np

from handprior.errors import InputError
from handprior.vocabulary import WRIST_MASK_CAMERAS


def mask_observation(observation: Mapping, mask: str) -> dict:
    """A copy of ``observation`` whose wrist images named by ``mask`` are all zeros (same shape and dtype)."""
    if mask not in WRIST_MASK_CAMERAS:
        raise InputError(f"unknown wrist mask {mask!r}: expected one of {', '.join(WRIST_MASK_CAMERAS)}")
    pixels = dict(observation.get("pixels", {}))
    for camera in WRIST_MASK_CAMERAS[mask]:
        if camera in pixels:
            pixels[camera] = np.zeros_like(pixels[camera])
    return {**observation, "pixels": pixels}


class WristMask(gym.ObservationWrapper):
    """Zero-fill the wrist images of every observation the wrapped env returns."""

    def __init__(self, env: gym.Env, mask: str):
        super().__init__(env)
        if mask not in WRIST_MASK_CAMERAS:
            raise InputError(f"unknown wrist mask {mask!r}: expected one of {', '.join(WRIST_MASK_CAMERAS)}")
        self.mask = mask

    def observation(self, observation):
        return mask_observation(observation, self.mask)
