"""The study's built-in demonstration designs, as data: what ``handprior collect`` runs for the paper's datasets.

DESIGN.md "The paper's study, mapped onto the built-in simulator":

``COUPLED`` (the pre-diversification P_sim, 306 episodes as in the paper)
    Two target-coupled nominal poses. ``left_sim`` (left arm raised forward towards the left apple region) with the
    apple left or centre and the **left** hand; ``right_sim`` (its mirror) with the apple right or centre and the
    **right** hand — the expert always uses the pose's own side, also for the centre, so pose and hand are coupled.
    Start poses are jittered per episode like teleoperated starts near a nominal posture: independent Gaussian noise
    of :data:`COUPLED_POSE_JITTER` = 0.30 rad std on each arm joint and half of it (0.15 rad) on each hand joint,
    clipped to the limits and redrawn while infeasible (≈ 20 % of draws). A third part, ``teleop_system_default``,
    holds the right-target demonstrations that started from the teleoperation system's default posture
    (:data:`TELEOP_SYSTEM_DEFAULT`: the right elbow flexed and the right wrist pitched back by about 1.5 and 1.6 rad
    more than in ``right_sim``, the other right-arm joints within 0.3 rad of it, jitter
    :data:`TELEOP_POSE_JITTER`): 12 of the dataset's 82 right-target episodes. The derived ``teleop_default`` is
    one of them (:func:`handprior.poses.derive.outlying_initial_state`) and ``right_sim`` the mean of all 82, so
    they differ by ≈ 1.3 / 1.4 rad on R3 / R5 and by < 0.39 rad on the other right-arm joints, as in the paper.
    The coupled design's derivation size is its full size: the shipped ``left_sim``, ``right_sim``,
    ``teleop_default`` and ``dataset_mean`` are those of the dataset the policies are trained on.
``DIVERSIFIED`` (the diversified P_sim, 304 episodes)
    ``pose01``…``pose08`` × apple left/right × 19, the hand chosen by the expert's default rule, no jitter (the
    paper's eight distinct start poses), so the first frames are the poses themselves.
``REAL`` (stand-in for the real-teleoperation P_real; high camera only)
    A start-pose distribution of its own: three nominal "teleop" start poses (:data:`REAL_START_POSES`: forearms
    raised, hands relaxed and half closed) jittered by :data:`REAL_POSE_JITTER` = 0.35 rad (0.175 rad on hands), the
    apple left/centre/right, the default hand rule, and the teleoperation-like expert (``variation`` 1.0: uneven
    speed, detours, hesitation, joint noise).

Each part of a design is one ``handprior collect`` call with fixed seeds. ``episodes`` is the full size (per pose ×
apple location, like ``collect --episodes``); ``derivation_episodes`` the small size whose first frames the shipped
default pose set is derived from (``handprior poses build --regenerate``). Collect derives each demonstration's
seed from (part seed, pose, location, k), so a derivation-size dataset holds exactly the first k cells of the full
one: teleop_default, left_real and right_real (first episodes) are the same in both; the means differ by sampling.

Values are radians in the 28-D layout of :mod:`handprior.embodiment`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from handprior.data.v21 import ALL_CAMERAS, HIGH_CAMERAS
from handprior.embodiment import ARM_MIRROR_SIGNS as _ARM_MIRROR
from handprior.embodiment import DEFAULT_POSE
from handprior.poses.diversified import diversified_poses

Size = Literal["full", "derivation"]

COUPLED_POSE_JITTER = 0.30
"""Std of the per-episode start-pose jitter of the coupled design, radians, on arm joints (half on hand joints)."""
TELEOP_POSE_JITTER = 0.02
"""Std of the start-pose jitter, radians, of the demonstrations started from the teleoperation default posture."""
REAL_POSE_JITTER = 0.35
"""Std of the per-episode start-pose jitter of the stand-in real design, radians, on arm joints (half on hands)."""
REAL_VARIATION = 1.0
"""The scripted expert's teleoperation-like variation for the stand-in real design (0 = clean)."""

