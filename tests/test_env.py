"""``handprior/G1PickApple-v0``: exact start poses, refusals, real images, determinism (issue 2, scope 3–4)."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import handprior.sim  # noqa: F401  (registers the env)
from handprior.embodiment import DEFAULT_POSE, DOF, JOINT_NAMES, joint_index, load_embodiment
from handprior.sim.env import PickAppleEnv
from handprior.sim.feasibility import InfeasiblePoseError, pose_problems
from handprior.sim.scene import APPLE_RADIUS, apple_position
from handprior.vocabulary import APPLE_LOCATIONS, CAMERAS, WRIST_CAMERAS

ENV_ID = "handprior/G1PickApple-v0"
EMB = load_embodiment()
POSE_TOLERANCE = 1e-3
"""Achieved-pose error allowed after reset, radians, on every joint (issue 2 acceptance)."""


def _pose(left_arm, right_arm, left_hand=(0.0,) * 7, right_hand=(0.0,) * 7) -> np.ndarray:
    return np.array([*left_arm, *right_arm, *left_hand, *right_hand], dtype=float)


LEFT_HAND_HALF_CLOSED = (0.3, 0.4, 0.8, -0.6, -0.7, -0.6, -0.7)
"""Left fingers half closed (thumb_0..2, middle_0..1, index_0..1)."""
RIGHT_HAND_HALF_CLOSED = tuple(EMB.mirror(np.r_[np.zeros(14), LEFT_HAND_HALF_CLOSED, np.zeros(7)])[21:])
"""The same grip on the right hand (its mirror: index/middle reordered, signs flipped)."""

# Start poses spread over the workspace (radians, DESIGN order: left arm, right arm, left hand, right hand;
# arm order shoulder_pitch, shoulder_roll, shoulder_yaw, elbow, wrist_roll, wrist_pitch, wrist_yaw).
# Grasp-site positions noted are approximate (world frame, metres) and only describe the spread.
REACH_FORWARD_HIGH = _pose((-0.6, 0.15, 0, 0.1, 0, 0, 0), (-0.6, -0.15, 0, 0.1, 0, 0, 0))
"""Both shoulders pitched forward: hands high in front of the chest (x 0.38, z 1.06)."""
ARMS_ABDUCTED = _pose((0.0, 0.9, 0, 0.3, 0, 0, 0), (0.0, -0.9, 0, 0.3, 0, 0, 0))
"""Shoulders rolled outwards: hands wide apart (|y| 0.34)."""
SHOULDERS_YAWED_OUT = _pose((0.1, 0.3, 0.9, 0.2, 0, 0, 0), (0.1, -0.3, -0.9, 0.2, 0, 0, 0))
"""Upper arms yawed outwards: forearms point sideways (|y| 0.43, x 0.18)."""
ELBOWS_RAISED = _pose((0.2, 0.2, 0, -0.7, 0, 0, 0), (0.2, -0.2, 0, -0.7, 0, 0, 0))
"""Elbows extended upwards: forearms steep, hands above the elbows (z 1.03)."""
WRISTS_TURNED = _pose(
    (0.1, 0.15, 0, 0.0, 1.0, -0.8, 0.6), (0.1, -0.15, 0, 0.0, -1.0, -0.8, -0.6), LEFT_HAND_HALF_CLOSED,
    RIGHT_HAND_HALF_CLOSED,
)
"""All three wrist joints away from zero on both sides, fingers half closed."""
LEFT_UP_RIGHT_DOWN = _pose((-0.9, 0.3, 0.2, -0.2, 0.3, 0.2, 0), (0.6, -0.1, 0, 1.0, 0, 0.3, 0))
"""Asymmetric: left hand raised high (z 1.23), right arm hanging back below the table top (x −0.15)."""
LEFT_OUT_RIGHT_IN = _pose(
    (0.2, 1.1, 0.5, 0.4, -0.5, 0, 0.4), (-0.3, -0.05, 0.4, 0.3, 0.6, -0.4, -0.3), (0.0,) * 7, RIGHT_HAND_HALF_CLOSED
)
"""Asymmetric: left arm far out (y 0.50), right hand turned inwards towards the midline (y −0.05)."""
ARMS_BACK_HANDS_CLOSED = _pose(
    (0.9, 0.3, 0, 0.9, 0, 0, 0), (0.7, -0.4, -0.3, 1.3, 0, 0, 0), LEFT_HAND_HALF_CLOSED, RIGHT_HAND_HALF_CLOSED
)
"""Shoulders pitched back, elbows bent: hands behind the table edge, low (x −0.2, z 0.7)."""
RIGHT_REACH_LEFT_TUCKED = _pose((0.4, 0.25, 0.3, 1.2, 0, 0, 0), (-0.4, -0.2, 0.3, -0.3, -0.4, 0.3, 0.2))
"""Asymmetric: right hand forward and inward over the table, left forearm tucked back and down."""

WORKSPACE_POSES: dict[str, np.ndarray] = {
    "reach_forward_high": REACH_FORWARD_HIGH,
    "arms_abducted": ARMS_ABDUCTED,
    "shoulders_yawed_out": SHOULDERS_YAWED_OUT,
    "elbows_raised": ELBOWS_RAISED,
    "wrists_turned": WRISTS_TURNED,
    "left_up_right_down": LEFT_UP_RIGHT_DOWN,
    "left_out_right_in": LEFT_OUT_RIGHT_IN,
    "arms_back_hands_closed": ARMS_BACK_HANDS_CLOSED,
    "right_reach_left_tucked": RIGHT_REACH_LEFT_TUCKED,
}
"""The ≥ 8 feasible start poses of the achieved-pose acceptance test (plus ``default``)."""


def red_mask(image: np.ndarray) -> np.ndarray:
    """Saturated red pixels: the apple (nothing else in the scene is saturated red)."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r > 150) & (g < 60) & (b < 60)


