"""Targeted augmentation poses: ±δ along a principal component, checked by projecting back; shrinking; the CLI."""

import numpy as np
import pytest

from handprior.embodiment import DOF
from handprior.poses.augment import augmentation_poses, default_delta
from handprior.poses.defaults import shipped_default_set
from handprior.poses.pca import fit_pca
from handprior.poses.posefile import Pose, load_pose_set, save_pose_set

from cli_helpers import run_poses as run


@pytest.fixture(scope="module")
def fit():
    rng = np.random.default_rng(1)
    return fit_pca(rng.normal(size=(40, DOF)) * np.linspace(0.1, 0.6, DOF))


@pytest.mark.parametrize("component", [1, 2, 3])
def test_poses_lie_at_plus_minus_k_delta_along_the_component(fit, component):
    center = Pose("right_real", np.full(DOF, 0.1), {})
    poses = augmentation_poses(center, fit, "test", component=component, delta=0.2, n=2)
    assert [p.name for p in poses] == [f"right_real_pc{component}_{s}" for s in ("plus", "minus", "plus2", "minus2")]
    for pose, step in zip(poses, (1, -1, 2, -2)):
        moved = fit.project(pose.values) - fit.project(center.values)
        expected = np.zeros(len(moved))
        expected[component - 1] = 0.2 * step
        np.testing.assert_allclose(moved, expected, atol=1e-12)
        assert pose.provenance["offset"] == pytest.approx(0.2 * step) and not pose.provenance["shrunk"]
        assert pose.provenance["around"] == "right_real" and pose.provenance["component"] == component


def test_an_infeasible_pose_is_pulled_towards_the_centre_and_says_so(fit):
    center = Pose("c", np.zeros(DOF), {})
    origin = fit.project(center.values)[0]

    def near_enough(q):
        return [] if fit.project(q)[0] - origin < 0.15 else ["the hand touches the table"]

    plus, minus = augmentation_poses(center, fit, "test", delta=0.3, feasible=near_enough)
    assert plus.provenance["shrunk"] and 0 < plus.provenance["offset"] < 0.15
    assert plus.provenance["delta"] == 0.3
    assert fit.project(plus.values)[0] - origin == pytest.approx(plus.provenance["offset"])
    assert not minus.provenance["shrunk"] and minus.provenance["offset"] == pytest.approx(-0.3)
    with pytest.raises(ValueError, match="infeasible even at"):
        augmentation_poses(center, fit, "test", delta=0.3, feasible=lambda q: ["always"])


def test_the_default_delta_is_half_a_standard_deviation(fit):
    assert default_delta(fit, 2) == pytest.approx(0.5 * np.sqrt(fit.explained_variance[1]))


def test_cli_augment_around_right_real(tmp_path, monkeypatch):
    poses = save_pose_set(shipped_default_set(), tmp_path / "poses.json")
    out = tmp_path / "poses_aug.json"
    result = run(monkeypatch, "augment", "--around", "right_real", "--delta", "0.15", "--poses", poses, "--out", out)
    assert result.exit_code == 0, result.output
    assert f"wrote 2 poses to {out}" in result.stdout
    written = load_pose_set(out)
    assert list(written) == ["right_real_pc1_plus", "right_real_pc1_minus"]
    # Fitted like `poses pca` without datasets: on the pose set itself, all 28 joints.
    fit = fit_pca(np.array([p.values for p in shipped_default_set().values()]))
    center = shipped_default_set()["right_real"].values
    for pose, sign in zip(written.values(), (1, -1)):
        moved = fit.project(pose.values) - fit.project(center)
        assert moved[0] == pytest.approx(sign * 0.15) and np.allclose(moved[1:], 0, atol=1e-9)
        assert pose.provenance["fit"] == f"the 17 poses of {poses} (no --dataset given)"
