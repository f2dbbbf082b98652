"""``handprior metrics`` end to end on datasets and rollout stores written by the tests."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import typer
from typer.testing import CliRunner

from handprior.cli import _common, _register, app
from handprior.embodiment import DOF
from handprior.evaluation.store import RolloutStore, episode_id
from test_lerobot_reader import make_episodes, write_v21, write_v30

_register()
RUNNER = CliRunner()
CELL_KEYS = {
    "policy", "pose", "condition", "n_episodes", "n_excluded", "success_rate", "success_ci95", "mu_left",
    "mu_center", "mu_right", "h_prior", "h_prior_ci95", "h_target", "h_target_ci95",
    "right_hand_rate_left_target", "left_hand_rate_right_target", "wrong_hand_rate", "bimanual_indecision_rate",
}


def metrics_argv(*args: str) -> list[str]:
    # Typer runs a lone sub-command without its name; once other sub-commands are registered the name is needed.
    is_group = isinstance(typer.main.get_command(app), typer.core.TyperGroup)
    return (["metrics"] if is_group else []) + [str(a) for a in args]


def run(*args, monkeypatch=None):
    if monkeypatch is not None:
        monkeypatch.setattr(_common.err, "width", 10_000)  # no line wrapping inside the messages we match
    return RUNNER.invoke(app, metrics_argv(*args))


@pytest.fixture()
def content():
    rng = np.random.default_rng(0)
    return (make_episodes(rng, n=6, length=24, locations=("left", "right", "center"))
            + make_episodes(rng, n=4, length=24, pose="teleop_default"))


def snapshot(root: Path) -> dict:
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")}


def test_v21_and_v30_with_identical_content_give_identical_json(tmp_path, content):
    v21 = write_v21(tmp_path / "v21", content)
    v30 = write_v30(tmp_path / "v30", content, episodes_per_file=4)
    a, b = run(v21, "--json", "--window", 20), run(v30, "--json", "--window", 20)
    assert a.exit_code == 0, a.stderr
    assert b.exit_code == 0, b.stderr
    assert a.stdout == b.stdout
    doc = json.loads(a.stdout)
    assert doc["schema"] == "handprior.metrics/1" and set(doc) == {"schema", "params", "sigma", "sigma_pool", "cells",
                                                                   "summary"}
    assert doc["params"] == {"window": 20, "t0": 0, "lam": 1.0, "eps": 1e-8, "control_hz": 10.0}
    assert [(c["policy"], c["pose"], c["condition"]) for c in doc["cells"]] == [
        ("A1", "pose01", "none"), ("A1", "teleop_default", "none")]
    assert all(set(c) == CELL_KEYS for c in doc["cells"])
    pose01 = doc["cells"][0]
    assert pose01["n_episodes"] == 6 and pose01["h_target"] > 0.1 and pose01["bimanual_indecision_rate"] is None
    assert {g["group"] for g in doc["summary"]["groups"]} == {"all", "diversified", "diagnostic"}


def test_the_default_output_is_a_table(tmp_path, content):
    result = run(write_v21(tmp_path / "d", content), "--window", 20)
    assert result.exit_code == 0, result.stderr
    for text in ("policy × pose", "teleop_default", "summary", "diversified (1)", "H_prior", "T = 20 steps = 2 s"):
        assert text in result.stdout


def commit(store: RolloutStore, rng, policy: str, pose: str, location: str, k: int, **fields) -> str:
    q = rng.normal(size=(30, DOF)).astype(np.float32)
    delta = rng.normal(size=q.shape).astype(np.float32)
    delta[:, slice(7, 14) if location == "right" else slice(0, 7)] *= 3
    condition = fields.pop("condition", "none")
    row = dict(policy=policy, pose=pose, pose_values=np.zeros(DOF), apple_location=location, condition=condition,
               full_observation=not condition.startswith("wrist_mask"), episode_index=k, seed=k, status="ok",
               success=bool(k % 2), hand=location if location != "center" else "right", wrong_hand=False,
               bimanual_indecision=False, control_hz=20.0)
    row.update(fields)
    return store.commit_episode(row, {"q": q, "a": q + delta})


@pytest.fixture()
def run_dir(tmp_path):
    rng = np.random.default_rng(5)
    with RolloutStore(tmp_path / "run") as store:
        store.write_manifest({"policies": {"A2": "scripted"}})
        for pose in ("pose02", "teleop_default"):
            for location in ("left", "center", "right"):
                for k in range(4):
                    commit(store, rng, "A2", pose, location, k)
        for k in range(4):
            commit(store, rng, "A2", "teleop_default", "left", k, condition="wrist_mask_right", hand="right",
                   wrong_hand=True)
        failed = commit(store, rng, "A2", "pose02", "left", 9, status="nan_action", error="NaN at step 3")
    steps = tmp_path / "run" / "steps" / f"{failed}.parquet"
    table = pq.read_table(steps)
    nan_rows = pa.array([[float("nan")] * DOF] * table.num_rows, type=pa.list_(pa.float32(), DOF))
    pq.write_table(table.set_column(2, "a", nan_rows), steps)
    return tmp_path / "run"


def test_a_run_dir_excludes_and_counts_failed_episodes(run_dir):
    result = run(run_dir, "--json", "--window", 25)
    assert result.exit_code == 0, result.stderr
    doc = json.loads(result.stdout)
    cells = {(c["pose"], c["condition"]): c for c in doc["cells"]}
    assert set(cells) == {("pose02", "none"), ("teleop_default", "none"), ("teleop_default", "wrist_mask_right")}
    assert cells[("pose02", "none")]["n_excluded"] == 1 and cells[("pose02", "none")]["n_episodes"] == 12
    assert cells[("teleop_default", "wrist_mask_right")]["right_hand_rate_left_target"] == 1.0
    assert cells[("teleop_default", "wrist_mask_right")]["wrong_hand_rate"] == 1.0
    assert all(np.isfinite(doc["sigma"])) and doc["params"]["control_hz"] == 20.0
    assert cells[("pose02", "none")]["h_target"] > 0.1


def test_sigma_is_pooled_over_every_path_or_taken_from_sigma_from(tmp_path, run_dir, content):
    dataset = write_v21(tmp_path / "d", content)
    both = json.loads(run(run_dir, dataset, "--json", "--window", 20).stdout)
    alone = json.loads(run(dataset, "--json", "--window", 20).stdout)
    assert both["sigma"] != alone["sigma"]
    assert {c["policy"] for c in both["cells"]} == {"A1", "A2"}
    assert both["params"]["control_hz"] is None  # 20 Hz rollouts and a 10 Hz dataset
    (tmp_path / "sigma.json").write_text(json.dumps(both))
    from_file = json.loads(run(dataset, "--json", "--window", 20, "--sigma-from", tmp_path / "sigma.json").stdout)
    assert from_file["sigma"] == both["sigma"]
    from_dir = json.loads(run(dataset, "--json", "--window", 20, "--sigma-from", run_dir).stdout)
    only_run = json.loads(run(run_dir, "--json", "--window", 20).stdout)
    assert from_dir["sigma"] == only_run["sigma"]
    assert from_dir["cells"] != alone["cells"]


def test_a_unitree_style_dataset_with_map_and_episodes_meta(tmp_path, content, monkeypatch):
    root = write_v21(tmp_path / "unitree", content, names="nested", meta_in_dataset=False, tasks=False)
    info = json.loads((root / "meta" / "info.json").read_text())
    info["features"]["observation.images.cam_left_high"] = {"dtype": "video", "shape": [480, 640, 3]}
    (root / "meta" / "info.json").write_text(json.dumps(info))
    meta = tmp_path / "meta.jsonl"
    meta.write_text("".join(
        json.dumps({"episode_index": k, **{f: e["meta"][f] for f in ("pose", "apple_location", "hand")}}) + "\n"
        for k, e in enumerate(content)
    ))
    missing = run(root, "--json", monkeypatch=monkeypatch)
    assert missing.exit_code == 1
    # One message names every missing field, not only the first.
    assert "lack 2 field(s)" in missing.stderr and "--episodes-meta" in missing.stderr
    assert "'pose' (episode 0, 1" in missing.stderr and "'apple_location' (episode 0, 1" in missing.stderr
    rename = "observation.images.cam_left_high=observation.images.cam_high"
    result = run(root, "--json", "--window", 20, "--map", rename, "--episodes-meta", meta)
    assert result.exit_code == 0, result.stderr
    doc = json.loads(result.stdout)
    assert {c["policy"] for c in doc["cells"]} == {"dataset"}
    assert all(c["success_rate"] is None and c["wrong_hand_rate"] == 0.0 for c in doc["cells"])


def _corrupt_dataset(kind: str, root: Path, content) -> None:
    episode_file = root / "data" / "chunk-000" / "episode_000002.parquet"
    table = pq.read_table(episode_file)
    if kind == "missing-action":
        pq.write_table(table.drop_columns(["action"]), episode_file)
    elif kind == "27-D-state":
        short = pa.array([list(s[:27]) for s in content[2]["state"]], type=pa.list_(pa.float32()))
        pq.write_table(table.set_column(table.column_names.index("observation.state"), "observation.state", short),
                       episode_file)
    elif kind == "nan-action":
        actions = [list(a) for a in content[2]["action"]]
        actions[4][3] = float("nan")
        pq.write_table(table.set_column(table.column_names.index("action"), "action",
                                        pa.array(actions, type=pa.list_(pa.float32()))), episode_file)
    elif kind == "unknown-location":
        lines = (root / "meta" / "episodes.jsonl").read_text().splitlines()
        row = json.loads(lines[2])
        lines[2] = json.dumps({**row, "apple_location": "middle"})
        (root / "meta" / "episodes.jsonl").write_text("\n".join(lines) + "\n")
    elif kind == "truncated":
        data = episode_file.read_bytes()
        episode_file.write_bytes(data[: len(data) // 3])


@pytest.mark.parametrize(
    ("kind", "needles"),
    [
        ("missing-action", ["episode_000002.parquet", "'action'"]),
        ("27-D-state", ["episode_000002.parquet", "observation.state", "27 values"]),
        ("nan-action", ["episode_000002.parquet", "'action'", "episode 2", "frame 4"]),
        ("unknown-location", ["episodes.jsonl", "episode 2", "'middle'"]),
        ("truncated", ["episode_000002.parquet", "unreadable"]),
    ],
)
def test_malformed_datasets_exit_1_naming_the_place_and_write_nothing(tmp_path, content, monkeypatch, kind, needles):
    root = write_v21(tmp_path / "d", content)
    _corrupt_dataset(kind, root, content)
    monkeypatch.chdir(tmp_path)
    before = snapshot(tmp_path)
    for extra in ([], ["--json"]):
        result = run(root, *extra, monkeypatch=monkeypatch)
        assert result.exit_code == 1
        assert result.stdout == ""
        assert "Traceback" not in result.stderr
        assert isinstance(result.exception, SystemExit)  # a clean exit, not an escaped exception
        for needle in needles:
            assert needle in result.stderr
    assert snapshot(tmp_path) == before


def test_malformed_run_dirs_and_paths_exit_1(tmp_path, run_dir, monkeypatch):
    not_a_source = tmp_path / "empty"
    not_a_source.mkdir()
    result = run(not_a_source, monkeypatch=monkeypatch)
    assert result.exit_code == 1 and "neither a RUN_DIR" in result.stderr

    (tmp_path / "bad_sigma.json").write_text(json.dumps({"sigma": [1.0] * 27}))
    result = run(run_dir, "--sigma-from", tmp_path / "bad_sigma.json", monkeypatch=monkeypatch)
    assert result.exit_code == 1 and "bad_sigma.json" in result.stderr

    eid = episode_id("A2", "pose02", "right", "none", 1)
    steps = run_dir / "steps" / f"{eid}.parquet"
    table = pq.read_table(steps)
    values = np.asarray(table.column("q").combine_chunks().flatten()).reshape(-1, DOF).copy()
    values[7, 0] = np.inf
    pq.write_table(table.set_column(1, "q", pa.FixedSizeListArray.from_arrays(pa.array(values.ravel()), DOF)), steps)
    result = run(run_dir, "--json", monkeypatch=monkeypatch)
    assert result.exit_code == 1 and eid in result.stderr and "step 7" in result.stderr

    episode = run_dir / "episodes" / f"{eid}.parquet"
    episode.write_bytes(episode.read_bytes()[:40])
    result = run(run_dir, "--json", monkeypatch=monkeypatch)
    assert result.exit_code == 1 and f"{eid}.parquet" in result.stderr and "Traceback" not in result.stderr

def test_python_dash_m_prints_only_json_on_stdout(tmp_path, content):
    root = write_v30(tmp_path / "v30", content)
    env = {**os.environ, "COLUMNS": "400"}
    done = subprocess.run([sys.executable, "-m", "handprior", *metrics_argv(root, "--json", "--window", 20)],
                          capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["cells"][0]["n_episodes"] == 6
    _corrupt_dataset("truncated", write_v21(tmp_path / "v21", content), content)
    failed = subprocess.run([sys.executable, "-m", "handprior", *metrics_argv(tmp_path / "v21")],
                            capture_output=True, text=True, env=env, timeout=120)
    assert failed.returncode == 1 and failed.stdout == ""
    assert "episode_000002.parquet" in failed.stderr and "Traceback" not in failed.stderr


def test_a_window_in_seconds_is_the_same_window_in_steps_and_the_default_is_the_sim_window(run_dir):
    from handprior.metrics.cells import MetricParams

    in_seconds = json.loads(run(run_dir, "--json", "--window", "1.25s").stdout)
    in_steps = json.loads(run(run_dir, "--json", "--window", 25).stdout)
    assert in_seconds["params"]["window"] == 25
    assert in_seconds["cells"] == in_steps["cells"]
    default = json.loads(run(run_dir, "--json").stdout)
    assert default["params"]["window"] == MetricParams.at_rate(20.0).window == MetricParams().window == 30
    assert json.loads(run(run_dir, "--json", "--window", 120).stdout)["params"]["window"] == 120


@pytest.mark.parametrize("bad", ["0", "-3", "2.5", "two", "0s", "nans"])
def test_a_malformed_window_is_a_usage_error(run_dir, bad, monkeypatch):
    result = run(run_dir, "--window", bad, monkeypatch=monkeypatch)
    assert result.exit_code == 2
    assert "window" in result.output and "2.0s" in result.output


def test_the_learned_policies_h_does_not_move_when_the_expert_swaps_and_composition_runs_are_added(tmp_path):
    """One σ pool per study (docs/metrics.md "The σ pool"): the scripted expert (its manifest's kind), an
    intervention's episodes and a composition run (named in --study) stay out of σ, so the learned policies'
    numbers are those of their store alone."""
    from synthetic_store import CellPlan, StorePlan, write_store

    poses = ("pose01", "teleop_default")

    def plan(*policies, conditions=None):
        return StorePlan({(p, s): CellPlan() for p in policies for s in poses}, episodes=4,
                         conditions=conditions or {})

    learned = write_store(tmp_path / "learned", plan("A1", "A2"))
    with_swap = write_store(tmp_path / "with_swap", plan("A1", "A2", conditions={
        ("A1", "pose01", "pose01+swap"): CellPlan()}))
    expert = write_store(tmp_path / "expert", plan("expert"))
    manifest = json.loads((expert / "manifest.json").read_text())
    manifest["policies"]["expert"]["kind"] = "scripted"
    (expert / "manifest.json").write_text(json.dumps(manifest))
    composition = write_store(tmp_path / "composition", StorePlan(
        {("C1", s): CellPlan() for s in poses}, episodes=4, seed=3))
    study = tmp_path / "study.json"
    study.write_text(json.dumps({"composition": {"configurations": {"C1": "C1"}}}))

    def metrics_of(*args):
        result = run(*args, "--json", "--window", 20)
        assert result.exit_code == 0, result.output
        return json.loads(result.stdout)

    alone = metrics_of(learned)
    together = metrics_of(with_swap, expert, composition, "--study", study)
    assert together["sigma_pool"] == {"outside": ["C1", "expert"], "episodes": None, "n_episodes": 48}
    assert together["sigma"] == pytest.approx(alone["sigma"], rel=1e-9)
    h = {(c["policy"], c["pose"], c["condition"]): c["h_prior"] for c in together["cells"]}
    for cell in alone["cells"]:
        assert h[(cell["policy"], cell["pose"], cell["condition"])] == pytest.approx(cell["h_prior"], abs=1e-9)
    # Without the study, the composition run is a learned policy like the others: it enters σ.
    unstudied = metrics_of(with_swap, expert, composition)
    assert unstudied["sigma_pool"]["n_episodes"] == 72
    assert unstudied["sigma"] != pytest.approx(alone["sigma"], rel=1e-6)
