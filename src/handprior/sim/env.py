"""``handprior/G1PickApple-v0``: the G1-Dex3 PickApple task as a gymnasium environment; with ``task=NAME``
(``handprior/G1<NAME>-v0``) any task of :mod:`handprior.sim.tasks` in the same scene conventions.

Action: 28 absolute joint-position targets (radians, layout of :mod:`handprior.embodiment`) held for one
control step (1/:data:`~handprior.CONTROL_HZ` s), clipped to the joint limits.

Observation (LeRobot's gym convention)::

    {"agent_pos": float32[28],            # joint positions q_t, radians (may pass the soft joint limits)
     "pixels": {camera: uint8[H, W, 3]},  # rendered cameras; empty on steps that do not render
     "environment_state": float32[3]}     # privileged apple centre (world, metres): for scripted policies only

``render_every`` decides which steps render: 1 renders every step; k renders the reset observation and every
k-th step after it (a runner that queries its policy every k steps renders only at the queries); 0 never.

``reset(seed=..., options={"pose": 28 floats or a pose name, "apple_location": "left"|"center"|"right"})``
puts the robot exactly at the pose (qpos and position targets; a short settle) and reports
``info["pose_error"]`` (max |q − pose|, radians). ``options["cameras"]`` (a subset of ``cameras``) renders only
those cameras until the next reset — a policy that reads one camera need not pay for three (a 64 px camera is
≈ 3.5 ms of llvmpipe rendering, more than a control step's physics); every camera renders the same image either way. An infeasible pose raises
:class:`~handprior.sim.feasibility.InfeasiblePoseError` naming the joint or the bodies.

``info`` after each step: ``is_success``, ``stage``, ``apple_contact`` per hand; when the episode ends
(terminated or truncated), ``info["episode_label"]`` holds the :class:`~handprior.sim.labels.EpisodeLabel`.
The episode terminates on success or when the apple falls off the table; it is truncated after
``max_episode_steps``. With ``end_impossible=True`` it also terminates once success has become impossible and
no label can change any more (:attr:`~handprior.sim.labels.Labeller.settled`: after the decision window, the
apple rests on the table beyond every arm's reach); ``info["early_end"]`` then names the reason
(:data:`~handprior.vocabulary.OUT_OF_REACH`), and the episode's label is the one it would have had at its last
step. In an auxiliary task "the apple" is the task's object (its slot in the scene), the
plate its target, and ``env.task`` its instruction.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import gymnasium as gym
import mujoco
import numpy as np

from handprior import CONTROL_HZ, IMAGE_SIZE, MAX_EPISODE_STEPS
from handprior.errors import InputError, UnknownNameError
from handprior.embodiment import DEFAULT_POSE, DOF, embodiment_from_model
from handprior.sim.camera_render import CameraRenderer
from handprior.sim.feasibility import InfeasiblePoseError, pose_problems
from handprior.sim.labels import APPROACH_RADIUS, INDECISION_WINDOW, LIFT_HEIGHT, Labeller, StepFacts
from handprior.sim.reach import arm_reach
from handprior.sim.scene import (
    TABLE_CENTER_XY,
    TABLE_HALF_SIZE,
    TABLE_TOP,
    SceneConfig,
    build_model,
    scene_index,
)
from handprior.vocabulary import APPLE_LOCATIONS, CAMERAS, HIGH_CAMERA, OUT_OF_REACH, SIDES
from handprior.sim.tasks import TARGET_TASK, TASKS, get_task

TASK = TASKS[TARGET_TASK].instruction
"""PickApple's language instruction."""
SETTLE_STEPS = 10
"""Physics steps after placing the robot and apple at reset, so contacts are established."""
STILL_SPEED = 0.01
"""m/s: an apple whose centre speed plus spin times radius is below this counts as still. Rolling friction
(0.002 m on a 3.5 cm sphere) stops such an apple within a millimetre."""
TRAVEL_MARGIN = 0.02
"""Metres a still apple is assumed able to move, added to every reach bound of the isolation test (20 times the
distance it could roll)."""
REST_TOLERANCE = 0.005
"""Metres the apple's centre may sit above or below its resting height and still rest on the table top."""