def _unwrapped(env):
    return env.unwrapped


# -- construction and spaces -------------------------------------------------------------------------------


def test_make_without_arguments_gives_three_cameras_at_128(sim_env):
    obs, info = sim_env.reset(seed=0)
    assert set(obs["pixels"]) == set(CAMERAS) == {"cam_high", "cam_left_wrist", "cam_right_wrist"}
    for cam, image in obs["pixels"].items():
        assert image.shape == (128, 128, 3) and image.dtype == np.uint8, cam
    assert obs["agent_pos"].shape == (DOF,) and obs["agent_pos"].dtype == np.float32
    assert sim_env.observation_space["pixels"]["cam_high"].shape == (128, 128, 3)
    assert sim_env.action_space.shape == (DOF,)
    assert isinstance(_unwrapped(sim_env).task, str) and "apple" in _unwrapped(sim_env).task
    assert info["stage"] == "reach" and info["is_success"] is False


def test_actuators_and_joints_follow_the_layout(fast_env):
    env = _unwrapped(fast_env)
    model = env.model
    assert model.nu == DOF
    for i, name in enumerate(JOINT_NAMES):
        assert model.joint(int(model.actuator_trnid[i, 0])).name == name
        assert int(env.index.qpos[i]) == int(model.joint(name).qposadr[0])


# -- exact start poses -------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["default", *WORKSPACE_POSES])
def test_reset_puts_the_robot_exactly_at_the_pose(fast_env, name):
    env = _unwrapped(fast_env)
    pose = DEFAULT_POSE if name == "default" else WORKSPACE_POSES[name]
    location = APPLE_LOCATIONS[sum(map(ord, name)) % 3]
    assert pose_problems(env.model, env.index, pose, location) == [], f"{name} must be a feasible pose"
    obs, info = fast_env.reset(seed=1, options={"pose": "default" if name == "default" else pose,
                                                "apple_location": location})
    assert info["pose_error"] <= POSE_TOLERANCE
    assert np.max(np.abs(obs["agent_pos"] - pose)) <= POSE_TOLERANCE
    # independent of the env's own bookkeeping: read each joint by its model name
    achieved = np.array([env.data.joint(n).qpos[0] for n in JOINT_NAMES])
    assert np.max(np.abs(achieved - pose)) <= POSE_TOLERANCE
    np.testing.assert_allclose(env.data.ctrl, pose)  # position targets are the pose too
    # the pose is an equilibrium: holding it keeps the robot there
    for _ in range(5):
        obs, *_ = fast_env.step(pose)
    assert np.max(np.abs(env.joint_positions - pose)) <= POSE_TOLERANCE


