"""Joint-swap counterfactuals and mirrored poses: which joints are swapped, both directions, extension, the CLI."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cli_helpers import run_poses as run
from handprior.embodiment import DOF, group_indices, joint_index, load_embodiment
from handprior.poses.posefile import Pose, load_pose_set
from handprior.interventions.pose_swap import plan_swap, swap_name, swap_poses

R = {i: joint_index(f"R{i}") for i in range(7)}
L = {i: joint_index(f"L{i}") for i in range(7)}


def constructed() -> tuple[Pose, Pose]:
    """A and B differing on the right arm by 1.3, 1.4 (R3, R5), 0.3, 0.2, 0.1, 0.05, 0.02 and on the left by 0.5."""
    a = np.zeros(DOF)
    b = np.zeros(DOF)
    for joint, diff in ((3, 1.3), (5, 1.4), (1, 0.3), (2, 0.2), (4, 0.1), (0, 0.05), (6, 0.02)):
        b[R[joint]] = diff
    b[L[0]] = 0.5
    return Pose("A", a, {"method": "test"}), Pose("B", b, {"method": "test"})


def test_the_intervention_swaps_exactly_the_k_most_divergent_joints_of_the_most_divergent_arm():
    a, b = constructed()
    (pose,) = swap_poses(a, b, k=2)
    assert pose.name == "A+swap[R3,R5]<-B"
    changed = np.flatnonzero(pose.values != a.values)
    assert set(changed) == {R[3], R[5]}
    np.testing.assert_array_equal(pose.values[changed], b.values[changed])
    assert pose.provenance == {"method": "swap", "base": "A", "source": "B", "joints": ["R3", "R5"],
                               "control": False, "extended": False}


def test_the_control_swaps_the_k_least_divergent_joints_of_that_arm():
    a, b = constructed()
    intervention, control = swap_poses(a, b, k=2, control=True)
    assert control.name == "A+swap[R0,R6]<-B"
    assert set(np.flatnonzero(control.values != a.values)) == {R[0], R[6]}
    assert control.provenance["control"] is True and intervention.provenance["control"] is False


def test_the_reverse_direction_swaps_the_same_joints_from_a_into_b():
    a, b = constructed()
    forward, reverse, control_forward, control_reverse = swap_poses(a, b, k=2, control=True, both_directions=True)
    assert reverse.name == "B+swap[R3,R5]<-A"
    assert set(np.flatnonzero(reverse.values != b.values)) == {R[3], R[5]}
    np.testing.assert_array_equal(reverse.values[[R[3], R[5]]], a.values[[R[3], R[5]]])
    assert reverse.provenance["base"] == "B" and reverse.provenance["source"] == "A"
    assert control_reverse.provenance["joints"] == control_forward.provenance["joints"] == ["R0", "R6"]


def test_an_infeasible_swap_is_extended_with_the_next_most_divergent_joints_of_either_arm_and_says_so():
    a, b = constructed()

    # Feasible only if L0 (0.5, the next most divergent arm joint overall after R3, R5) comes along with R3.
    def feasible(q):
        return [] if q[R[3]] == 0 or q[L[0]] == 0.5 else ["the elbow hits the torso"]

    (pose,) = swap_poses(a, b, k=2, feasible=feasible)
    assert pose.provenance["joints"] == ["L0", "R3", "R5"]
    assert pose.provenance["extended"] is True and pose.provenance["requested"] == ["R3", "R5"]
    assert pose.name == "A+swap[L0,R3,R5]<-B"


def test_extension_must_make_both_directions_feasible():
    a, b = constructed()

    def feasible(q):
        # A←B is always fine; B←A (A's elbow R3 with B's shoulder roll R1) collides unless R1 comes from A too.
        return ["self-collision"] if q[R[3]] == a.values[R[3]] and q[R[1]] == b.values[R[1]] else []

    assert swap_poses(a, b, k=2, feasible=feasible)[0].provenance["extended"] is False
    forward, reverse = swap_poses(a, b, k=2, both_directions=True, feasible=feasible)
    # Extended in ranking order (L0 0.5, then R1 0.3) until the reverse direction is feasible as well.
    assert forward.provenance["joints"] == reverse.provenance["joints"] == ["L0", "R1", "R3", "R5"]
    assert reverse.provenance["extended"] and forward.provenance["extended"]


def test_named_joints_are_used_as_given_and_the_control_avoids_them():
    a, b = constructed()
    plan = plan_swap(a.values, b.values, joints=[joint_index("right_elbow_joint")])
    assert plan.joints == (R[3],)
    control = plan_swap(a.values, b.values, joints=[R[3]], control=True)
    assert control.joints == (R[6],)
    assert swap_name("teleop_default", "right_sim", [R[3], R[5]]) == "teleop_default+swap[R3,R5]<-right_sim"


def test_identical_poses_cannot_be_swapped():
    a, _ = constructed()
    with pytest.raises(ValueError, match="do not differ"):
        plan_swap(a.values, a.values.copy())


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=DOF, max_size=DOF), st.integers(1, 4))
def test_swapped_joints_are_at_least_as_divergent_as_the_rest_of_their_arm(diff, k):
    a = np.zeros(DOF)
    b = np.asarray(diff)
    if not np.any(np.abs(b[:14]) > 1e-9):
        return
    plan = plan_swap(a, b, k=k)
    d = np.abs(b)
    side = "left" if plan.joints[0] in group_indices("left", "arm") else "right"
    rest = [j for j in group_indices(side, "arm") if j not in plan.joints]
    assert all(d[j] >= d[r] for j in plan.joints for r in rest)
    try:
        control = plan_swap(a, b, k=k, control=True)
    except ValueError:  # every differing joint of the arm is already in the intervention
        assert all(d[r] <= 1e-9 for r in rest)
        return
    assert not set(control.joints) & set(plan.joints)
    others = [j for j in rest if j not in control.joints and d[j] > 1e-9]
    assert all(d[j] <= d[o] for j in control.joints for o in others)


def test_cli_swap_between_teleop_default_and_right_sim_of_the_default_set(tmp_path, monkeypatch):
    poses = tmp_path / "poses.json"
    assert run(monkeypatch, "build", "--out", poses).exit_code == 0
    out = tmp_path / "swaps.json"
    result = run(monkeypatch, "swap", "--base", "teleop_default", "--source", "right_sim", "--joints", "R3,R5",
                 "--control", "--both-directions", "--poses", poses, "--out", out)
    assert result.exit_code == 0, result.output
    assert f"wrote 6 poses to {out}" in result.stdout
    written = load_pose_set(out)
    assert list(written)[:2] == ["teleop_default", "right_sim"]
    swaps = [p for p in written.values() if p.provenance.get("method") == "swap"]
    assert [p.name for p in swaps] == [
        "teleop_default+swap[R3,R5]<-right_sim", "right_sim+swap[R3,R5]<-teleop_default",
        "teleop_default+swap[R0,R6]<-right_sim", "right_sim+swap[R0,R6]<-teleop_default",
    ]
    for pose in swaps:
        base = written[pose.provenance["base"]]
        assert np.count_nonzero(pose.values != base.values) == 2, pose.name

    auto = run(monkeypatch, "swap", "--base", "teleop_default", "--source", "right_sim", "--poses", poses,
               "--out", tmp_path / "auto.json")
    assert auto.exit_code == 0, auto.output
    (intervention,) = [p for p in load_pose_set(tmp_path / "auto.json").values() if p.provenance.get("method") == "swap"]
    assert len(intervention.provenance["joints"]) >= 2, "teleop_default and right_sim must differ"


def test_cli_mirror_writes_the_pose_and_its_mirror_image(tmp_path, monkeypatch):
    poses = tmp_path / "poses.json"
    assert run(monkeypatch, "build", "--out", poses).exit_code == 0
    out = tmp_path / "mirrored.json"
    result = run(monkeypatch, "mirror", "teleop_default", "--poses", poses, "--out", out)
    assert result.exit_code == 0, result.output
    assert f"wrote 2 poses to {out}" in result.stdout
    doc = json.loads(out.read_text())
    original, mirrored = (np.array(p["values"]) for p in doc["poses"])
    assert doc["poses"][1]["name"] == "teleop_default+mirror"
    assert doc["poses"][1]["provenance"] == {"method": "mirror", "base": "teleop_default"}
    embodiment = load_embodiment()
    np.testing.assert_allclose(mirrored, embodiment.mirror(original))
    np.testing.assert_allclose(embodiment.mirror(mirrored), original)
    np.testing.assert_allclose(mirrored[group_indices("left", "arm")[0]], original[group_indices("right", "arm")[0]])
