"""The 28-D layout and the model-derived left↔right mirror (issue 2, scope 2)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from handprior.embodiment import (
    DEFAULT_POSE,
    DOF,
    JOINT_NAMES,
    group_slice,
    joint_index,
    load_embodiment,
    short_name,
)
from handprior.sim.scene import build_model, scene_index

REFLECT = np.diag([1.0, -1.0, 1.0])
"""Reflection across the robot's sagittal plane y = 0 (world frame)."""


@pytest.fixture(scope="module")
def emb():
    return load_embodiment()


@pytest.fixture(scope="module")
def scene():
    model = build_model()
    return model, scene_index(model), mujoco.MjData(model)


def uniform_poses(emb):
    """Poses drawn uniformly within the joint limits (inclusive)."""
    return st.lists(st.floats(0.0, 1.0), min_size=DOF, max_size=DOF).map(
        lambda u: emb.lower + np.asarray(u) * (emb.upper - emb.lower)
    )


# -- layout ------------------------------------------------------------------------------------------------


def test_layout_names_and_groups():
    assert len(JOINT_NAMES) == DOF == 28
    assert JOINT_NAMES[0] == "left_shoulder_pitch_joint"
    assert JOINT_NAMES[group_slice("right", "arm").start] == "right_shoulder_pitch_joint"
    assert JOINT_NAMES[group_slice("left", "hand")] == tuple(
        f"left_hand_{j}_joint" for j in ("thumb_0", "thumb_1", "thumb_2", "middle_0", "middle_1", "index_0", "index_1")
    )


def test_right_hand_lists_index_before_middle():
    right_hand = JOINT_NAMES[group_slice("right", "hand")]
    assert right_hand == tuple(
        f"right_hand_{j}_joint" for j in ("thumb_0", "thumb_1", "thumb_2", "index_0", "index_1", "middle_0", "middle_1")
    )
    assert joint_index("right_hand_index_0_joint") == 24
    assert joint_index("right_hand_middle_0_joint") == 26
    # ...while the left hand lists middle first
    assert joint_index("left_hand_middle_0_joint") == 17
    assert joint_index("left_hand_index_0_joint") == 19


def test_short_names():
    assert joint_index("R3") == 10 == joint_index("right_elbow_joint")
    assert JOINT_NAMES[joint_index("R3")] == "right_elbow_joint"
    assert joint_index("R5") == 12 == joint_index("right_wrist_pitch_joint")
    assert joint_index("L0") == 0
    assert joint_index("LH2") == 16
    assert joint_index("RH3") == 24
    assert short_name(10) == "R3" and short_name(12) == "R5" and short_name(16) == "LH2"
    for i in range(DOF):
        assert joint_index(short_name(i)) == i
        assert joint_index(JOINT_NAMES[i]) == i


@pytest.mark.parametrize("bad", ["right_ankle_joint", "R7", "X3", "elbow"])
def test_joint_index_error_names_the_joint(bad):
    with pytest.raises(KeyError) as exc:
        joint_index(bad)
    assert bad in str(exc.value)


def test_short_name_out_of_range():
    with pytest.raises(IndexError, match="28"):
        short_name(28)


# -- limits and mirror -------------------------------------------------------------------------------------


def test_limits_read_from_model(emb):
    assert emb.lower.shape == emb.upper.shape == (DOF,)
    assert np.all(emb.lower < emb.upper)
    i, k = joint_index("left_shoulder_roll_joint"), joint_index("right_shoulder_roll_joint")
    assert emb.lower[i] == pytest.approx(-1.5882, abs=1e-3) and emb.upper[i] == pytest.approx(2.2515, abs=1e-3)
    assert emb.lower[k] == pytest.approx(-2.2515, abs=1e-3) and emb.upper[k] == pytest.approx(1.5882, abs=1e-3)
    assert not emb.limit_violations(DEFAULT_POSE)


