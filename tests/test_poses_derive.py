"""Pose derivations as pure functions, and the built-in demonstration designs they are derived from."""

import numpy as np
import pytest

from handprior.embodiment import DEFAULT_POSE, DOF, load_embodiment
from handprior.poses import derive
from handprior.poses.builtin_datasets import (
    COUPLED,
    COUPLED_POSE_JITTER,
    DESIGNS,
    DIVERSIFIED,
    LEFT_SIM_NOMINAL,
    REAL,
    REAL_POSE_JITTER,
    REAL_START_POSES,
    RIGHT_SIM_NOMINAL,
    TELEOP_POSE_JITTER,
    TELEOP_SYSTEM_DEFAULT,
)
from handprior.poses.diversified import diversified_poses
from handprior.poses.initial_states import EpisodeRef, InitialStates
from handprior.poses.pca import fit_pca


def states(values, locations, name="ds") -> InitialStates:
    values = np.asarray(values, dtype=float)
    refs = tuple(EpisodeRef(name, i, seed=100 + i) for i in range(len(values)))
    return InitialStates(name, values, tuple(locations), refs)


def always_feasible(q):
    return []


def test_pose_mean_is_the_joint_wise_mean_of_pose01_to_pose08():
    poses = diversified_poses()
    pose = derive.mean_pose("pose_mean", poses)
    np.testing.assert_allclose(pose.values, np.mean(list(poses.values()), axis=0))
    assert pose.provenance == {"method": "mean", "of": [f"pose0{i}" for i in range(1, 9)]}


def test_zero_is_zero_when_feasible_and_otherwise_the_smallest_move_towards_the_reference():
    assert not derive.zero_pose(always_feasible, DEFAULT_POSE, "default").provenance["adjusted"]
    np.testing.assert_array_equal(derive.zero_pose(always_feasible, DEFAULT_POSE, "default").values, np.zeros(DOF))

    def elbows_must_bend(q):  # infeasible until both elbows are at least 30 % of the way to the default's
        return [] if q[3] <= 0.3 * DEFAULT_POSE[3] - 1e-12 else ["left_elbow_link touches the table"]

    pose = derive.zero_pose(elbows_must_bend, DEFAULT_POSE, "default")
    assert pose.provenance["adjusted"] is True and pose.provenance["toward"] == "default"
    assert pose.provenance["fraction"] == pytest.approx(0.31)
    assert pose.provenance["problems_at_zero"] == ["left_elbow_link touches the table"]
    np.testing.assert_allclose(pose.values, 0.31 * DEFAULT_POSE)


def test_means_and_chosen_episodes_of_target_locations():
    values = np.arange(5 * DOF, dtype=float).reshape(5, DOF) / 100
    ds = states(values, ["left", "right", "center", "right", "left"])
    right = derive.initial_state_mean("right_sim", ds, "right")
    np.testing.assert_allclose(right.values, values[[1, 3]].mean(axis=0))
    assert right.provenance == {"method": "initial_state_mean", "dataset": "ds", "target": "right", "episodes": 2}
    np.testing.assert_allclose(derive.initial_state_mean("dataset_mean", ds).values, values.mean(axis=0))

    first = derive.chosen_initial_state("right_real", ds, "right")
    np.testing.assert_array_equal(first.values, values[1])
    assert first.provenance["episode"] == {"dataset": "ds", "episode_index": 1, "seed": 101}
    np.testing.assert_array_equal(derive.chosen_initial_state("left_real", ds, "left", 1).values, values[4])
    with pytest.raises(ValueError, match="no episode at position 2"):
        derive.chosen_initial_state("left_real", ds, "left", 2)
    with pytest.raises(ValueError, match="no episodes with apple_location 'nowhere'"):
        derive.initial_state_mean("x", ds, "nowhere")


def test_teleop_default_is_the_right_target_start_farthest_from_their_mean_in_the_right_arm():
    rng = np.random.default_rng(0)
    near = RIGHT_SIM_NOMINAL + rng.normal(0.0, 0.3, (20, DOF))
    far_left_arm = RIGHT_SIM_NOMINAL.copy()
    far_left_arm[0:7] += 3.0  # far in the left arm only: not the rule's distance
    values = np.vstack([near[:10], far_left_arm, TELEOP_SYSTEM_DEFAULT, near[10:], TELEOP_SYSTEM_DEFAULT + 0.01])
    ds = states(values, ["right"] * 11 + ["center"] + ["right"] * 11)
    teleop = derive.outlying_initial_state("teleop_default", ds, "right", "right")
    # The centre-target start at the default posture is not a candidate; the right-target one (last) is.
    np.testing.assert_array_equal(teleop.values, values[-1])
    assert teleop.provenance["episode"]["episode_index"] == len(values) - 1
    assert "farthest from their mean in the right arm" in teleop.provenance["rule"]
    with pytest.raises(ValueError, match="no episodes with apple_location 'left'"):
        derive.outlying_initial_state("teleop_default", ds, "left", "right")


def test_the_teleop_default_posture_differs_from_right_sim_on_the_elbow_and_wrist_pitch():
    diff = np.abs(TELEOP_SYSTEM_DEFAULT - RIGHT_SIM_NOMINAL)
    assert diff[10] > 1.3 and diff[12] > 1.3  # R3 right_elbow_joint, R5 right_wrist_pitch_joint
    others = [7, 8, 9, 11, 13]
    assert diff[others].max() < 0.39 and diff[[7, 13]].max() < diff[[8, 9, 11]].min()
    assert not diff[:7].any() and not load_embodiment().limit_violations(TELEOP_SYSTEM_DEFAULT)