def test_workspace_poses_are_spread_out(fast_env):
    env = _unwrapped(fast_env)
    data = mujoco.MjData(env.model)
    sites = []
    for pose in WORKSPACE_POSES.values():
        data.qpos[env.index.qpos] = pose
        mujoco.mj_kinematics(env.model, data)
        sites += [data.site_xpos[env.index.grasp_site[s]].copy() for s in ("left", "right")]
    extent = np.ptp(np.array(sites), axis=0)
    assert np.all(extent >= [0.4, 0.6, 0.4]), extent  # metres in x, y, z
    joint_extent = np.ptp(np.array(list(WORKSPACE_POSES.values())), axis=0)
    assert np.all(joint_extent[:14] >= 0.5), joint_extent[:14]  # every arm joint varies


# -- refusals ----------------------------------------------------------------------------------------------


def test_pose_past_a_joint_limit_is_refused_naming_the_joint(fast_env):
    env = _unwrapped(fast_env)
    pose = DEFAULT_POSE.copy()
    i = joint_index("left_elbow_joint")
    pose[i] = env.embodiment.upper[i] + 0.01
    with pytest.raises(InfeasiblePoseError, match="left_elbow_joint"):
        fast_env.reset(options={"pose": pose})
    pose = DEFAULT_POSE.copy()
    i = joint_index("right_hand_index_0_joint")
    pose[i] = env.embodiment.lower[i] - 1e-4
    with pytest.raises(InfeasiblePoseError, match="right_hand_index_0_joint"):
        fast_env.reset(options={"pose": pose})


def test_limits_are_inclusive_with_tolerance(fast_env):
    env = _unwrapped(fast_env)
    pose = DEFAULT_POSE.copy()
    i = joint_index("left_wrist_yaw_joint")
    pose[i] = env.embodiment.lower[i] - 5e-7  # within the 1e-6 tolerance
    pose[joint_index("left_hand_thumb_2_joint")] = env.embodiment.upper[joint_index("left_hand_thumb_2_joint")]
    _, info = fast_env.reset(options={"pose": pose})  # hand joints at 0 (on a limit) are legal too
    assert info["pose_error"] <= POSE_TOLERANCE
    pose[i] = env.embodiment.lower[i] - 2e-6
    with pytest.raises(InfeasiblePoseError, match="left_wrist_yaw_joint"):
        fast_env.reset(options={"pose": pose})


ARMS_CROSSED = _pose((-1.2, 0.0, -0.7, -0.3, 0, 0, 0), (-1.2, 0.0, 0.7, -0.3, 0, 0, 0))
"""Both arms raised forward and yawed inwards until the forearms cross in front of the chest."""
HAND_INTO_TORSO = DEFAULT_POSE.copy()
HAND_INTO_TORSO[joint_index("left_shoulder_roll_joint")] = -0.4
"""The left upper arm rolled inwards into the torso."""
HAND_ON_TABLE = DEFAULT_POSE.copy()
HAND_ON_TABLE[joint_index("left_elbow_joint")] = 0.3
"""The left forearm lowered until the hand rests on the table."""


def test_arms_crossed_into_each_other_are_refused_naming_the_bodies(fast_env):
    with pytest.raises(InfeasiblePoseError) as exc:
        fast_env.reset(options={"pose": ARMS_CROSSED})
    msg = str(exc.value)
    assert "self-collision" in msg
    assert "left_wrist_roll_link and right_wrist_roll_link" in msg


def test_arm_into_torso_is_refused_naming_the_bodies(fast_env):
    with pytest.raises(InfeasiblePoseError) as exc:
        fast_env.reset(options={"pose": HAND_INTO_TORSO})
    assert "self-collision: left_elbow_link and torso_link" in str(exc.value)


def test_pose_touching_the_table_is_refused_naming_it(fast_env):
    with pytest.raises(InfeasiblePoseError) as exc:
        fast_env.reset(options={"pose": HAND_ON_TABLE, "apple_location": "right"})
    msg = str(exc.value)
    assert "touches the table" in msg and "left_wrist_yaw_link" in msg


