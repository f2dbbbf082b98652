"""The 28-D joint layout of the Unitree G1 with Dex3-1 hands, and its left↔right mirror.

The layout follows Unitree's G1-Dex3 LeRobot convention (``observation.state`` and ``action`` are both
28 absolute joint positions in radians)::

    0:7    left arm    shoulder_pitch, shoulder_roll, shoulder_yaw, elbow, wrist_roll, wrist_pitch, wrist_yaw
    7:14   right arm   same order
    14:21  left hand   thumb_0, thumb_1, thumb_2, middle_0, middle_1, index_0, index_1
    21:28  right hand  thumb_0, thumb_1, thumb_2, index_0, index_1, middle_0, middle_1

The right hand lists index before middle. Everything that depends on the robot model (limits, the mirror)
is read from the MuJoCo model by :func:`load_embodiment`; the static layout needs no model.

Short names follow the paper: zero-based within an arm, ``R3`` is right-arm index 3 (``right_elbow_joint``),
``L0`` is ``left_shoulder_pitch_joint``. Hand joints have short names ``LH0``…``LH6`` / ``RH0``…``RH6``.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np

from handprior.errors import UnknownNameError
from handprior.vocabulary import SIDES, Side

Group = Literal["arm", "hand"]

DOF = 28
GROUPS: tuple[Group, Group] = ("arm", "hand")

ARM_JOINTS = (
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_roll",
    "wrist_pitch",
    "wrist_yaw",
)
LEFT_HAND_JOINTS = ("thumb_0", "thumb_1", "thumb_2", "middle_0", "middle_1", "index_0", "index_1")
RIGHT_HAND_JOINTS = ("thumb_0", "thumb_1", "thumb_2", "index_0", "index_1", "middle_0", "middle_1")

JOINT_NAMES: tuple[str, ...] = (
    tuple(f"left_{j}_joint" for j in ARM_JOINTS)
    + tuple(f"right_{j}_joint" for j in ARM_JOINTS)
    + tuple(f"left_hand_{j}_joint" for j in LEFT_HAND_JOINTS)
    + tuple(f"right_hand_{j}_joint" for j in RIGHT_HAND_JOINTS)
)
"""MuJoCo joint names of the 28 dimensions, in layout order."""

ARM_MIRROR_SIGNS = np.array([1, -1, -1, 1, -1, 1, -1])
"""Signs taking one arm's 7 joint values onto the other arm's mirror image (pitch joints keep their sign);
the model-derived :meth:`Embodiment.mirror` agrees (tested)."""

DEFAULT_LEFT_ARM = (0.0, 0.12, 0.0, -0.2, 0.0, 0.0, 0.0)
"""Left arm of the default pose: arm relaxed by the body, elbow bent ~100°, forearm forward above the table."""


def _default_pose() -> np.ndarray:
    # The right arm is the mirror of the left (roll/yaw joints flip sign); hands open (all finger joints 0).
    left = np.array(DEFAULT_LEFT_ARM)
    right = left * ARM_MIRROR_SIGNS
    return np.concatenate([left, right, np.zeros(14)])


DEFAULT_POSE: np.ndarray = _default_pose()
"""The documented ``default`` start pose that ``reset()`` uses without a pose, radians, layout order."""

_GROUP_SLICES: dict[tuple[Side, Group], slice] = {
    ("left", "arm"): slice(0, 7),
    ("right", "arm"): slice(7, 14),
    ("left", "hand"): slice(14, 21),
    ("right", "hand"): slice(21, 28),
}


def group_slice(side: Side, group: Group) -> slice:
    """Slice of the 28-D vector holding ``side``'s ``group`` (7 joints each)."""
    return _GROUP_SLICES[(side, group)]


def group_indices(side: Side, group: Group) -> np.ndarray:
    """Indices of ``side``'s ``group`` in the 28-D vector."""
    s = group_slice(side, group)
    return np.arange(s.start, s.stop)


ARM_INDICES = np.concatenate([group_indices(side, "arm") for side in SIDES])
"""The 14 arm joints' indices in the 28-D vector, left arm then right (the PCA's, the swaps' and the
sensitivity's joint set)."""


def short_name(index: int) -> str:
    """The paper's zero-based short name of dimension ``index`` (``10`` → ``"R3"``, ``16`` → ``"LH2"``)."""
    for (side, group), s in _GROUP_SLICES.items():
        if s.start <= index < s.stop:
            return ("L" if side == "left" else "R") + ("H" if group == "hand" else "") + str(index - s.start)
    raise IndexError(f"joint index {index} outside 0..{DOF - 1}")


_SHORT = re.compile(r"^(?P<side>[LR])(?:_?ARM,?)?(?P<hand>H)?_?(?P<idx>\d)$", re.IGNORECASE)


def joint_index(name: str) -> int:
    """Index of a joint given by model name (``right_elbow_joint``) or short name (``R3``, ``LH2``).

    Raises ``KeyError`` naming the unknown joint.
    """
    if name in JOINT_NAMES:
        return JOINT_NAMES.index(name)
    m = _SHORT.match(name.strip())
    if m and int(m["idx"]) < 7:
        side: Side = "left" if m["side"].upper() == "L" else "right"
        group: Group = "hand" if m["hand"] else "arm"
        return group_slice(side, group).start + int(m["idx"])
    raise UnknownNameError(
        f"unknown joint {name!r}: use a model name such as 'right_elbow_joint' or a short name such as 'R3'"
    )