def test_mirror_is_not_a_naive_swap(emb):
    # pitch joints keep their sign, roll/yaw joints flip, the right hand's index/middle are reordered
    for name, sign in [
        ("shoulder_pitch", 1),
        ("shoulder_roll", -1),
        ("shoulder_yaw", -1),
        ("elbow", 1),
        ("wrist_roll", -1),
        ("wrist_pitch", 1),
        ("wrist_yaw", -1),
    ]:
        k = joint_index(f"right_{name}_joint")
        assert emb.mirror_perm[k] == joint_index(f"left_{name}_joint")
        assert emb.mirror_sign[k] == sign, name
    assert emb.mirror_perm[joint_index("right_hand_middle_0_joint")] == joint_index("left_hand_middle_0_joint")
    assert emb.mirror_perm[joint_index("right_hand_index_1_joint")] == joint_index("left_hand_index_1_joint")
    np.testing.assert_allclose(emb.mirror(DEFAULT_POSE), DEFAULT_POSE, atol=1e-12)  # the default is symmetric


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_mirror_twice_is_identity(emb, data):
    q = data.draw(st.lists(st.floats(-4.0, 4.0, allow_nan=False), min_size=DOF, max_size=DOF).map(np.array))
    np.testing.assert_array_equal(emb.mirror(emb.mirror(q)), q)


def test_mirror_batches(emb):
    q = np.random.default_rng(0).uniform(emb.lower, emb.upper, size=(5, 3, DOF))
    m = emb.mirror(q)
    assert m.shape == q.shape
    np.testing.assert_array_equal(m[2, 1], emb.mirror(q[2, 1]))
    np.testing.assert_array_equal(emb.mirror(m), q)


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_mirrored_pose_stays_within_limits(emb, data):
    q = data.draw(uniform_poses(emb))
    assert emb.limit_violations(q) == []
    assert emb.limit_violations(emb.mirror(q)) == []


def test_mirrored_limit_violation_names_the_twin(emb):
    q = DEFAULT_POSE.copy()
    q[joint_index("left_elbow_joint")] = emb.upper[joint_index("left_elbow_joint")] + 0.1
    (msg,) = emb.limit_violations(emb.mirror(q))
    assert "right_elbow_joint" in msg


# -- mirror in Cartesian space -----------------------------------------------------------------------------

LEFT_ARM_POSES = {
    "default": DEFAULT_POSE[:7],
    "forward_high": (-0.9, 0.3, 0.2, -0.2, 0.3, 0.2, 0.0),
    "abducted": (0.0, 0.9, 0.0, 0.3, 0.0, 0.0, 0.0),
    "yawed_out": (0.1, 0.3, 0.9, 0.2, 0.0, 0.0, 0.0),
    "twisted_wrist": (0.1, 0.15, 0.0, 0.0, 1.0, -0.8, 0.6),
    "reach_across": (-0.5, 0.1, -0.6, 0.4, -0.5, 0.4, -0.3),
    "arm_back": (0.9, 0.3, 0.0, 0.9, 0.0, 0.0, 0.0),
}
"""Left-arm configurations for the Cartesian mirror check (radians, DESIGN order)."""


def _site_frame(scene, q, side):
    model, index, data = scene
    data.qpos[index.qpos] = q
    mujoco.mj_kinematics(model, data)
    sid = index.grasp_site[side]
    return data.site_xpos[sid].copy(), data.site_xmat[sid].reshape(3, 3).copy()


def _check_cartesian_mirror(emb, scene, q):
    left_pos, left_rot = _site_frame(scene, q, "left")
    right_pos, right_rot = _site_frame(scene, emb.mirror(q), "right")
    np.testing.assert_allclose(right_pos, REFLECT @ left_pos, atol=1e-3)
    # the palm frame mirrors too: a reflected frame with its y axis flipped back to right-handed
    np.testing.assert_allclose(right_rot, REFLECT @ left_rot @ REFLECT, atol=1e-3)


@pytest.mark.parametrize("name", LEFT_ARM_POSES)
def test_mirroring_a_left_reach_gives_a_right_reach(emb, scene, name):
    q = DEFAULT_POSE.copy()
    q[group_slice("left", "arm")] = LEFT_ARM_POSES[name]
    q[group_slice("left", "hand")] = (0.3, 0.4, 0.8, -0.6, -0.7, -0.5, -0.9)  # fingers don't move the site
    _check_cartesian_mirror(emb, scene, q)
    # ...and mirroring the mirror brings the left site back
    back, _ = _site_frame(scene, emb.mirror(emb.mirror(q)), "left")
    np.testing.assert_allclose(back, _site_frame(scene, q, "left")[0], atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_cartesian_mirror_of_random_poses(emb, scene, data):
    _check_cartesian_mirror(emb, scene, data.draw(uniform_poses(emb)))