def test_refused_reset_leaves_the_env_usable(fast_env):
    with pytest.raises(InfeasiblePoseError):
        fast_env.reset(options={"pose": HAND_INTO_TORSO})
    obs, info = fast_env.reset(options={"pose": ARMS_ABDUCTED})
    assert info["pose_error"] <= POSE_TOLERANCE


def test_unknown_apple_location_and_pose_name_are_named(fast_env):
    with pytest.raises(ValueError, match="middle"):
        fast_env.reset(options={"apple_location": "middle"})
    with pytest.raises(KeyError, match="pose99"):
        fast_env.reset(options={"pose": "pose99"})
    with pytest.raises(ValueError, match="27"):
        fast_env.reset(options={"pose": DEFAULT_POSE[:27]})


def test_named_poses_given_to_the_env():
    env = gym.make(ENV_ID, render_every=0, poses={"abducted": ARMS_ABDUCTED})
    obs, info = env.reset(options={"pose": "abducted", "apple_location": "left"})
    np.testing.assert_allclose(obs["agent_pos"], ARMS_ABDUCTED, atol=1e-6)
    env.close()


# -- images ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("location", ["left", "right"])
def test_apple_appears_in_its_half_of_cam_high(sim_env, location):
    obs, _ = sim_env.reset(seed=0, options={"apple_location": location})
    red = red_mask(obs["pixels"]["cam_high"])
    assert red.sum() >= 20, "the apple should be clearly visible from the head camera"
    _, xs = np.nonzero(red)
    half = red.shape[1] / 2
    if location == "left":
        assert xs.max() < half, "an apple on the robot's left must appear in the left half"
    else:
        assert xs.min() >= half, "an apple on the robot's right must appear in the right half"


def test_center_apple_straddles_the_middle(sim_env):
    obs, _ = sim_env.reset(seed=0, options={"apple_location": "center"})
    _, xs = np.nonzero(red_mask(obs["pixels"]["cam_high"]))
    assert xs.min() < 64 <= xs.max()


def test_no_red_when_the_apple_is_off_the_table(sim_env):
    env = _unwrapped(sim_env)
    sim_env.reset(seed=0, options={"apple_location": "left"})
    env.move_apple([-0.6, 0.0, APPLE_RADIUS])  # on the floor behind the robot
    for cam in CAMERAS:
        assert red_mask(env.render_camera(cam)).sum() == 0, cam


@pytest.mark.parametrize("side", ["left", "right"])
def test_wrist_camera_sees_the_apple_below_its_hand(sim_env, arm_ik, side):
    env = _unwrapped(sim_env)
    apple = apple_position(side)
    pose, err = arm_ik(sim_env, side, apple + [0.0, 0.0, 0.08], DEFAULT_POSE)
    assert err < 0.005
    assert pose_problems(env.model, env.index, pose, side) == []
    sim_env.reset(seed=0, options={"pose": pose, "apple_location": side})
    cam = f"cam_{side}_wrist"
    red = red_mask(env.render_camera(cam))
    assert red.sum() >= 15, f"{cam} should see the apple below the hand ({red.sum()} red pixels)"
    env.move_apple([-0.6, 0.0, APPLE_RADIUS])
    assert red_mask(env.render_camera(cam)).sum() == 0  # those red pixels were the apple


# -- stepping ----------------------------------------------------------------------------------------------


def _rollout(env, seed, actions, location="left"):
    obs, info = env.reset(seed=seed, options={"pose": DEFAULT_POSE, "apple_location": location})
    qs, apples = [obs["agent_pos"].copy()], [info["apple_position"].copy()]
    full = [env.unwrapped.data.qpos.copy()]
    for a in actions:
        obs, *_ = env.step(a)
        qs.append(obs["agent_pos"].copy())
        full.append(env.unwrapped.data.qpos.copy())
    return np.array(qs), np.array(apples), np.array(full)


def _smooth_actions(n, seed=7):
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.normal(0.0, 0.05, size=(n, DOF)), axis=0)
    return np.clip(DEFAULT_POSE + walk, EMB.lower, EMB.upper)


