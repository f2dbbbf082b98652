"""The default 17-pose set: shipped package data, its derivation, --from-dataset, --regenerate, and `poses check`."""

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from handprior.data.writer import DatasetWriter
from handprior.embodiment import DOF, JOINT_NAMES, group_indices
from handprior.poses import defaults
from handprior.poses.builtin_datasets import COUPLED, DIVERSIFIED, REAL
from handprior.poses.check import SimulatorChecks
from handprior.poses.initial_states import load_initial_states
from handprior.poses.posefile import Pose, PoseSet, load_pose_set

from cli_helpers import run_poses as run


@pytest.fixture(scope="module")
def simulator():
    return SimulatorChecks()


def test_build_without_arguments_writes_the_17_shipped_poses_quickly_without_mujoco(tmp_path):
    out = tmp_path / "poses.json"
    probe = (
        "import sys; from handprior.cli import main; sys.argv = ['handprior', 'poses', 'build', '--out', sys.argv[1]]\n"
        "try:\n    main()\nexcept SystemExit as exit:\n    assert not exit.code, exit.code\n"
        "print('mujoco imported' if 'mujoco' in sys.modules else 'mujoco not imported')"
    )
    started = time.monotonic()
    done = subprocess.run([sys.executable, "-c", probe, str(out)], capture_output=True, text=True, timeout=60)
    elapsed = time.monotonic() - started
    assert done.returncode == 0, done.stderr
    assert elapsed <= 10.0
    assert f"wrote 17 poses to {out}" in done.stdout
    assert "mujoco not imported" in done.stdout
    poses = load_pose_set(out)
    assert tuple(poses) == defaults.DEFAULT_POSE_NAMES
    assert poses.as_json() == defaults.shipped_default_set().as_json()


def test_provenance_names_inputs_and_holds_no_pose_arrays():
    def arrays(value):
        if isinstance(value, dict):
            return any(arrays(v) for v in value.values())
        if isinstance(value, list):
            return len(value) == DOF or any(arrays(v) for v in value)
        return False

    poses = defaults.shipped_default_set()
    for pose in poses.values():
        assert pose.provenance.get("method"), pose.name
        assert not arrays(pose.provenance), pose.name
    methods = {name: pose.provenance["method"] for name, pose in poses.items()}
    assert methods == {
        **{f"pose0{i}": "diversified" for i in range(1, 9)},
        "pose_mean": "mean", "zero": "zero", "left_sim": "initial_state_mean", "right_sim": "initial_state_mean",
        "teleop_default": "initial_state", "dataset_mean": "initial_state_mean", "left_real": "initial_state",
        "right_real": "initial_state", "synthetic_unseen": "pca_extrapolation",
    }
    assert poses["teleop_default"].provenance["episode"]["dataset"] == "builtin:coupled/teleop_system_default"
    assert poses["right_real"].provenance["dataset"] == "builtin:real"


def test_the_derivations_reproduce_the_shipped_set_from_the_shipped_first_frames(simulator):
    # Within REDERIVATION_TOLERANCE_RAD (1e-9 rad), not bit for bit: synthetic_unseen's SVD differs in its last bits
    # from one CPU's BLAS kernels to another's (6e-16 rad between AVX2 and AVX-512).
    derived = defaults.derive_default_set(defaults.shipped_inputs(), simulator.problems)
    assert defaults.differences_from_shipped(derived) == []
    assert [p.provenance for p in derived.values()] == [p.provenance for p in defaults.shipped_default_set().values()]


