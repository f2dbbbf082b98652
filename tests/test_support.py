"""Distance to the training support and the logistic risk model (``handprior poses risk``)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import report_h_priors, run_poses

from handprior.embodiment import DOF, joint_index
from handprior.evaluation.store import RolloutStore
from handprior.embodiment import ARM_INDICES
from handprior.poses.support import (
    TrainingSupport,
    fit_risk,
    ledoit_wolf,
    rank_correlation,
)


def _training_states(n: int = 40, seed: int = 0) -> np.ndarray:
    """First frames jittered around one pose: R3 spreads ten times more than every other arm joint."""
    rng = np.random.default_rng(seed)
    states = np.zeros((n, DOF))
    states[:, ARM_INDICES] = rng.normal(0.0, 0.01, size=(n, len(ARM_INDICES)))
    states[:, joint_index("R3")] = rng.normal(0.0, 0.1, size=n)
    return states


def test_shrinkage_keeps_a_covariance_of_fewer_states_than_joints_invertible():
    x = np.random.default_rng(1).normal(size=(5, 14))
    covariance, alpha = ledoit_wolf(x)
    assert 0 < alpha <= 1
    assert np.linalg.eigvalsh(covariance).min() > 0


def test_mahalanobis_measures_in_the_training_spread_and_knn_in_radians():
    support = TrainingSupport.fit(_training_states(), k=1)
    along_spread, across_spread = np.zeros(DOF), np.zeros(DOF)
    along_spread[joint_index("R3")] = 0.2
    across_spread[joint_index("R5")] = 0.2
    assert support.mahalanobis(along_spread) < support.mahalanobis(across_spread) / 3
    nearest = np.sort(np.linalg.norm(_training_states()[:, ARM_INDICES] - across_spread[ARM_INDICES], axis=1))[0]
    assert support.knn(across_spread) == pytest.approx(nearest)
    training = _training_states()[3]
    assert support.knn(training) == pytest.approx(0.0, abs=1e-12)
    assert support.mahalanobis(np.stack([training, across_spread])).shape == (2,)


def test_the_logistic_fit_recovers_a_planted_slope_and_survives_separation():
    rng = np.random.default_rng(2)
    d = rng.uniform(0, 6, size=4000)
    success = (rng.random(4000) < 1 / (1 + np.exp(-(2.0 - 1.0 * d)))).astype(float)
    fit = fit_risk(d, success, "mahalanobis", n_poses=10)
    assert fit.intercept == pytest.approx(2.0, abs=0.25) and fit.slope == pytest.approx(-1.0, abs=0.12)
    assert fit.risk(np.array([0.0, 6.0])).tolist() == pytest.approx([1 - fit.success_probability(0.0),
                                                                     1 - fit.success_probability(6.0)])
    separated = fit_risk(np.array([0.0, 1, 2, 3]), np.array([1.0, 1, 0, 0]), "knn", n_poses=4)
    assert separated.slope is not None and np.isfinite(separated.slope) and separated.slope < 0
    constant = fit_risk(np.array([0.0, 1, 2]), np.array([1.0, 1, 1]), "knn", n_poses=3)
    assert constant.slope is None and 0.5 < constant.success_probability(5.0) < 1


def test_rank_correlation_needs_three_distinct_points():
    assert rank_correlation([1, 2, 3, 4], [4, 3, 2, 1])["rho"] == pytest.approx(-1.0)
    assert rank_correlation([1, 2], [2, 1])["rho"] is None


def _store(path, outcomes: dict[str, tuple[np.ndarray, list[bool]]], steps: int = 2) -> None:
    """A rollout store whose episodes start at the given poses with the given outcomes (two steps each, or
    ``steps`` > 30: then the right arm moves more on the first 30 steps and the left arm much more after them)."""
    with RolloutStore(path) as store:
        for pose, (values, successes) in outcomes.items():
            for k, success in enumerate(successes):
                location = "left" if k % 2 == 0 else "right"
                row = {"policy": "W", "pose": pose, "pose_values": list(values), "apple_location": location,
                       "condition": "none", "full_observation": True, "episode_index": k // 2, "seed": k,
                       "status": "ok", "success": success, "hand": location, "control_hz": 20.0}
                q = np.tile(values, (steps, 1)).astype(np.float32)
                a = q.copy()
                a[:, 7 if location == "right" else 0] += 0.1
                if steps > 30:
                    a[:30, 7] += 0.05  # a right-hand prior in the window
                    a[30:, 0] += 0.3 + 0.02 * k  # and a left-hand one after it
                store.commit_episode(row, {"q": q, "a": a})


def test_poses_risk_fits_runs_and_predicts_new_poses(monkeypatch, tmp_path):
    from handprior.poses.initial_states import (
        EpisodeRef,
        InitialStates,
        save_initial_states,
    )

    states = _training_states()
    near, far = np.zeros(DOF), np.zeros(DOF)
    far[joint_index("R5")] = 0.3
    middle = far / 2
    _store(tmp_path / "run", {"near": (near, [True] * 6), "middle": (middle, [True, True, False, True, False, False]),
                              "far": (far, [False] * 6)})
    _store(tmp_path / "sweep", {"sweep_0": (far * 0.8, [False, False])})
    refs = tuple(EpisodeRef("training", i) for i in range(len(states)))
    save_initial_states({"training": InitialStates("training", states, ("left",) * len(states), refs)},
                        tmp_path / "support.json")
    poses = tmp_path / "new.json"
    poses.write_text(json.dumps({"schema": "handprior.poses/1", "poses": [
        {"name": "new_near", "values": list(near), "provenance": {"method": "test"}},
        {"name": "new_far", "values": list(far * 1.2), "provenance": {"method": "test"}}]}))
    result = run_poses(monkeypatch, "risk", poses, "--initial-states", tmp_path / "support.json", "--run", tmp_path / "run",
                       "--held-out", tmp_path / "sweep", "--out", tmp_path / "risk.json", "--json")
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "risk.json").read_text())
    assert doc["fit"]["slope"] < 0 and doc["fit"]["n_episodes"] == 18 and doc["fit"]["n_poses"] == 3
    risk = {p["pose"]: p["risk"] for p in doc["predictions"]}
    assert risk["new_near"] < 0.5 < risk["new_far"]
    assert doc["rank_correlation"]["success_rate_vs_mahalanobis"]["rho"] == pytest.approx(-1.0)
    assert doc["held_out"]["n_episodes"] == 2 and doc["held_out"]["brier"] < 0.5
    assert (tmp_path / "risk.png").read_bytes().startswith(b"\x89PNG")


def test_risks_h_prior_is_the_reports_over_the_same_window(monkeypatch, tmp_path):
    """risk.json's |H_prior| per start pose is the report's on the same runs with the same (default) window: the
    other arm's late motion (after step 30) would change it if risk scored a longer window."""
    from handprior.poses.initial_states import EpisodeRef, InitialStates, save_initial_states

    states = _training_states()
    far = np.zeros(DOF)
    far[joint_index("R5")] = 0.3
    _store(tmp_path / "run", {"near": (np.zeros(DOF), [True] * 4), "far": (far, [False, True, False, False])},
           steps=100)
    refs = tuple(EpisodeRef("training", i) for i in range(len(states)))
    save_initial_states({"training": InitialStates("training", states, ("left",) * len(states), refs)},
                        tmp_path / "support.json")
    result = run_poses(monkeypatch, "risk", "--initial-states", tmp_path / "support.json", "--run", tmp_path / "run",
                       "--out", tmp_path / "risk.json", "--json")
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "risk.json").read_text())
    reported = report_h_priors([tmp_path / "run"], tmp_path)
    assert doc["window"] == 30 and {(p["policy"], p["pose"]) for p in doc["points"]} == set(reported)
    for p in doc["points"]:
        assert p["abs_h_prior"] == pytest.approx(abs(reported[(p["policy"], p["pose"])]), abs=1e-9)
    assert all(reported[(p["policy"], p["pose"])] > 0.01 for p in doc["points"])  # the window's right-hand prior