class PickAppleEnv(gym.Env):
    """See the module docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(
        self,
        cameras: Sequence[str] = CAMERAS,
        image_size: tuple[int, int] = IMAGE_SIZE,
        render_every: int = 1,
        apple_jitter: float = 0.0,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        poses: Mapping[str, Sequence[float]] | None = None,
        decision_window: int = INDECISION_WINDOW,
        render_mode: str | None = None,
        task: str = TARGET_TASK,
        end_impossible: bool = False,
    ) -> None:
        unknown = [c for c in cameras if c not in CAMERAS]
        if unknown:
            raise InputError(f"unknown camera(s) {unknown}: available {list(CAMERAS)}")
        self.cameras = tuple(cameras)
        self.image_size = tuple(image_size)
        self.render_every = int(render_every)
        self.apple_jitter = float(apple_jitter)
        self.max_episode_steps = int(max_episode_steps)
        self.decision_window = int(decision_window)
        self.end_impossible = bool(end_impossible)
        self.render_mode = render_mode
        self.poses = {"default": DEFAULT_POSE, **{k: np.asarray(v, float) for k, v in (poses or {}).items()}}
        self.task_definition = get_task(task)
        self.task = self.task_definition.instruction
        scene_task = None if self.task_definition.name == TARGET_TASK else self.task_definition.name
        self._goal = self.task_definition.new_goal()
        # What the labeller's facts compare against (PickApple: the plate and the apple's resting height).
        self._target_xy = self.task_definition.target_xy
        self._target_radius = self.task_definition.target_radius
        self._lifted_z = self.task_definition.object_rest_z + LIFT_HEIGHT
        self._off_table_z = TABLE_TOP - self.task_definition.object_half_height

        self.model = build_model(SceneConfig(image_size=self.image_size, task=scene_task))
        self.data = mujoco.MjData(self.model)
        self.index = scene_index(self.model)
        self.embodiment = embodiment_from_model(self.model)
        self.substeps = int(round(1.0 / (CONTROL_HZ * self.model.opt.timestep)))
        self._reach = arm_reach(self.model)
        body = self.model.body_geomadr[self.index.apple_body], self.model.body_geomnum[self.index.apple_body]
        self._object_radius = max(
            float(np.linalg.norm(self.model.geom_pos[g]) + self.model.geom_rbound[g] + self.model.geom_margin[g])
            for g in range(body[0], body[0] + body[1])
        )
        self._renderer: CameraRenderer | None = None
        self._rendered = self.cameras

        h, w = self.image_size
        self.action_space = gym.spaces.Box(self.embodiment.lower, self.embodiment.upper, dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                # Unbounded: the joint limits are soft (MuJoCo constraints), and targets that jump between limits
                # drive q past them — by up to 0.5 rad under gymnasium's random actions (its env checker found it).
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (DOF,), dtype=np.float32),
                "pixels": gym.spaces.Dict(
                    {c: gym.spaces.Box(0, 255, (h, w, 3), dtype=np.uint8) for c in self.cameras}
                ),
                "environment_state": gym.spaces.Box(-np.inf, np.inf, (3,), dtype=np.float32),
            }
        )
        self._t = 0
        self._labeller: Labeller | None = None
        self.apple_location = "center"
        self.pose = DEFAULT_POSE.copy()

    # -- gymnasium API -------------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        location = options.get("apple_location", "center")
        if location not in APPLE_LOCATIONS:
            raise InputError(f"unknown apple_location {location!r}: expected one of {', '.join(APPLE_LOCATIONS)}")
        if location not in self.task_definition.locations:
            raise InputError(
                f"task {self.task_definition.name} starts only at {', '.join(self.task_definition.locations)}, "
                f"not at apple_location {location!r}"
            )
        rendered = tuple(options.get("cameras", self.cameras))
        if any(c not in self.cameras for c in rendered):
            raise InputError(f"cameras {list(rendered)}: this env renders only {list(self.cameras)}")
        pose = self.resolve_pose(options.get("pose", "default"))
        problems = pose_problems(self.model, self.index, pose, location, self.embodiment, self.task_definition)
        if problems:
            raise InfeasiblePoseError("infeasible start pose: " + "; ".join(problems))

        self.apple_location = location
        self.pose = pose
        self._rendered = rendered
        apple = self.task_definition.object_position(location, self.np_random, self.apple_jitter)
        mujoco.mj_resetData(self.model, self.data)
        self._place(pose, apple)
        for _ in range(SETTLE_STEPS):
            mujoco.mj_step(self.model, self.data)
        # The settle lets the apple's contacts form; the robot is put back exactly at the pose.
        self.data.qpos[self.index.qpos] = pose
        self.data.qvel[self.index.dof] = 0.0
        mujoco.mj_forward(self.model, self.data)

        self._t = 0
        if self._goal is not None:
            self._goal.bind(self.model, self.index)
        self._labeller = Labeller(location, self.decision_window)
        facts = self._facts()
        self._labeller.update(facts)
        info = {
            "pose_error": float(np.max(np.abs(self.data.qpos[self.index.qpos] - pose))),
            "apple_position": self.data.qpos[self.index.apple_qpos][:3].copy(),
            "apple_location": location,
            **self._step_info(facts),
        }
        return self._observation(render=self.render_every > 0), info

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (DOF,):
            raise ValueError(f"action must have shape ({DOF},), got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError("action holds a non-finite value")
        self.data.ctrl[:] = self.embodiment.clip(action)
        mujoco.mj_step(self.model, self.data, nstep=self.substeps)  # the same C loop, without 25 Python calls
        self._t += 1
        facts = self._facts()
        label = self._labeller.update(facts)
        early = self._labeller.settled  # never without end_impossible: the facts' isolation is judged only then
        terminated = self._labeller.terminal or early
        truncated = not terminated and self._t >= self.max_episode_steps
        info = self._step_info(facts)
        if early:
            info["early_end"] = OUT_OF_REACH
        if terminated or truncated:
            info["episode_label"] = self._labeller.finish()
        render = self.render_every > 0 and self._t % self.render_every == 0
        return self._observation(render=render), float(label.success), terminated, truncated, info

    def render(self):
        return self.render_camera(self.cameras[0] if self.cameras else HIGH_CAMERA)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- helpers -------------------------------------------------------------------------------------------

    def episode_label(self):
        """The :class:`~handprior.sim.labels.EpisodeLabel` of the episode so far (final once it has ended)."""
        return self._labeller.finish()

    @property
    def elapsed_steps(self) -> int:
        return self._t

    @property
    def joint_positions(self) -> np.ndarray:
        """Current q, radians, layout order."""
        return self.data.qpos[self.index.qpos].copy()

    def resolve_pose(self, pose: str | Sequence[float]) -> np.ndarray:
        """A pose name known to this env, or 28 values, as an array (errors name what is wrong)."""
        if isinstance(pose, str):
            if pose not in self.poses:
                raise UnknownNameError(f"unknown pose {pose!r}: known poses are {', '.join(sorted(self.poses))}")
            return np.asarray(self.poses[pose], dtype=float).copy()
        values = np.asarray(pose, dtype=float)
        if values.shape != (DOF,):
            raise InputError(f"a pose has {DOF} values, got shape {values.shape}")
        return values.copy()

    def render_camera(self, camera: str) -> np.ndarray:
        """Render one camera at the current state, uint8 (H, W, 3)."""
        return self._render((camera,))[camera]

    def _render(self, cameras: Sequence[str]) -> dict[str, np.ndarray]:
        if self._renderer is None:
            self._renderer = CameraRenderer(self.model, *self.image_size)
        return self._renderer.render(self.data, cameras)

    def move_apple(self, position: Sequence[float]) -> None:
        """Teleport the apple (world frame, metres) at rest; used by tests and checks."""
        adr = self.index.apple_qpos.start
        self.data.qpos[adr : adr + 3] = position
        self.data.qpos[adr + 3 : adr + 7] = [1.0, 0.0, 0.0, 0.0]
        self.data.qvel[self.index.apple_dof] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def _place(self, pose: np.ndarray, apple: np.ndarray) -> None:
        self.data.qpos[self.index.qpos] = pose
        self.data.ctrl[:] = pose
        self.move_apple(apple)

    def _observation(self, render: bool) -> dict:
        pixels = self._render(self._rendered) if render and self._rendered else {}
        return {
            "agent_pos": self.data.qpos[self.index.qpos].astype(np.float32),
            "pixels": pixels,
            "environment_state": self.data.qpos[self.index.apple_qpos][:3].astype(np.float32),
        }

    def _facts(self) -> StepFacts:
        idx, data = self.index, self.data
        hand_contact = {"left": False, "right": False}
        on_plate = on_table = False
        # The (ncon, 2) geom array, not `for contact in data.contact`: building an MjContact per contact
        # costs ~60 µs each, as much as two physics steps.
        geoms = data.contact.geom[: data.ncon]
        touching = geoms[(geoms == idx.apple_geom).any(axis=1)]
        others = (touching.sum(axis=1) - idx.apple_geom).tolist()
        for other in others:
            if other == idx.plate_geom:
                on_plate = True
            elif other == idx.table_geom:
                on_table = True
            for side in SIDES:
                if other in idx.hand_geoms[side]:
                    hand_contact[side] = True
        apple = data.qpos[idx.apple_qpos][:3].copy()
        target_x, target_y = self._target_xy
        over_plate = float(np.hypot(apple[0] - target_x, apple[1] - target_y)) <= self._target_radius
        return StepFacts(
            apple_position=apple,
            site_position={s: data.site_xpos[idx.grasp_site[s]].copy() for s in SIDES},
            hand_contact=hand_contact,
            apple_on_plate=on_plate and over_plate,
            apple_on_support=on_plate or on_table,
            lifted=apple[2] >= self._lifted_z,
            over_plate=over_plate,
            off_table=apple[2] < self._off_table_z,
            apple_speed=float(np.linalg.norm(data.qvel[idx.apple_dof][:3])),
            goal_reached=None if self._goal is None else self._goal.reached(data, idx, hand_contact),
            apple_isolated=self.end_impossible and self._goal is None and self._isolated(apple, others),
        )

    def _isolated(self, apple: np.ndarray, others: list[int]) -> bool:
        """The apple rests still on the table top, touching nothing else, and stays out of every arm's reach even
        if it moves by :data:`TRAVEL_MARGIN` (:mod:`handprior.sim.labels`, "Settled episodes")."""
        if not others or any(g != self.index.table_geom for g in others):
            return False
        velocity = self.data.qvel[self.index.apple_dof]
        if float(np.linalg.norm(velocity[:3]) + np.linalg.norm(velocity[3:]) * self._object_radius) > STILL_SPEED:
            return False
        if abs(float(apple[2]) - self.task_definition.object_rest_z) > REST_TOLERANCE:
            return False
        inside = np.abs(apple[:2] - np.asarray(TABLE_CENTER_XY)) <= np.asarray(TABLE_HALF_SIZE) - TRAVEL_MARGIN
        target = np.hypot(apple[0] - self._target_xy[0], apple[1] - self._target_xy[1])
        if not inside.all() or target <= self._target_radius + TRAVEL_MARGIN:
            return False
        return all(
            body > self._object_radius + TRAVEL_MARGIN and site > APPROACH_RADIUS + TRAVEL_MARGIN
            for body, site in self._reach.clearance(apple).values()
        )

    def _step_info(self, facts: StepFacts) -> dict:
        label = self._labeller.label
        return {"is_success": label.success, "stage": label.stage, "apple_contact": dict(facts.hand_contact)}