_HAND_MIRROR = np.array([1, -1, -1, -1, -1, -1, -1])
"""Sign pattern mirroring a hand whose middle and index joints share values (so the index/middle reorder is moot)."""


def _mirror(q: np.ndarray) -> np.ndarray:
    # Model-free mirror, valid for the poses below (each hand has equal middle and index values); a test checks it
    # against Embodiment.mirror.
    arms = np.concatenate([q[7:14] * _ARM_MIRROR, q[0:7] * _ARM_MIRROR])
    hands = np.concatenate([q[21:28] * _HAND_MIRROR, q[14:21] * _HAND_MIRROR])
    return np.concatenate([arms, hands])


def _right_sim_nominal() -> np.ndarray:
    q = DEFAULT_POSE.copy()
    # Idle left arm: relaxed, a little outward, forearm raised, clear of the table and the torso under jitter.
    q[0:7] = [0.0, 0.4, 0.0, -0.6, 0.0, 0.0, 0.0]
    # Active right arm: upper arm raised forward and out, wrist pitched down: the hand leads towards the right apple.
    q[7:14] = [-0.5, -0.35, 0.0, 0.0, 0.0, -0.2, 0.0]
    return q


RIGHT_SIM_NOMINAL: np.ndarray = _right_sim_nominal()
"""Nominal ``right_sim`` collection pose: right arm raised forward towards the right apple region, hands open."""
LEFT_SIM_NOMINAL: np.ndarray = _mirror(RIGHT_SIM_NOMINAL)
"""Nominal ``left_sim`` collection pose: the mirror image of :data:`RIGHT_SIM_NOMINAL`."""

TELEOP_RIGHT_ARM_OFFSET = np.array([0.05, -0.3, 0.2, 1.49, 0.3, 1.62, 0.05])
"""The teleoperation default posture's right arm minus :data:`RIGHT_SIM_NOMINAL`'s (R0…R6, radians): the elbow
(R3) flexed and the wrist pitched back (R5) much further, the shoulder roll and yaw and the wrist roll a little,
the shoulder pitch (R0) and wrist yaw (R6) hardly. Feasible at every apple location; the expert succeeds from it."""


def _teleop_system_default() -> np.ndarray:
    q = RIGHT_SIM_NOMINAL.copy()
    q[7:14] += TELEOP_RIGHT_ARM_OFFSET
    return q


TELEOP_SYSTEM_DEFAULT: np.ndarray = _teleop_system_default()
"""The teleoperation system's default posture, from which some right-target coupled demonstrations started."""

_RELAXED_LEFT_HAND = np.array([0.0, 0.3, 0.4, -0.3, -0.3, -0.3, -0.3])
"""A relaxed, slightly closed Dex3 hand (left-hand joint order), as an operator's hand rests between episodes."""


def _real_pose(left_arm, right_arm_as_left=None) -> np.ndarray:
    left_arm = np.asarray(left_arm, dtype=float)
    right_as_left = left_arm if right_arm_as_left is None else np.asarray(right_arm_as_left, dtype=float)
    return np.concatenate(
        [left_arm, right_as_left * _ARM_MIRROR, _RELAXED_LEFT_HAND, _RELAXED_LEFT_HAND * _HAND_MIRROR]
    )


REAL_START_POSES: dict[str, np.ndarray] = {
    "real_ready": _real_pose([-0.2, 0.35, -0.1, -0.5, 0.2, -0.2, 0.0]),
    "real_raised": _real_pose([-0.3, 0.45, 0.0, -0.7, 0.0, 0.0, 0.0]),
    "real_asymmetric": _real_pose([-0.3, 0.45, 0.0, -0.7, 0.0, 0.0, 0.0], [-0.15, 0.3, 0.1, -0.3, -0.2, -0.3, 0.0]),
}
"""Nominal start poses of the stand-in real design: forearms raised in front of the body, hands half closed."""