def test_the_comparison_with_the_shipped_set_ignores_last_bits_and_names_every_real_difference():
    shipped = defaults.shipped_default_set()
    unseen = shipped["synthetic_unseen"]

    def with_unseen(values=unseen.values, provenance=unseen.provenance):
        return PoseSet(Pose(p.name, values, provenance) if p.name == unseen.name else p for p in shipped.values())

    last_bits = unseen.values.copy()
    last_bits[3] = np.nextafter(last_bits[3], 1.0)
    assert defaults.differences_from_shipped(with_unseen(last_bits)) == []
    assert defaults.compare_with_shipped(with_unseen(last_bits)) == "identical to the shipped default set within 1e-09 rad"
    moved = unseen.values.copy()
    moved[3] += 1e-6
    assert defaults.compare_with_shipped(with_unseen(moved)).splitlines() == [
        "differs from the shipped default set (within 1e-09 rad):",
        f"synthetic_unseen: {JOINT_NAMES[3]} differs by 1e-06 rad (tolerance 1e-09)"]
    moved[5] = np.nan
    assert defaults.differences_from_shipped(with_unseen(moved))[0].startswith(f"synthetic_unseen: {JOINT_NAMES[5]}")
    other_factor = with_unseen(provenance={**unseen.provenance, "factor": 1.4})
    assert defaults.differences_from_shipped(other_factor)[0].startswith("synthetic_unseen: provenance")
    assert defaults.differences_from_shipped(shipped.select(list(shipped)[:-1])) == [
        f"the poses are {', '.join(list(shipped)[:-1])}, not {', '.join(shipped)}"]


def test_the_shipped_first_frames_are_the_builtin_designs_at_derivation_size():
    roles = load_initial_states()
    for role, design in (("coupled", COUPLED), ("real", REAL), ("training", DIVERSIFIED)):
        states = roles[role]
        assert len(states) == design.num_episodes("derivation"), role
        assert states.name == f"builtin:{design.name}"
        assert set(states.sources) == {f"builtin:{design.name}/{part.name}" for part in design.parts}
    coupled = roles["coupled"]
    right_targets = coupled.at_location("right")
    assert {ref.dataset for ref in right_targets.episodes} == {
        "builtin:coupled/right_sim", "builtin:coupled/teleop_system_default"}
    poses = defaults.shipped_default_set()
    np.testing.assert_allclose(poses["right_sim"].values, right_targets.states.mean(axis=0))
    arm = group_indices("right", "arm")
    distance = np.linalg.norm(right_targets.states[:, arm] - right_targets.states[:, arm].mean(axis=0), axis=1)
    np.testing.assert_array_equal(poses["teleop_default"].values, right_targets.states[np.argmax(distance)])
    np.testing.assert_allclose(poses["dataset_mean"].values, coupled.states.mean(axis=0))
    # Without jitter the diversified first frames are pose01–08 themselves (float32-rounded).
    training = roles["training"].states
    pose_values = np.array([poses[f"pose0{i}"].values for i in range(1, 9)])
    assert np.abs(training[:, None, :] - pose_values[None]).min(axis=1).max() < 1e-6


def test_teleop_default_differs_from_right_sim_as_in_the_paper_and_the_auto_swap_picks_r3_r5():
    from handprior.interventions.pose_swap import plan_swap

    poses = defaults.shipped_default_set()
    teleop, right_sim = poses["teleop_default"].values, poses["right_sim"].values
    right_arm = np.abs(teleop - right_sim)[group_indices("right", "arm")]
    # The paper: |ΔR3| = 1.269, |ΔR5| = 1.389, every other right-arm joint < 0.39.
    assert abs(right_arm[3] - 1.269) < 0.15 and abs(right_arm[5] - 1.389) < 0.15, np.round(right_arm, 3)
    assert np.delete(right_arm, [3, 5]).max() < 0.39, np.round(right_arm, 3)
    assert plan_swap(teleop, right_sim, k=2).short_names == ["R3", "R5"]
    assert plan_swap(teleop, right_sim, k=2, control=True).short_names == ["R0", "R6"]


def test_synthetic_unseen_lies_beyond_the_training_range_with_pose_means_hands():
    from handprior.poses.pca import fit_pca

    poses = defaults.shipped_default_set()
    training = load_initial_states()["training"].states
    fit = fit_pca(training, arms_only=True)
    extreme = np.abs(fit.project(training)[:, 0]).max()
    assert abs(fit.project(poses["synthetic_unseen"].values)[0]) == pytest.approx(1.5 * extreme)
    hands = slice(14, 28)
    np.testing.assert_array_equal(poses["synthetic_unseen"].values[hands], poses["pose_mean"].values[hands])


