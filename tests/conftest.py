"""Shared test setup.

The simulator needs ``MENAGERIE_ROOT`` (a local copy of MuJoCo Menagerie; these machines cannot download) and
``MUJOCO_GL=egl`` (headless CPU rendering). Both are set here, at import time, before any test module imports
mujoco; values already in the environment win.
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MENAGERIE_ROOT", str(Path(__file__).resolve().parents[2] / "shared" / "assets" / "menagerie"))
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def sim_env():
    """One ``handprior/G1PickApple-v0`` with default arguments (3 cameras, 128×128), shared by the session.

    Tests reset it before use; those that change its state in other ways (e.g. ``move_apple``) reset it too.
    """
    import gymnasium as gym

    import handprior.sim  # noqa: F401  (registers the env)

    env = gym.make("handprior/G1PickApple-v0")
    yield env
    env.close()


@pytest.fixture(scope="session")
def fast_env():
    """A session-shared env that never renders (``render_every=0``): for physics and labelling tests."""
    import gymnasium as gym

    import handprior.sim  # noqa: F401  (registers the env)

    env = gym.make("handprior/G1PickApple-v0", render_every=0)
    yield env
    env.close()


def _arm_ik(env, side: str, target, start, tilt_deg: float = 40.0, orientation_cost: float = 0.5, iters: int = 400):
    """A 28-D pose equal to ``start`` except for ``side``'s arm, which puts ``{side}_grasp_site`` at ``target``.

    mink differential IK on the env's model: a frame task on the grasp site (fingers forward, palm tilted
    ``tilt_deg`` down about the fingers' axis, the orientation DESIGN.md's grasp uses) plus a weak posture
    task towards ``start``, joint limits, and collision avoidance between the arm and the torso; only the arm
    of ``side`` is taken from the solution. Returns (pose, position error in metres, from forward kinematics
    of the returned pose).
    """
    import mink
    import mujoco
    import numpy as np

    from handprior.embodiment import group_slice

    env = env.unwrapped
    model, index = env.model, env.index
    q0 = env.data.qpos.copy()
    q0[index.qpos] = start
    config = mink.Configuration(model, q0)
    sign = 1.0 if side == "left" else -1.0
    rotation = mink.SO3.from_x_radians(sign * np.deg2rad(tilt_deg))
    # small steps (gain < 1) keep the linearised collision constraint valid
    frame = mink.FrameTask(f"{side}_grasp_site", "site", position_cost=1.0, orientation_cost=orientation_cost, gain=0.2)
    frame.set_target(mink.SE3.from_rotation_and_translation(rotation, np.asarray(target, dtype=float)))
    posture = mink.PostureTask(model, cost=1e-2)
    posture.set_target(q0)
    arm_root, torso = model.body(f"{side}_shoulder_yaw_link").id, model.body("torso_link").id
    arm_geoms = [g for g in index.robot_geoms if _descends(model, int(model.geom_bodyid[g]), arm_root)]
    torso_geoms = [g for g in index.robot_geoms if model.geom_bodyid[g] == torso]
    limits = [
        mink.ConfigurationLimit(model),
        mink.CollisionAvoidanceLimit(model, [(arm_geoms, torso_geoms)], minimum_distance_from_collisions=0.01,
                                     collision_detection_distance=0.05),
    ]
    for _ in range(iters):
        velocity = mink.solve_ik(config, [frame, posture], 0.05, "daqp", damping=1e-3, limits=limits)
        config.integrate_inplace(velocity, 0.05)
        if np.linalg.norm(frame.compute_error(config)) < 1e-4:
            break
    pose = np.array(start, dtype=float)
    arm = group_slice(side, "arm")
    pose[arm] = config.q[index.qpos][arm]
    data = mujoco.MjData(model)
    data.qpos[index.qpos] = pose
    mujoco.mj_kinematics(model, data)
    error = float(np.linalg.norm(data.site_xpos[index.grasp_site[side]] - target))
    return pose, error


def _descends(model, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return False


@pytest.fixture(scope="session")
def arm_ik():
    """:func:`_arm_ik`: mink IK for one arm's grasp site (see its docstring)."""
    return _arm_ik