def test_same_seed_pose_location_and_actions_give_identical_trajectories():
    actions = _smooth_actions(40)
    env_a = gym.make(ENV_ID, render_every=0, apple_jitter=0.02)
    env_b = gym.make(ENV_ID, render_every=0, apple_jitter=0.02)
    q1, apple1, full1 = _rollout(env_a, 3, actions)
    q2, apple2, full2 = _rollout(env_b, 3, actions)  # another instance
    q3, apple3, full3 = _rollout(env_a, 3, actions)  # the same instance again, after another episode
    for q, apple, full in ((q2, apple2, full2), (q3, apple3, full3)):
        assert np.array_equal(q1, q) and np.array_equal(apple1, apple) and np.array_equal(full1, full)
    assert np.ptp(q1, axis=0).max() > 0.1  # the robot actually moved
    _, apple4, _ = _rollout(env_a, 4, actions[:1])
    assert not np.array_equal(apple1, apple4), "the seed must drive the apple jitter"
    env_a.close()
    env_b.close()


def test_render_every_k_renders_at_reset_and_every_kth_step():
    env = gym.make(ENV_ID, render_every=3, cameras=("cam_high",))
    obs, _ = env.reset(seed=0)
    assert set(obs["pixels"]) == {"cam_high"}
    rendered = []
    for _ in range(1, 10):
        obs, *_ = env.step(DEFAULT_POSE)
        rendered.append(bool(obs["pixels"]))
        if obs["pixels"]:
            assert obs["pixels"]["cam_high"].shape == (128, 128, 3)
    assert rendered == [t % 3 == 0 for t in range(1, 10)]
    env.close()
    env = gym.make(ENV_ID, render_every=0)
    obs, _ = env.reset(seed=0)
    assert obs["pixels"] == {}
    obs, *_ = env.step(DEFAULT_POSE)
    assert obs["pixels"] == {}
    env.close()


def test_actions_are_clipped_to_the_joint_limits(fast_env):
    env = _unwrapped(fast_env)
    fast_env.reset(seed=0, options={"pose": ARMS_ABDUCTED})
    high = EMB.upper + 1.0
    fast_env.step(high)
    np.testing.assert_array_equal(env.data.ctrl, EMB.upper)
    low = EMB.lower - 1.0
    fast_env.step(low)
    np.testing.assert_array_equal(env.data.ctrl, EMB.lower)
    mixed = DEFAULT_POSE.copy()
    mixed[joint_index("right_elbow_joint")] = 10.0
    fast_env.step(mixed)
    assert env.data.ctrl[joint_index("right_elbow_joint")] == EMB.upper[joint_index("right_elbow_joint")]
    np.testing.assert_array_equal(np.delete(env.data.ctrl, 10), np.delete(mixed, 10))


def test_bad_actions_are_refused(fast_env):
    fast_env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        fast_env.step(np.zeros(27))
    bad = DEFAULT_POSE.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        fast_env.step(bad)


def test_episode_truncates_with_a_label():
    # The env's own limit: gym.make(..., max_episode_steps=N) would instead add gymnasium's TimeLimit
    # wrapper, which truncates without the episode label.
    env = PickAppleEnv(render_every=0, max_episode_steps=5)
    env.reset(seed=0, options={"apple_location": "right"})
    for t in range(1, 6):
        obs, reward, terminated, truncated, info = env.step(DEFAULT_POSE)
        assert not terminated
        assert truncated == (t == 5)
        assert ("episode_label" in info) == (t == 5)
    assert info["episode_label"].apple_location == "right"
    env.close()


@pytest.mark.parametrize("height, width", [(64, 64), (48, 80)])
def test_camera_images_equal_mujoco_renderers(height, width):
    """The env's renderer (:mod:`handprior.sim.camera_render`) makes mujoco.Renderer's calls with less Python work
    and leaves out the geoms outside each camera's frustum; its images must be the same, pixel for pixel, for every
    camera along a moving episode, while the wrist cameras do leave geoms out — non-square frames too (a GR00T
    model may need the height × width of its fine-tuning data), whose frustum is wider than high."""
    from handprior.sim.camera_render import CameraRenderer

    env = PickAppleEnv(image_size=(height, width), render_every=1, apple_jitter=0.015)
    reference = mujoco.Renderer(env.model, height, width)
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX):
        reference.scene.flags[flag] = 0
    culling = CameraRenderer(env.model, height, width)
    culled = {camera: 0 for camera in CAMERAS}
    try:
        obs, _ = env.reset(seed=3, options={"apple_location": "right"})
        rng = np.random.default_rng(0)
        for step in range(12):
            for camera in CAMERAS:
                assert obs["pixels"][camera].shape == (height, width, 3)
                reference.update_scene(env.data, camera=camera)
                np.testing.assert_array_equal(obs["pixels"][camera], reference.render(), err_msg=f"{camera} @ {step}")
                culled[camera] = max(culled[camera], len(culling.outside_frustum(env.data, camera)))
            target = DEFAULT_POSE + rng.normal(0.0, 0.05, DOF)
            obs, *_ = env.step(np.clip(target, env.embodiment.lower, env.embodiment.upper))
    finally:
        culling.close()
        reference.close()
        env.close()
    assert all(culled[camera] >= 10 for camera in WRIST_CAMERAS), culled


