"""PCA of initial states and the PCA pose map (PNG + JSON)."""

import json

import numpy as np
import pytest
from PIL import Image

from handprior.embodiment import DOF
from handprior.poses.defaults import shipped_default_set, shipped_inputs
from handprior.embodiment import ARM_INDICES
from handprior.poses.pca import fit_pca
from handprior.poses.posefile import save_pose_set
from test_poses_build import write_first_frames

from cli_helpers import run_poses as run


def test_fit_is_orthonormal_sign_fixed_and_explains_the_variance():
    rng = np.random.default_rng(0)
    states = rng.normal(size=(50, DOF)) * np.linspace(0.05, 1.0, DOF)
    fit = fit_pca(states)
    np.testing.assert_allclose(fit.components @ fit.components.T, np.eye(len(fit.components)), atol=1e-10)
    assert np.all(np.diff(fit.explained_variance) <= 1e-12)
    assert fit.explained_variance_ratio.sum() == pytest.approx(1.0)
    largest = np.abs(fit.components).argmax(axis=1)
    assert np.all(fit.components[np.arange(len(largest)), largest] > 0)
    np.testing.assert_allclose(fit.project(fit.mean), 0, atol=1e-12)
    # Projections of the fitted states have the explained variance along each component.
    np.testing.assert_allclose(fit.project(states).var(axis=0, ddof=1), fit.explained_variance, rtol=1e-8)

    arms = fit_pca(states, arms_only=True)
    assert arms.arms_only and arms.components.shape[1] == 14
    assert np.all(arms.direction(1)[14:] == 0) and np.linalg.norm(arms.direction(1)[ARM_INDICES]) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="at least 2"):
        fit_pca(states[:1])


def test_pca_without_datasets_fits_the_pose_set_and_says_so(tmp_path, monkeypatch):
    poses = save_pose_set(shipped_default_set(), tmp_path / "poses.json")
    png = tmp_path / "map" / "pca.png"
    result = run(monkeypatch, "pca", poses, "--out", png)
    assert result.exit_code == 0, result.output
    json_path = png.with_suffix(".json")
    assert f"wrote {png} and {json_path}" in result.stdout
    assert Image.open(png).size[0] > 800
    doc = json.loads(json_path.read_text())
    assert doc["schema"] == "handprior.pca/1"
    assert doc["fit"]["on"] == f"the 17 poses of {poses} (no --dataset given)"
    kinds = {p["name"]: p["kind"] for p in doc["points"]}
    assert [n for n, k in kinds.items() if k == "training"] == [f"pose0{i}" for i in range(1, 9)]
    assert sum(k == "evaluation" for k in kinds.values()) == 9
    values = np.array([p.values for p in shipped_default_set().values()])
    fit = fit_pca(values)
    for point in doc["points"]:
        expected = fit.project(shipped_default_set()[point["name"]].values)[:2]
        np.testing.assert_allclose([point["pc1"], point["pc2"]], expected, atol=1e-9)


def test_pca_fits_on_the_datasets_first_frames_and_adds_their_means(tmp_path, monkeypatch):
    inputs = shipped_inputs()
    sim = write_first_frames(tmp_path / "P_sim", inputs.training.states, inputs.training.apple_locations)
    real = write_first_frames(tmp_path / "P_real", inputs.real.states, inputs.real.apple_locations)
    poses = save_pose_set(shipped_default_set(), tmp_path / "poses.json")
    png = tmp_path / "pca.png"
    result = run(monkeypatch, "pca", poses, "--dataset", sim, "--dataset", real, "--arms-only", "--out", png)
    assert result.exit_code == 0, result.output
    doc = json.loads(png.with_suffix(".json").read_text())
    assert doc["fit"]["space"] == "arms" and doc["fit"]["n_samples"] == len(inputs.training) + len(inputs.real)
    assert doc["fit"]["on"] == f"{doc['fit']['n_samples']} first frames of {sim}, {real}"
    means = {p["name"]: (p["pc1"], p["pc2"]) for p in doc["points"] if p["kind"] == "dataset_mean"}
    assert set(means) == {"P_sim", "P_real"}
    fit = fit_pca(np.concatenate([inputs.training.states, inputs.real.states]), arms_only=True)
    np.testing.assert_allclose(means["P_real"], fit.project(inputs.real.states.mean(axis=0))[:2], atol=1e-6)
    # Every dataset's first frames are projected too (the training starts of the report's Fig. 5a).
    starts = {s["dataset"]: np.column_stack([s["pc1"], s["pc2"]]) for s in doc["starts"]}
    assert set(starts) == {"P_sim", "P_real"} and len(starts["P_sim"]) == len(inputs.training)
    np.testing.assert_allclose(starts["P_sim"], fit.project(inputs.training.states)[:, :2], atol=1e-6)
    np.testing.assert_allclose(starts["P_real"].mean(axis=0), means["P_real"], atol=1e-6)
