"""The scripted expert: reach, grasp, lift, carry to the plate, release and lift the arm, with either hand.

A closed-loop policy in the :class:`~handprior.policies.base.Policy` contract. At every query it reads the
measured joint state ``agent_pos`` and the privileged apple centre ``environment_state`` (the only privileged
input), advances a phase machine, and plans the next ``chunk`` control steps with mink differential IK on the
scene's kinematics: a frame task on the active hand's grasp site, a posture task towards the default pose, and
every other joint (the idle arm, all fingers) frozen. Fingers follow scripted open/close profiles.

Phases (the grasp site is the point between palm and fingers, see :mod:`handprior.sim.scene`):

``rise``      straight up to :data:`CLEAR_HEIGHT` above the apple, if the hand starts lower (so it cannot
              sweep through the apple); a hand that starts within :data:`NEAR_APPLE` of the apple (a start pose
              can put a finger on the jittered apple) also backs away from it horizontally and moves at
              :data:`SLOW_SPEED`, so it frees itself without flicking the light apple off the table
``approach``  to a pre-grasp point above and behind the apple, palm tilted :data:`PALM_TILT_DEG` down
``descend``   to the grasp point at the apple
``close``     Dex3 closure, arm still
``lift``      straight up
``carry``     to above the plate, keeping the site-to-apple offset measured at the grasp
``lower``     until the apple is just above the plate
``open``      fingers open
``retreat``   the arm rises clear of the apple
``hold``      stay

Hand choice: the hand on the apple's side; for an apple at the centre (|y| < 2 cm), the hand whose grasp site
is nearer to it at the start (the right hand on a tie); ``hand="left"|"right"`` overrides both, and a
``hand_rule`` (a function of the start pose and the apple centre) replaces them per episode — the controls with a
known hand prior (:mod:`handprior.policies.controls`) are the expert with such a rule.

``variation`` (0 = clean) turns on seeded teleoperation-like behaviour for stand-in "real" demonstrations:
slower and uneven speeds, a detour through a random via-point, hesitation before closing, and small joint
noise on the targets.
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass, field
from typing import Callable

import mink
import mujoco
import numpy as np

from handprior import CONTROL_HZ
from handprior.embodiment import DEFAULT_POSE, DOF, group_slice
from handprior.sim.scene import (
    APPLE_RADIUS,
    PLATE_HALF_HEIGHT,
    PLATE_XY,
    TABLE_TOP,
    SceneConfig,
    build_spec,
    subtree_collision_geoms,
)

PALM_TILT_DEG = 40.0
"""Fingers point this many degrees below horizontal while grasping (0° or 20° misses the apple)."""
CENTER_BAND = 0.02
"""An apple within this many metres of y = 0 counts as centred for the hand rule."""
SPEED = 0.30
"""Grasp-site speed along free-space segments, m/s."""
SLOW_SPEED = 0.12
"""Grasp-site speed near the apple and the plate, m/s."""
PRE_GRASP_OFFSET = np.array([-0.03, 0.0, 0.09])
"""Pre-grasp point relative to the apple centre, metres: (along the hand's heading, sideways, up)."""
GRASP_OFFSET = np.array([-0.005, 0.0, 0.012])
"""Grasp-site target relative to the apple centre at the grasp, metres, in the same heading frame."""
LIFT_HEIGHT = 0.12
RELEASE_CLEARANCE = 0.012
"""Height of the apple's bottom above the plate surface when the hand opens, metres."""
RETREAT_HEIGHT = 0.16

CLOSED_HAND = {
    "left": np.array([0.0, 0.9, 1.2, -1.1, -1.0, -1.1, -1.0]),
    "right": np.array([0.0, -0.9, -1.2, 1.1, 1.0, 1.1, 1.0]),
}
"""Dex3-1 finger targets of a power grasp on a 7 cm sphere, hand-joint order of the layout."""

MAX_YAW = np.deg2rad(50.0)
"""The fingers' heading is kept within ±this of straight ahead."""
ROTATION_RATE = np.deg2rad(120.0)
"""Fastest change of the hand's orientation target, rad/s."""

IDLE_CLEARANCE = 0.12
"""An idle hand whose grasp site is within this many metres (x–y) of the apple or the plate is parked."""
PARK_ROLL = 0.45
"""Outward shoulder-roll offset, radians, that swings a parked idle arm clear of the workspace."""
PARK_STEPS = 15

CLEAR_HEIGHT = 0.14
"""Before approaching, the grasp site first rises to this height above the apple centre if it is lower."""
NEAR_APPLE = 0.02
"""A hand whose collision geoms start within this many metres of the apple's surface frees itself carefully."""
BACK_OFF = 0.04
"""Horizontal distance, metres, a hand that starts near the apple backs away from it while rising."""

PHASES = ("rise", "approach", "descend", "close", "lift", "carry", "lower", "open", "retreat", "hold")
PHASE_STEPS = {"close": 12, "open": 8}
"""Fixed durations (control steps) of the phases that do not move the arm; the fingers ramp between open
(all finger joints 0) and :data:`CLOSED_HAND` over this many steps."""
PHASE_TIMEOUT = 60
"""A moving phase ends after this many control steps even if its target is not reached."""


HandRule = Callable[[np.ndarray, np.ndarray], str]
"""A per-episode hand choice: (start joint state q (28,), apple centre (3,)) → ``"left"`` or ``"right"``."""


def apple_side(apple_position: np.ndarray) -> str | None:
    """The hand on the apple's side, ``None`` for an apple within :data:`CENTER_BAND` of y = 0."""
    y = float(apple_position[1])
    if y > CENTER_BAND:
        return "left"
    if y < -CENTER_BAND:
        return "right"
    return None


def choose_hand(apple_position: np.ndarray, left_site: np.ndarray, right_site: np.ndarray) -> str:
    """The default hand rule (see the module docstring)."""
    side = apple_side(apple_position)
    if side is not None:
        return side
    d_left = np.linalg.norm(left_site - apple_position)
    d_right = np.linalg.norm(right_site - apple_position)
    return "left" if d_left < d_right else "right"


def grasp_orientation(side: str, yaw: float, tilt_deg: float = PALM_TILT_DEG) -> np.ndarray:
    """World rotation of ``side``'s wrist-yaw frame when grasping: palm down, fingers tilted down.

    ``yaw`` (radians, about +z) is the fingers' heading; in the wrist-yaw frame +x runs along the fingers and
    the palm faces −y (left hand) / +y (right hand).
    """
    th = np.deg2rad(tilt_deg)
    fingers = np.array([np.cos(th) * np.cos(yaw), np.cos(th) * np.sin(yaw), -np.sin(th)])
    palm_normal = np.array([0.0, 0.0, -1.0]) - fingers * (-fingers[2])
    palm_normal /= np.linalg.norm(palm_normal)
    y_axis = -palm_normal if side == "left" else palm_normal
    return np.column_stack([fingers, y_axis, np.cross(fingers, y_axis)])


@dataclass
class _Plan:
    hand: str
    phase: str = "rise"
    phase_step: int = 0
    segment_start: np.ndarray | None = None
    target: np.ndarray | None = None
    apple_offset: np.ndarray | None = None
    via_point: np.ndarray | None = None
    speed_scale: float = 1.0
    hesitation: int = 0
    near_apple: bool = False
    finger: np.ndarray = field(default_factory=lambda: np.zeros(7))
    target_yaw: float = 0.0
    start_rotation: np.ndarray | None = None
    rotation: np.ndarray | None = None
    idle_start: np.ndarray | None = None
    idle_goal: np.ndarray | None = None
    step: int = 0


def planner_model():
    """A fresh copy (the expert moves its apple body) of the planner's model: the scene in which the apple stays
    as a fixed, non-colliding body moved to the observed apple centre at each query, so the planner can measure
    the hand's clearance from it; without its free joint, q is the robot's alone. Compiled once per process, and
    stored in the scene cache (:mod:`handprior.sim.scene_cache`) like the scene."""
    return copy.deepcopy(_planner_model())


@functools.lru_cache(maxsize=1)
def _planner_model():
    from handprior.sim.scene_cache import load_or_compile

    def compile_planner():
        spec = build_spec(SceneConfig())
        spec.delete(spec.joint("apple_joint"))
        apple_geom = spec.geom("apple")
        apple_geom.contype = apple_geom.conaffinity = 0
        return spec.compile()

    return load_or_compile(SceneConfig(), compile_planner, variant=("sim/expert.py",))


class ScriptedExpert:
    """See the module docstring.

    Args:
        hand: ``"left"``, ``"right"`` or ``None`` (the default hand rule).
        hand_rule: with ``hand=None``, chooses the hand of each episode from its start pose and apple centre
            instead of the default rule; it must return ``"left"`` or ``"right"``.
        chunk: rows of each returned action chunk (control steps planned per query).
        variation: 0 for the clean expert; up to 1 for teleoperation-like variation.
        seed: seeds the variation (each ``reset`` draws new variation from this stream).
    """

    name = "scripted"
    cameras: tuple[str, ...] = ()
    """It plans from the privileged apple position and the joint state: nothing needs rendering for it."""

    # What an auxiliary task (handprior.sim.tasks) changes; these defaults are PickApple's.
    phases: tuple[str, ...] = PHASES
    gripping_phases: tuple[str, ...] = ("close", "lift", "carry", "lower")
    """Phases in which the fingers close towards :attr:`closed_hand` (open in every other phase)."""
    closed_hand: dict[str, np.ndarray] = CLOSED_HAND
    palm_tilt_deg: float = PALM_TILT_DEG
    pre_grasp_offset: np.ndarray = PRE_GRASP_OFFSET
    grasp_offset: np.ndarray = GRASP_OFFSET
    lift_height: float = LIFT_HEIGHT
    place_xy: tuple[float, float] = PLATE_XY
    """Where ``carry`` takes the object (x, y), world frame, metres."""
    release_z: float = TABLE_TOP + 2 * PLATE_HALF_HEIGHT + APPLE_RADIUS + RELEASE_CLEARANCE
    """Height of the object centre when ``lower`` ends and the hand opens, metres."""

    def __init__(self, hand: str | None = None, chunk: int = 8, variation: float = 0.0, seed: int = 0,
                 hand_rule: HandRule | None = None) -> None:
        if hand not in (None, "left", "right"):
            raise ValueError(f"hand must be 'left', 'right' or None, got {hand!r}")
        self.hand = hand
        self.hand_rule = hand_rule
        self.chunk = int(chunk)
        self.variation = float(variation)
        self._seed = int(seed)
        self._rng = np.random.default_rng(seed)
        self.model = planner_model()
        self._apple_body = self.model.body("apple").id
        self._apple_geom = self.model.geom("apple").id
        self._config = mink.Configuration(self.model)
        self._qadr = np.array([self.model.joint(n).qposadr[0] for n in _joint_names()])
        self._dadr = np.array([self.model.joint(n).dofadr[0] for n in _joint_names()])
        jnt = [self.model.joint(n).id for n in _joint_names()]
        self._lower, self._upper = self.model.jnt_range[jnt, 0], self.model.jnt_range[jnt, 1]
        self._shoulder_xy = {}
        data = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, data)
        for side in ("left", "right"):
            self._shoulder_xy[side] = data.xpos[self.model.body(f"{side}_shoulder_pitch_link").id][:2].copy()
        self._site = {s: self.model.site(f"{s}_grasp_site").id for s in ("left", "right")}
        self._hand_geoms = {s: sorted(subtree_collision_geoms(self.model, f"{s}_wrist_roll_link")) for s in ("left", "right")}
        self._tasks = {
            s: mink.FrameTask(f"{s}_grasp_site", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
            for s in ("left", "right")
        }
        self._posture = mink.PostureTask(self.model, cost=1e-2)
        self._limits = {side: [mink.ConfigurationLimit(self.model), self._collision_limit(side)] for side in ("left", "right")}
        self._freeze: dict[str, mink.DofFreezingTask] = {}
        for side in ("left", "right"):
            active = set(self._dadr[group_slice(side, "arm")].tolist())
            frozen = [d for d in range(self.model.nv) if d not in active]
            self._freeze[side] = mink.DofFreezingTask(self.model, dof_indices=frozen)
        self._plan: _Plan | None = None
        self._start_pose: np.ndarray | None = None

    @classmethod
    def from_spec(cls, spec, **context) -> "ScriptedExpert":
        """Build from a ``scripted[?hand=left&variation=0.5]`` policy spec."""
        options = dict(getattr(spec, "options", {}) or {})
        return cls(
            hand=options.get("hand"),
            chunk=int(options.get("chunk", context.get("chunk", 8))),
            variation=float(options.get("variation", 0.0)),
            seed=int(options.get("seed", context.get("seed", 0))),
        )

    def provenance(self) -> dict:
        return {"kind": "scripted", "hand": self.hand or "auto", "variation": self.variation}

    def _collision_limit(self, side: str) -> mink.CollisionAvoidanceLimit:
        """Keep the moving arm off the torso and off the idle arm's forearm and hand."""
        idle = "right" if side == "left" else "left"
        moving_arm = sorted(subtree_collision_geoms(self.model, f"{side}_shoulder_yaw_link"))
        moving_hand = self._hand_geoms[side]
        body = [g for g in range(self.model.ngeom) if self.model.geom_bodyid[g] in (
            self.model.body("torso_link").id, self.model.body("pelvis").id) and self.model.geom_contype[g]]
        idle_forearm = sorted(subtree_collision_geoms(self.model, f"{idle}_elbow_link"))
        return mink.CollisionAvoidanceLimit(
            self.model,
            geom_pairs=[(moving_arm, body), (moving_hand, idle_forearm)],
            minimum_distance_from_collisions=0.01,
            collision_detection_distance=0.05,
        )

    # -- policy contract -----------------------------------------------------------------------------------

    @property
    def chosen_hand(self) -> str | None:
        """The hand this episode uses (known after the first ``act``)."""
        return self._plan.hand if self._plan else None

    @property
    def phase(self) -> str | None:
        """The current phase (see the module docstring)."""
        return self._plan.phase if self._plan else None

    def reset(self, seed: int | None = None) -> None:
        """Start an episode; the variation is drawn from (the expert's seed, ``seed``) when ``seed`` is given."""
        self._plan = None
        self._start_pose = None
        if seed is not None:
            self._rng = np.random.default_rng([self._seed, seed])

    def act(self, observation) -> np.ndarray:
        q = np.asarray(observation["agent_pos"], dtype=float)
        apple = np.asarray(observation["environment_state"], dtype=float)
        if self._plan is None:
            self._begin(q, apple)
        rows = []
        q_plan = q.copy()
        for _ in range(self.chunk):
            q_plan = self._advance(q_plan, apple)
            rows.append(q_plan)
        chunk = np.array(rows)
        if self.variation > 0:
            chunk += self._rng.normal(0.0, 0.004 * self.variation, chunk.shape) * _arm_mask()
        return chunk

    # -- planning ------------------------------------------------------------------------------------------

    def _site_position(self, q: np.ndarray, side: str) -> np.ndarray:
        data = self._config.data
        data.qpos[self._qadr] = q
        mujoco.mj_kinematics(self.model, data)
        return data.site_xpos[self._site[side]].copy()

    def _apple_clearance(self, q: np.ndarray, side: str, apple: np.ndarray) -> float:
        """Smallest distance, metres, between ``side``'s hand collision geoms and the apple's surface."""
        self.model.body_pos[self._apple_body] = apple
        self._site_position(q, side)  # forward kinematics with the apple moved
        return min(
            mujoco.mj_geomDistance(self.model, self._config.data, g, self._apple_geom, NEAR_APPLE * 4, None)
            for g in self._hand_geoms[side]
        )

    def _begin(self, q: np.ndarray, apple: np.ndarray) -> None:
        self._start_pose = q.copy()
        hand = self.hand or self._rule_hand(q, apple)
        plan = _Plan(hand=hand, near_apple=self._apple_clearance(q, hand, apple) < NEAR_APPLE)
        plan.finger = q[group_slice(hand, "hand")].copy()
        if self.variation > 0:
            v = self.variation
            plan.speed_scale = float(self._rng.uniform(1.0 - 0.45 * v, 1.0))
            plan.hesitation = int(self._rng.integers(0, int(1 + 8 * v)))
            plan.via_point = self._rng.uniform([-0.03, -0.05, 0.0], [0.03, 0.05, 0.06]) * v
        self._site_position(q, hand)
        plan.start_rotation = self._config.data.site_xmat[self._site[hand]].reshape(3, 3).copy()
        plan.rotation = plan.start_rotation
        self._plan = plan
        self._plan_idle_arm(q, apple)
        self._start_phase("rise", q, apple)

    def _rule_hand(self, q: np.ndarray, apple: np.ndarray) -> str:
        if self.hand_rule is None:
            return choose_hand(apple, self._site_position(q, "left"), self._site_position(q, "right"))
        hand = self.hand_rule(q.copy(), apple.copy())
        if hand not in ("left", "right"):
            raise ValueError(f"the hand rule returned {hand!r}; it must return 'left' or 'right'")
        return hand

    def _plan_idle_arm(self, q: np.ndarray, apple: np.ndarray) -> None:
        """Hold the idle arm where it starts, or park it outward if its hand is in the way."""
        plan = self._plan
        idle = "right" if plan.hand == "left" else "left"
        arm = group_slice(idle, "arm")
        plan.idle_start = q[arm].copy()
        plan.idle_goal = q[arm].copy()
        site_xy = self._site_position(q, idle)[:2]
        near_apple = np.linalg.norm(site_xy - apple[:2]) < IDLE_CLEARANCE
        near_plate = np.linalg.norm(site_xy - np.asarray(self.place_xy)) < IDLE_CLEARANCE
        if near_apple or near_plate:
            roll = arm.start + 1
            outward = PARK_ROLL if idle == "left" else -PARK_ROLL
            plan.idle_goal[1] = np.clip(q[roll] + outward, self._lower[roll], self._upper[roll])

    def _phase_target(self, phase: str, q: np.ndarray, apple: np.ndarray) -> np.ndarray | None:
        plan = self._plan
        site = self._site_position(q, plan.hand)
        if phase == "rise":
            target = np.array([site[0], site[1], max(site[2], apple[2] + CLEAR_HEIGHT)])
            if plan.near_apple:
                away = np.r_[site[:2] - apple[:2], 0.0]
                target += BACK_OFF * away / max(float(np.linalg.norm(away)), 1e-9)
            return target
        if phase == "approach":
            return apple + self._heading_frame(plan.target_yaw) @ self.pre_grasp_offset
        if phase == "descend":
            return apple + self._heading_frame(plan.target_yaw) @ self.grasp_offset
        if phase == "lift":
            return site + np.array([0.0, 0.0, self.lift_height])
        if phase == "carry":
            above = np.array([self.place_xy[0], self.place_xy[1], site[2]]) - np.r_[plan.apple_offset[:2], 0.0]
            return above
        if phase == "lower":
            return np.array([site[0], site[1], self.release_z - plan.apple_offset[2]])
        if phase == "retreat":
            return site + np.array([-0.04, 0.0, RETREAT_HEIGHT])
        return None

    def _start_phase(self, phase: str, q: np.ndarray, apple: np.ndarray) -> None:
        plan = self._plan
        plan.phase, plan.phase_step = phase, 0
        if phase == "lift":
            plan.apple_offset = apple - self._site_position(q, plan.hand)
        if phase in ("rise", "carry"):
            goal = apple if phase == "rise" else np.array([self.place_xy[0], self.place_xy[1], 0.0])
            plan.target_yaw = self._heading(plan.hand, goal)
        plan.segment_start = self._site_position(q, plan.hand)
        plan.target = self._phase_target(phase, q, apple)

    @staticmethod
    def _heading_frame(yaw: float) -> np.ndarray:
        """Rotation about +z taking (along heading, sideways, up) offsets into the world frame."""
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def _heading(self, side: str, point: np.ndarray) -> float:
        """Heading from ``side``'s shoulder to ``point`` (x–y), clamped to ±MAX_YAW."""
        dx, dy = point[:2] - self._shoulder_xy[side]
        return float(np.clip(np.arctan2(dy, dx), -MAX_YAW, MAX_YAW))

    def _speed(self) -> float:
        slow = self._plan.phase in ("descend", "lower") or (self._plan.phase == "rise" and self._plan.near_apple)
        return (SLOW_SPEED if slow else SPEED) * self._plan.speed_scale

    def _advance(self, q: np.ndarray, apple: np.ndarray) -> np.ndarray:
        """One control step of the plan from (planned) state ``q``; returns the next 28-D target."""
        plan = self._plan
        plan.phase_step += 1
        plan.step += 1
        side = plan.hand
        q_next = q.copy()
        fingers = group_slice(side, "hand")

        # The hand keeps its start orientation while rising, then turns (rate-limited) to the grasp orientation.
        desired = plan.start_rotation if plan.phase == "rise" else grasp_orientation(side, plan.target_yaw, self.palm_tilt_deg)
        plan.rotation = _turn_towards(plan.rotation, desired, ROTATION_RATE / CONTROL_HZ)
        if plan.phase == "approach" and plan.via_point is not None and plan.phase_step == 1:
            plan.target = plan.target + plan.via_point
        moving = plan.target is not None
        if moving:
            site = self._site_position(q, side)
            step = self._speed() / CONTROL_HZ
            delta = plan.target - site
            dist = float(np.linalg.norm(delta))
            waypoint = plan.target if dist <= step else site + delta * (step / dist)
            q_next = self._ik_step(q, side, waypoint, plan.rotation)
            reached = dist <= 0.006
            if reached or plan.phase_step >= PHASE_TIMEOUT:
                if plan.phase == "approach" and plan.via_point is not None:
                    plan.via_point = None
                    plan.target = apple + self._heading_frame(plan.target_yaw) @ self.pre_grasp_offset
                else:
                    self._next_phase(q_next, apple)
        else:
            duration = PHASE_STEPS.get(plan.phase, 0) + (plan.hesitation if plan.phase == "close" else 0)
            if plan.phase != "hold" and plan.phase_step >= duration:
                self._next_phase(q_next, apple)
        closing = plan.phase in self.gripping_phases
        goal = self.closed_hand[side] if closing else np.zeros(7)
        rate = np.abs(self.closed_hand[side]) / PHASE_STEPS["open" if not closing else "close"]
        plan.finger = plan.finger + np.clip(goal - plan.finger, -rate, rate)
        q_next[fingers] = plan.finger
        other = "right" if side == "left" else "left"
        blend = min(1.0, plan.step / PARK_STEPS)
        q_next[group_slice(other, "arm")] = plan.idle_start + blend * (plan.idle_goal - plan.idle_start)
        q_next[group_slice(other, "hand")] = self._start_pose[group_slice(other, "hand")]
        return q_next

    def _next_phase(self, q: np.ndarray, apple: np.ndarray) -> None:
        phase = self.phases[min(self.phases.index(self._plan.phase) + 1, len(self.phases) - 1)]
        self._start_phase(phase, q, apple)

    def _ik_step(self, q: np.ndarray, side: str, waypoint: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        data = self._config.data
        # float32 observations can sit a hair outside a limit, which would make the limit constraints infeasible.
        data.qpos[self._qadr] = np.clip(q, self._lower, self._upper)
        self._config.update(data.qpos)
        task = self._tasks[side]
        task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rotation), waypoint))
        # Regularise towards the default pose, not the start pose: greedy IK from a folded start pose
        # otherwise runs into joint limits.
        posture = data.qpos.copy()
        posture[self._qadr] = DEFAULT_POSE
        self._posture.set_target(posture)
        dt = 1.0 / CONTROL_HZ
        velocity = mink.solve_ik(
            self._config,
            [task, self._posture],
            dt,
            "daqp",
            damping=1e-3,
            limits=self._limits[side],
            constraints=[self._freeze[side]],
        )
        self._config.integrate_inplace(velocity, dt)
        return self._config.q[self._qadr].copy()


def _turn_towards(current: np.ndarray, desired: np.ndarray, max_angle: float) -> np.ndarray:
    """``current`` rotated towards ``desired`` by at most ``max_angle`` radians (rotation matrices)."""
    relative = mink.SO3.from_matrix(current.T @ desired).log()
    angle = float(np.linalg.norm(relative))
    if angle <= max_angle:
        return desired
    return current @ mink.SO3.exp(relative * (max_angle / angle)).as_matrix()


def _joint_names():
    from handprior.embodiment import JOINT_NAMES

    return JOINT_NAMES


def _arm_mask() -> np.ndarray:
    mask = np.zeros(DOF)
    mask[:14] = 1.0
    return mask