def test_synthetic_unseen_extrapolates_the_arms_beyond_the_farthest_training_state_and_keeps_the_hands():
    poses = diversified_poses()
    training = states(list(poses.values()), ["left"] * len(poses), name="pose01-08")
    base = derive.mean_pose("pose_mean", poses)
    pose = derive.pca_extrapolation("synthetic_unseen", base, training, always_feasible, factor=1.5)
    fit = fit_pca(training.states, arms_only=True)
    coordinates = fit.project(training.states)[:, 0]
    extreme = coordinates[np.argmax(np.abs(coordinates))]
    assert fit.project(pose.values)[0] == pytest.approx(1.5 * extreme)
    np.testing.assert_allclose(fit.project(pose.values)[1:], fit.project(base.values)[1:], atol=1e-12)
    np.testing.assert_array_equal(pose.values[14:], base.values[14:])
    assert pose.provenance["factor_reached"] == 1.5 and pose.provenance["backed_off"] is False


def test_an_infeasible_extrapolation_backs_off_towards_the_base_and_records_it():
    poses = diversified_poses()
    training = states(list(poses.values()), ["left"] * len(poses))
    base = derive.mean_pose("pose_mean", poses)
    fit = fit_pca(training.states, arms_only=True)
    coordinates = fit.project(training.states)[:, 0]
    extreme = coordinates[np.argmax(np.abs(coordinates))]

    def not_past_1_2(q):
        return [] if abs(fit.project(q)[0]) <= 1.2 * abs(extreme) + 1e-9 else ["wrist hits the table"]

    pose = derive.pca_extrapolation("synthetic_unseen", base, training, not_past_1_2, factor=1.5)
    assert pose.provenance["backed_off"] is True
    assert 1.0 < pose.provenance["factor_reached"] <= 1.2

    with pytest.raises(ValueError, match="beyond the range"):
        derive.pca_extrapolation("synthetic_unseen", base, training,
                                 lambda q: [] if abs(fit.project(q)[0]) <= 0.5 * abs(extreme) else ["collides"])


def test_nominal_coupled_poses_are_mirror_images_and_target_coupled():
    embodiment = load_embodiment()
    np.testing.assert_allclose(embodiment.mirror(RIGHT_SIM_NOMINAL), LEFT_SIM_NOMINAL)
    for values in REAL_START_POSES.values():
        assert not embodiment.limit_violations(values)
    # The active arm is raised forward (shoulder pitch negative), the idle one is not.
    assert RIGHT_SIM_NOMINAL[7] < -0.3 and RIGHT_SIM_NOMINAL[0] == 0.0
    assert LEFT_SIM_NOMINAL[0] < -0.3 and LEFT_SIM_NOMINAL[7] == 0.0


def test_designs_have_the_papers_sizes_and_fixed_seeds():
    assert COUPLED.num_episodes() == 306 and DIVERSIFIED.num_episodes() == 304
    assert {p.name: (p.locations, p.hand) for p in COUPLED.parts} == {
        "left_sim": (("left", "center"), "left"), "right_sim": (("right", "center"), "right"),
        "teleop_system_default": (("right",), "right"),
    }
    assert [p.pose_jitter for p in COUPLED.parts] == [COUPLED_POSE_JITTER, COUPLED_POSE_JITTER, TELEOP_POSE_JITTER]
    assert COUPLED.num_episodes("derivation") == COUPLED.num_episodes(), "the coupled poses are the trained data's"
    assert REAL.cameras == "high" and REAL.parts[0].pose_jitter == REAL_POSE_JITTER > COUPLED_POSE_JITTER
    assert REAL.parts[0].variation > 0 and set(REAL.parts[0].poses) == set(REAL_START_POSES)
    seeds = [part.seed for design in DESIGNS.values() for part in design.parts]
    assert len(set(seeds)) == len(seeds)


def test_collect_configs_point_each_part_at_its_own_directory(tmp_path):
    from handprior.designs.collect import collect_configs

    configs = collect_configs(COUPLED, tmp_path, size="derivation", cameras="none")
    assert [c.out for c in configs] == [tmp_path / "coupled" / part for part in
                                        ("left_sim", "right_sim", "teleop_system_default")]
    assert [c.episodes for c in configs] == [p.derivation_episodes for p in COUPLED.parts]
    assert all(c.cameras == "none" for c in configs)
    assert [c.hand for c in configs] == ["left", "right", "right"]
    assert collect_configs(REAL, tmp_path)[0].cameras == "high"
    np.testing.assert_allclose(configs[1].poses["right_sim"], RIGHT_SIM_NOMINAL)


def test_poses_derivations_do_not_import_the_simulator():
    import subprocess
    import sys

    probe = (
        "import sys\n"
        "import handprior.poses.defaults, handprior.poses.divergence, handprior.poses.augment, handprior.poses.pca_map\n"
        "import handprior.interventions.pose_swap, handprior.interventions.pose_conditions\n"
        "print(sorted(m for m in ('mujoco', 'handprior.sim.env', 'handprior.evaluation.collect') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"

