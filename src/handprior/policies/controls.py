"""Controls with a known hand prior: the scripted expert with a hand rule written down in advance.

They answer "could the swap test see a prior if there were one?": a policy whose hand choice is known, run
through the same ``eval`` + ``report`` as any other, must come out as its rule says. Each is a ``python:`` policy::

    --policy ctl_r35=python:handprior.policies.controls:KeyedHandPrior
    --policy ctl_r35_soft=python:handprior.policies.controls:KeyedHandPrior?strength=0.8
    --policy ctl_r06=python:handprior.policies.controls:KeyedHandPrior?joints=R0,R6
    --policy ctl_apple=python:handprior.policies.controls:AppleOnly

:class:`KeyedHandPrior` takes the right hand when the start pose's ``joints`` lie within :data:`NEAR_REFERENCE`
of the reference pose's (``teleop_default`` by default; with probability ``strength``, drawn per episode from its
seed), and otherwise the hand on the apple's side (the right hand for a centred apple). Keyed on R3,R5 it is the prior the
paper found; keyed on R0,R6 — which differ between teleop_default and right_sim by only 0.087 and 0.039 rad — it is
a prior that the paper's control swap moves and its R3,R5 swap does not. :class:`AppleOnly` looks at the apple
alone (left apple → left hand, else the right hand), so no start pose changes its hand.

Options arrive as the strings of the policy spec. The reference pose is read from a pose file (``poses=PATH``,
default: the shipped 17-pose set, which ``handprior poses build`` writes). The scripted expert is imported when a
control is built, inside the worker (this module imports nothing from ``sim``).
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import numpy as np

from handprior.errors import InputError
from handprior.embodiment import joint_index
from handprior.policies.base import SCRIPTED_EXPERT_MODULE

NEAR_REFERENCE = 0.05
"""Radians: the start's keyed joints count as the reference pose's when their Euclidean distance to the
reference's values is at most this. Below teleop_default's 0.095 rad from right_sim on R0,R6 (so the R0,R6 control
swap moves a start out), far below its 1.9 rad on R3,R5, and far above the float32 rounding of the observed joint
state at the pose itself."""
REFERENCE_POSE = "teleop_default"
"""The pose whose start configuration the keyed prior recognises."""
DEFAULT_JOINTS = "R3,R5"
"""The keyed joints of the paper's causal handle."""
SHIPPED_POSES = Path(__file__).resolve().parents[1] / "poses" / "default_poses.json"
"""The shipped pose set (``handprior poses build`` with no arguments writes it)."""
_SEED_SALT = 2807
"""Separates a soft control's hand draws from every other stream seeded by the episode seed."""


def reference_values(pose: str = REFERENCE_POSE, poses: str | Path = SHIPPED_POSES) -> np.ndarray:
    """The 28 values of ``pose`` in a ``handprior.poses/1`` file; ``ValueError`` naming the file or pose."""
    document = json.loads(Path(poses).read_text())
    for entry in document.get("poses", []):
        if entry.get("name") == pose:
            return np.asarray(entry["values"], dtype=float)
    raise InputError(f"{poses}: no pose named {pose!r}")


def _scripted_expert(hand_rule, **options):
    expert = importlib.import_module(SCRIPTED_EXPERT_MODULE)
    return expert.ScriptedExpert(hand_rule=hand_rule, **options), expert.apple_side


class _ControlBase:
    """The expert with a hand rule; ``act``/``reset`` are the expert's, the hand comes from :meth:`choose`."""

    cameras: tuple[str, ...] = ()
    """Like the expert it wraps, it plans from the joint state and the apple centre: nothing is rendered."""

    def __init__(self, chunk: str | int = 8) -> None:
        self._expert, self._apple_side = _scripted_expert(self.choose, chunk=int(chunk))
        self._rng = np.random.default_rng(_SEED_SALT)

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng([_SEED_SALT, 0 if seed is None else int(seed)])
        self._expert.reset(seed=seed)

    def act(self, observation) -> np.ndarray:
        return self._expert.act(observation)

    @property
    def chosen_hand(self) -> str | None:
        """The hand of the current episode (after its first ``act``)."""
        return self._expert.chosen_hand

    def choose(self, q: np.ndarray, apple: np.ndarray) -> str:
        """The episode's hand from its start ``q`` and apple centre: each control's rule."""
        raise NotImplementedError(f"{type(self).__name__} defines no hand rule")


class KeyedHandPrior(_ControlBase):
    """Right hand when the start's ``joints`` are near the reference pose's (see the module docstring).

    Args:
        joints: comma-separated joint names (short ``R3`` or model names) the rule looks at.
        strength: probability of the right hand at a start near the reference (1 = hard rule).
        reference: the pose name in ``poses``.
        poses: pose file holding the reference (default: the shipped set).
        tolerance: radians, Euclidean over ``joints`` (default :data:`NEAR_REFERENCE`).
        chunk: rows per action chunk, as the scripted expert's.
    """

    def __init__(self, joints: str = DEFAULT_JOINTS, strength: str | float = 1.0, reference: str = REFERENCE_POSE,
                 poses: str | Path = SHIPPED_POSES, tolerance: str | float = NEAR_REFERENCE,
                 chunk: str | int = 8) -> None:
        self.joints = tuple(j.strip() for j in str(joints).split(",") if j.strip())
        if not self.joints:
            raise InputError("joints: name at least one joint, e.g. joints=R3,R5")
        self._index = np.array([joint_index(j) for j in self.joints])
        self.strength = float(strength)
        if not 0.0 <= self.strength <= 1.0:
            raise InputError(f"strength must lie in [0, 1], got {strength!r}")
        self.tolerance = float(tolerance)
        self.reference = reference
        self._reference = reference_values(reference, poses)[self._index]
        super().__init__(chunk)

    def near_reference(self, q: np.ndarray) -> bool:
        """Whether the start ``q``'s keyed joints lie within the tolerance of the reference pose's."""
        return float(np.linalg.norm(np.asarray(q, dtype=float)[self._index] - self._reference)) <= self.tolerance

    def choose(self, q: np.ndarray, apple: np.ndarray) -> str:
        if self.near_reference(q) and self._rng.random() < self.strength:
            return "right"
        return self._apple_side(apple) or "right"

    def provenance(self) -> dict:
        return {"kind": "control", "rule": "right hand near the reference pose, else the apple side",
                "joints": list(self.joints), "reference": self.reference, "tolerance_rad": self.tolerance,
                "strength": self.strength}


class AppleOnly(_ControlBase):
    """A hand rule that looks only at the apple: the left hand for an apple on the left, else the right."""

    def choose(self, q: np.ndarray, apple: np.ndarray) -> str:
        return self._apple_side(apple) or "right"

    def provenance(self) -> dict:
        return {"kind": "control", "rule": "the apple side only (centre: right)"}