def test_check_passes_on_the_default_set(tmp_path, monkeypatch):
    poses = tmp_path / "poses.json"
    assert run(monkeypatch, "build", "--out", poses).exit_code == 0
    result = run(monkeypatch, "check", poses)
    assert result.exit_code == 0, result.output
    assert "all 17 poses ok" in result.stdout


def write_first_frames(root, states, locations):
    """A state/action-only dataset whose episodes start at ``states`` (2 frames each)."""
    with DatasetWriter(root, fps=20.0, cameras="none") as writer:
        for state, location in zip(states, locations):
            frames = np.repeat(state[None].astype(np.float32), 2, axis=0)
            writer.add_episode(frames, frames, {}, {
                "policy": "expert", "pose": "p", "pose_values": state.tolist(), "apple_location": location,
                "success": True, "hand": "right", "seed": 0,
            })
    return root


def test_from_dataset_derives_the_coupled_poses_from_the_users_dataset(tmp_path, monkeypatch):
    coupled = load_initial_states()["coupled"]
    # The built-in first frames, reordered: left-target episodes last, so "first right-target episode" still holds.
    order = np.argsort([loc == "left" for loc in coupled.apple_locations], kind="stable")
    dataset = write_first_frames(tmp_path / "mine", coupled.states[order], [coupled.apple_locations[i] for i in order])
    out = tmp_path / "poses.json"
    result = run(monkeypatch, "build", "--from-dataset", f"coupled={dataset}", "--out", out)
    assert result.exit_code == 0, result.output
    assert "roles real, training: the built-in first frames" in result.stderr
    derived, shipped = load_pose_set(out), defaults.shipped_default_set()
    assert tuple(derived) == defaults.DEFAULT_POSE_NAMES
    for name in defaults.DEFAULT_POSE_NAMES:
        np.testing.assert_allclose(derived[name].values, shipped[name].values, atol=1e-6, err_msg=name)
    assert derived["right_sim"].provenance["dataset"] == str(dataset)
    assert derived["teleop_default"].provenance["episode"]["dataset"] == str(dataset)
    assert derived["left_real"].provenance == shipped["left_real"].provenance


def test_build_refuses_unknown_roles_and_both_modes(tmp_path, monkeypatch):
    assert run(monkeypatch, "build", "--from-dataset", "teleop=somewhere").exit_code == 2
    assert run(monkeypatch, "build", "--regenerate", "--from-dataset", f"coupled={tmp_path}").exit_code == 2
    missing = run(monkeypatch, "build", "--from-dataset", f"coupled={tmp_path / 'none'}", "--out", tmp_path / "p.json")
    assert missing.exit_code == 1 and "info.json" in missing.stderr


@pytest.mark.slow
def test_regenerate_collects_the_builtin_designs_and_reproduces_the_shipped_files(tmp_path):
    out, inputs = tmp_path / "poses.json", tmp_path / "inputs.json"
    done = subprocess.run(
        [sys.executable, "-m", "handprior", "poses", "build", "--regenerate", "--workers", "2", "--out", str(out),
         "--inputs-out", str(inputs)],
        capture_output=True, text=True, timeout=900,
    )
    assert done.returncode == 0, done.stderr
    assert "identical to the shipped default set within 1e-09 rad" in done.stdout
    assert defaults.differences_from_shipped(load_pose_set(out)) == []
    shipped = json.loads(json.dumps({r: s.as_json() for r, s in load_initial_states().items()}))
    assert {r: s.as_json() for r, s in load_initial_states(inputs).items()} == shipped


@pytest.mark.slow
def test_the_expert_completes_every_default_pose_at_every_location(tmp_path):
    poses = tmp_path / "poses.json"
    assert subprocess.run([sys.executable, "-m", "handprior", "poses", "build", "--out", str(poses)]).returncode == 0
    done = subprocess.run([sys.executable, "-m", "handprior", "poses", "check", str(poses), "--expert"],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "the expert completed all 51 episodes" in done.stdout
