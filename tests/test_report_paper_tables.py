"""Tables I and II of the report, read from the checkpoints and datasets that a run's manifest names."""

from __future__ import annotations

import json
from types import SimpleNamespace

from handprior.report.paper_tables import table1_section, table2_section
from handprior.report.runs import RunRecords


def _dataset(root, episodes):
    meta = root / "meta"
    meta.mkdir(parents=True)
    features = {"observation.state": {"dtype": "float32"}, "observation.images.cam_high": {"dtype": "video"},
                "observation.images.cam_left_wrist": {"dtype": "video"}}
    (meta / "info.json").write_text(json.dumps({"total_episodes": len(episodes), "total_frames": 250, "fps": 20,
                                                "features": features}))
    (meta / "episodes.jsonl").write_text("".join(json.dumps({"episode_index": i, "pose": pose, "tasks": ["pick"]})
                                                 + "\n" for i, pose in enumerate(episodes)))
    return root


def test_tables_come_from_the_mixture_files_and_dataset_metadata(tmp_path):
    dataset = _dataset(tmp_path / "coupled", ["left_sim", "right_sim", "right_sim"])
    checkpoint = tmp_path / "coupled_W"
    checkpoint.mkdir()
    mixture = {"mode": "natural", "sim_ratio": None, "target_share": 1.0, "cameras": ["cam_high", "cam_left_wrist"],
               "datasets": [{"path": str(dataset), "camera_format": "W", "target_task": True, "frames": 250,
                             "natural_share": 1.0, "weight": 1.0}]}
    (checkpoint / "mixture.json").write_text(json.dumps(mixture))
    manifest = {"policies": {"coupled_W": {"spec": f"builtin:{checkpoint}"}, "expert": {"spec": "scripted"}}}
    context = SimpleNamespace(runs=[RunRecords(tmp_path / "run", True, manifest, [])])

    table1 = table1_section(context)
    assert table1.available
    [facts] = table1.data["datasets"]
    assert (facts["episodes"], facts["frames"], facts["cameras"]) == (3, 250, ["cam_high", "cam_left_wrist"])
    assert facts["poses"] == ["left_sim", "right_sim"] and facts["tasks"] == ["pick"]

    table2 = table2_section(context)
    by_policy = {p["policy"]: p["mixture"] for p in table2.data["policies"]}
    assert by_policy["coupled_W"]["datasets"][0]["camera_format"] == "W" and by_policy["expert"] is None
    assert "natural" in table2.body and "100.0%" in table2.body


def test_without_checkpoints_the_tables_say_so(tmp_path):
    context = SimpleNamespace(runs=[RunRecords(tmp_path, True, {"policies": {"e": {"spec": "scripted"}}}, [])])
    assert not table1_section(context).available and not table2_section(context).available


def test_fig1_embeds_the_grid_that_poses_render_writes(tmp_path):
    from typer.testing import CliRunner

    from handprior.cli import _register, app
    from handprior.poses.defaults import shipped_default_set
    from handprior.poses.posefile import PoseSet, save_pose_set
    from handprior.report.paper_figures import fig1_section
    from handprior.report.study import load_study

    _register()
    poses = shipped_default_set()
    pose_file = save_pose_set(PoseSet([poses["teleop_default"], poses["right_sim"]]), tmp_path / "p.json")
    result = CliRunner().invoke(app, ["poses", "render", str(pose_file), "--size", "64", "--out",
                                      str(tmp_path / "poses.png")])
    assert result.exit_code == 0, result.output
    (tmp_path / "study.json").write_text(json.dumps({"poses_png": "poses.png"}))
    section = fig1_section(SimpleNamespace(study=load_study(tmp_path / "study.json")))
    assert section.available and 'src="data:image/png;base64,' in section.body
    assert not fig1_section(SimpleNamespace(study=load_study(_empty_study(tmp_path)))).available


def _empty_study(tmp_path):
    (tmp_path / "empty.json").write_text("{}")
    return tmp_path / "empty.json"