@dataclass(frozen=True)
class DemonstrationPart:
    """One ``handprior collect`` call of a design.

    Attributes:
        name: the part's name; also its sub-directory under the design's directory.
        poses: nominal start poses, name → 28 values (radians, layout order).
        locations: apple locations, each collected with every pose.
        episodes: full size, episodes per pose × location.
        derivation_episodes: small size for deriving the default pose set, episodes per pose × location.
        seed: collect's base seed.
        hand: ``"auto"`` (the expert's default rule) or the hand used for every episode.
        pose_jitter: start-pose jitter std, radians, on arm joints (half on hand joints).
        variation: the expert's teleoperation-like variation (0 = clean).
    """

    name: str
    poses: dict[str, tuple[float, ...]]
    locations: tuple[str, ...]
    episodes: int
    derivation_episodes: int
    seed: int
    hand: str = "auto"
    pose_jitter: float = 0.0
    variation: float = 0.0

    def num_episodes(self, size: Size = "full") -> int:
        per_combination = self.episodes if size == "full" else self.derivation_episodes
        return per_combination * len(self.poses) * len(self.locations)


@dataclass(frozen=True)
class DemonstrationDesign:
    """A built-in demonstration dataset: its parts and the paper's camera set for it (``high`` or ``high,wrist``)."""

    name: str
    parts: tuple[DemonstrationPart, ...]
    cameras: str

    def num_episodes(self, size: Size = "full") -> int:
        return sum(part.num_episodes(size) for part in self.parts)

    def part_dirs(self, root: str | Path) -> dict[str, Path]:
        """Part name → its dataset directory, ``root/<design>/<part>``."""
        return {part.name: Path(root) / self.name / part.name for part in self.parts}


def _as_tuples(poses: dict[str, np.ndarray]) -> dict[str, tuple[float, ...]]:
    return {name: tuple(float(v) for v in values) for name, values in poses.items()}


COUPLED = DemonstrationDesign(
    name="coupled",
    cameras=ALL_CAMERAS,
    parts=(
        # 77 × 2 + 70 × 2 + 12 = 306 episodes, the paper's size; 70 + 12 = 82 right-target episodes.
        DemonstrationPart(
            name="left_sim", poses=_as_tuples({"left_sim": LEFT_SIM_NOMINAL}), locations=("left", "center"),
            episodes=77, derivation_episodes=77, seed=6100, hand="left", pose_jitter=COUPLED_POSE_JITTER,
        ),
        DemonstrationPart(
            name="right_sim", poses=_as_tuples({"right_sim": RIGHT_SIM_NOMINAL}), locations=("right", "center"),
            episodes=70, derivation_episodes=70, seed=6200, hand="right", pose_jitter=COUPLED_POSE_JITTER,
        ),
        DemonstrationPart(
            name="teleop_system_default", poses=_as_tuples({"teleop_system_default": TELEOP_SYSTEM_DEFAULT}),
            locations=("right",), episodes=12, derivation_episodes=12, seed=6150, hand="right",
            pose_jitter=TELEOP_POSE_JITTER,
        ),
    ),
)

DIVERSIFIED = DemonstrationDesign(
    name="diversified",
    cameras=ALL_CAMERAS,
    parts=(
        DemonstrationPart(
            name="diversified", poses=_as_tuples(diversified_poses()), locations=("left", "right"),
            episodes=19, derivation_episodes=1, seed=6300,
        ),
    ),
)

REAL = DemonstrationDesign(
    name="real",
    cameras=HIGH_CAMERAS,
    parts=(
        DemonstrationPart(
            name="real", poses=_as_tuples(REAL_START_POSES), locations=("left", "center", "right"),
            episodes=24, derivation_episodes=2, seed=6400, pose_jitter=REAL_POSE_JITTER, variation=REAL_VARIATION,
        ),
    ),
)

DESIGNS: dict[str, DemonstrationDesign] = {d.name: d for d in (COUPLED, DIVERSIFIED, REAL)}
"""The built-in designs by name."""