@dataclass(frozen=True)
class Embodiment:
    """Model-derived facts about the 28 joints.

    Attributes:
        lower, upper: joint limits in radians, layout order, read from the model.
        mirror_perm: ``mirror(q)[i] = mirror_sign[i] * q[mirror_perm[i]]``.
        mirror_sign: +1 or −1 per dimension, derived from the joint axes.
    """

    lower: np.ndarray
    upper: np.ndarray
    mirror_perm: np.ndarray
    mirror_sign: np.ndarray

    LIMIT_TOLERANCE = 1e-6
    """Joint-limit checks are inclusive with this tolerance (radians): a hand joint at 0 is legal."""

    def clip(self, q: np.ndarray) -> np.ndarray:
        """``q`` clipped to the joint limits."""
        return np.clip(q, self.lower, self.upper)

    def limit_violations(self, q: np.ndarray) -> list[str]:
        """Human-readable messages, one per joint of ``q`` outside its limits (empty when within)."""
        q = np.asarray(q, dtype=float)
        tol = self.LIMIT_TOLERANCE
        out = []
        for i in np.flatnonzero((q < self.lower - tol) | (q > self.upper + tol)):
            out.append(
                f"{JOINT_NAMES[i]} ({short_name(i)}) = {q[i]:.4f} rad is outside "
                f"[{self.lower[i]:.4f}, {self.upper[i]:.4f}]"
            )
        return out

    def mirror(self, q: np.ndarray) -> np.ndarray:
        """The left↔right mirror image of one or more 28-D vectors (last axis).

        Reflecting the robot across its sagittal (x–z) plane maps each left joint onto its right twin.
        Joints whose world axis is perpendicular to that plane (pitch) keep their sign; roll and yaw
        joints and the Dex3 finger joints flip; the right hand's index/middle reorder is applied.
        """
        q = np.asarray(q)
        return q[..., self.mirror_perm] * self.mirror_sign


def embodiment_from_model(model) -> Embodiment:
    """Read limits and derive the mirror from a compiled ``mujoco.MjModel`` holding the 28 joints.

    The mirror pairs ``left_*`` with ``right_*`` and checks the pairing against the geometry at the
    model's reference configuration: joint anchors must be mirror images across y = 0. The sign comes from
    the axes: an angular (axial) vector ω reflects to −Mω with M = diag(1, −1, 1), so the right twin's axis
    equal to −Mω_left keeps the sign and its opposite flips it. Limits are checked for consistency too.
    """
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    ids = []
    for name in JOINT_NAMES:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"the model has no joint {name!r}")
        ids.append(jid)
    ids = np.array(ids)
    lower = model.jnt_range[ids, 0].astype(float).copy()
    upper = model.jnt_range[ids, 1].astype(float).copy()

    reflect = np.diag([1.0, -1.0, 1.0])
    perm = np.empty(DOF, dtype=int)
    sign = np.empty(DOF)
    for i, name in enumerate(JOINT_NAMES):
        twin = name.replace("left_", "right_", 1) if name.startswith("left_") else name.replace("right_", "left_", 1)
        k = JOINT_NAMES.index(twin)
        anchor_i, anchor_k = data.xanchor[ids[i]], data.xanchor[ids[k]]
        if not np.allclose(reflect @ anchor_i, anchor_k, atol=2e-3):
            raise ValueError(f"{name} and {twin} are not mirror images in the model (anchors {anchor_i}, {anchor_k})")
        mirrored_axis = -reflect @ data.xaxis[ids[i]]
        dot = float(mirrored_axis @ data.xaxis[ids[k]])
        if abs(abs(dot) - 1.0) > 1e-3:
            raise ValueError(f"{name} and {twin} have axes that do not mirror (dot {dot:.3f})")
        s = 1.0 if dot > 0 else -1.0
        lo, hi = (lower[i], upper[i]) if s > 0 else (-upper[i], -lower[i])
        if not (np.isclose(lo, lower[k], atol=1e-4) and np.isclose(hi, upper[k], atol=1e-4)):
            raise ValueError(f"mirrored limits of {name} do not match {twin}")
        # mirror(q)[k] = s * q[i]
        perm[k] = i
        sign[k] = s
    return Embodiment(lower=lower, upper=upper, mirror_perm=perm, mirror_sign=sign)


@functools.lru_cache(maxsize=1)
def load_embodiment() -> Embodiment:
    """The embodiment of Menagerie's ``unitree_g1/g1_with_hands.xml`` (kinematics only, no meshes)."""
    from handprior.menagerie import robot_spec

    spec = robot_spec()
    for geom in [g for g in spec.geoms if g.type == mujoco_geom_mesh()]:
        spec.delete(geom)
    for mesh in list(spec.meshes):
        spec.delete(mesh)
    return embodiment_from_model(spec.compile())


def mujoco_geom_mesh():
    import mujoco

    return mujoco.mjtGeom.mjGEOM_MESH
