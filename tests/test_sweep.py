"""``handprior sweep``: grids over the PCA plane or two joints, refusals with reasons, heat maps from a real run."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import RUNNER, app, report_h_priors

from handprior.cli import _common
from handprior.embodiment import DOF, joint_index
from handprior.poses import sweep
from handprior.poses.pca import fit_pca


def test_a_plane_grid_spans_the_training_spread_in_pca_coordinates():
    rng = np.random.default_rng(0)
    states = np.zeros((50, DOF))
    states[:, joint_index("R3")] = rng.normal(0.3, 0.2, 50)
    states[:, joint_index("L0")] = rng.normal(-0.1, 0.05, 50)
    fit = fit_pca(states, arms_only=True)
    x, y, values = sweep.plane_grid(fit, states.mean(axis=0), (5, 3), span_sd=2.0)
    assert values.shape == (3, 5, DOF)
    sd = np.sqrt(fit.explained_variance[:2])
    assert x[[0, -1]].tolist() == pytest.approx([-2 * sd[0], 2 * sd[0]])
    assert y[[0, -1]].tolist() == pytest.approx([-2 * sd[1], 2 * sd[1]])
    assert fit.project(values[2, 4])[:2].tolist() == pytest.approx([x[4], y[2]])
    with pytest.raises(ValueError, match="mean"):
        sweep.plane_grid(fit, np.zeros(DOF), (3, 3))


def test_a_refused_point_keeps_its_reason_and_the_rest_are_checked():
    base = np.zeros(DOF)
    x, y, values = sweep.joint_grid(base, (joint_index("R3"), joint_index("R5")), (3, 2), span=1.0)
    assert values[1, 2, joint_index("R3")] == 1.0 and values[0, 0, joint_index("R5")] == -1.0

    def problems(q):
        return [f"R3 = {q[joint_index('R3')]:.1f} too low"] if q[joint_index("R3")] < 0 else []

    seen = []
    grid = sweep.checked_grid("joints", sweep.joint_axes((10, 12)), (x, y, values), problems,
                              lambda done, total: seen.append(done))
    assert seen == list(range(1, 7))
    assert grid.refused() == {"sweep_r0_c0": "R3 = -1.0 too low", "sweep_r1_c0": "R3 = -1.0 too low"}
    assert sorted(grid.pose_set()) == ["sweep_r0_c1", "sweep_r0_c2", "sweep_r1_c1", "sweep_r1_c2"]
    assert grid.pose_set()["sweep_r1_c2"].provenance == {"method": "sweep", "kind": "joints", "axes": list(grid.axes),
                                                          "x": 1.0, "y": 1.0}
    with pytest.raises(ValueError, match="5x5"):
        sweep.parse_grid("5 by 5")


def test_sweep_refuses_infeasible_points_and_draws_both_heat_maps(monkeypatch, tmp_path):
    monkeypatch.setattr(_common.err, "width", 10_000)
    out = tmp_path / "sweep"
    # +1.2 rad of R3 from teleop_default (elbow at 1.50 rad) leaves the elbow's upper limit (2.09 rad): those points
    # are refused, naming the joint; the rest run.
    # The left-handed expert: its H over the report's 30-step window differs from the whole 40-step episode's.
    result = RUNNER.invoke(app, ["sweep", "--policy", "lefty=scripted?hand=left", "--joints", "R3,R5", "--base",
                                 "teleop_default", "--grid", "3x2", "--span", "1.2", "--episodes", "1", "--max-steps", "40",
                                 "--cameras", "cam_high", "--image-size", "32", "--workers", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "sweep.json").read_text())
    refused = [p for p in doc["points"] if "refused" in p]
    evaluated = [p for p in doc["points"] if "refused" not in p]
    assert refused and evaluated
    assert all("right_elbow_joint (R3)" in p["refused"] for p in refused if p["col"] == 2)
    assert all(p["n"] == 2 and p["success_rate"] == 0.0 for p in evaluated)  # 40 steps: nobody finishes
    # sweep.json's H_prior is the report's on the same episodes with the same (default) window
    reported = report_h_priors([out / "run"], tmp_path)
    assert doc["window"] == 30 and len(reported) == len(evaluated)
    for p in evaluated:
        assert p["h_prior"] == pytest.approx(reported[("lefty", p["name"])], abs=1e-9)
    assert any(abs(p["h_prior"]) > 0.1 for p in evaluated)
    assert "refused sweep_r0_c2: right_elbow_joint (R3)" in result.stderr
    for name in ("success.png", "h_prior.png"):
        assert (out / name).read_bytes().startswith(b"\x89PNG")


def test_pose_names_on_a_crowded_map_cover_neither_each_other_nor_the_cell_values():
    """The sweep's pose names (like sweep's left_sim and pose07, 0.05 rad apart) are placed, not offset by a fixed
    amount: no two label boxes overlap, nor a label and a value text the caller asks to keep free."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from handprior.poses.label_layout import overlap, place_labels, text_boxes

    fig = Figure(figsize=(6, 5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.set_xlim(-1, 1)
    ax.set_ylim(-1, 1)
    xy = np.array([[0.0, -0.2], [0.05, -0.22], [0.02, -0.18], [0.1, -0.25], [-0.05, -0.2], [0.5, 0.5]])
    names = ["left_sim", "pose07", "dataset_mean", "right_real", "pose06", "alone"]
    ax.scatter(xy[:, 0], xy[:, 1])
    values = [ax.text(0.02, -0.3, "+0.03", fontsize=6.5, ha="center", va="top")]
    fig.tight_layout()
    avoid = text_boxes(fig, values)
    boxes = place_labels(fig, ax, xy, names, np.full(len(names), 5.0), 6.5, avoid=avoid)
    assert len(boxes) == len(names)
    assert all(overlap(a, b) == 0 for i, a in enumerate(boxes) for b in boxes[i + 1:])
    assert all(overlap(a, b) == 0 for a in boxes for b in avoid)
    # what the fixed offset (4, 3) points drew: the first two names overlapped
    fixed = []
    for (x, y), name in zip(xy[:2], names[:2]):
        t = ax.annotate(name, (x, y), xytext=(4, 3), textcoords="offset points", fontsize=6.5)
        fixed += text_boxes(fig, [t])
    assert overlap(*fixed) > 0