def test_an_episode_renders_only_the_cameras_its_policy_reads() -> None:
    """The scripted expert declares no cameras, so nothing renders; a copy that declares none of its own gets every
    camera of the run; both episodes are the same step for step, because rendering does not touch the physics."""
    from handprior.evaluation.grid import EpisodeTask
    from handprior.evaluation.rollout import RolloutSettings, rendered_cameras, run_episode
    from handprior.sim.expert import ScriptedExpert

    class Undeclared(ScriptedExpert):
        cameras = None  # as a policy without the attribute

    settings = RolloutSettings(image_size=(32, 32), max_steps=40)
    env = PickAppleEnv(cameras=settings.cameras, image_size=(32, 32), render_every=settings.steps_per_query)
    drawn: list[tuple[str, ...]] = []
    render = env._render
    env._render = lambda cameras: drawn.append(tuple(cameras)) or render(cameras)
    task = EpisodeTask("scripted", "default", tuple(DEFAULT_POSE), "left", "none", 0, 5)
    results = {}
    for policy in (ScriptedExpert(), Undeclared()):
        drawn.clear()
        results[type(policy).__name__] = (run_episode(task, policy, env, settings), list(drawn))
    (quiet, quiet_renders), (full, full_renders) = results["ScriptedExpert"], results["Undeclared"]
    assert quiet_renders == [] and full_renders and set(full_renders) == {CAMERAS}
    np.testing.assert_array_equal(quiet.steps["q"], full.steps["q"])
    assert rendered_cameras(ScriptedExpert(), CAMERAS, recording=True) == CAMERAS
    assert rendered_cameras(type("H", (), {"cameras": ("cam_high",)})(), CAMERAS, recording=False) == ("cam_high",)
    with pytest.raises(ValueError, match="renders only"):
        PickAppleEnv(cameras=("cam_high",), image_size=(32, 32)).reset(options={"cameras": ["cam_left_wrist"]})


# -- gymnasium's checks ----------------------------------------------------------------------------------------

ADVISORIES = ("symmetric and normalized space", "minimum value is -infinity", "maximum value is infinity")
"""check_env's recommendations the env does not follow, by design: its action is 28 absolute joint targets within
the joint limits (not [-1, 1]); ``agent_pos`` (q passes the soft joint limits) and ``environment_state`` (the apple's
world position) have no finite bound."""


def test_gymnasiums_env_checker_passes():
    """``gymnasium.utils.env_checker.check_env``: spaces, reset/step signatures and seeding, determinism of reset
    and step, render; every warning it gives must be one of the advisories above."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, image_size=(24, 40)).unwrapped  # with its spec: the checker also tries render modes
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env)
    finally:
        env.close()
    unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in ADVISORIES)]
    assert unexpected == []


def test_the_registered_env_keeps_gymnasiums_passive_checker_off_because_steps_may_not_render():
    """The passive checker asserts every observation has the space's keys, but a step that does not render
    (``render_every`` k > 1, or ``options["cameras"]``) carries no images: with the checker on, the documented
    ``render_every=8`` would fail at its first step."""
    assert gym.spec(ENV_ID).disable_env_checker is True
    checked = gym.make(ENV_ID, image_size=(24, 40), render_every=8, disable_env_checker=False)
    try:
        checked.reset(seed=0)
        with pytest.raises(AssertionError, match="observation keys is not same as the observation space keys"):
            checked.step(DEFAULT_POSE)
    finally:
        checked.close()
