"""The evaluation engine: grid and pairing, faults, resume after kill -9, local vs Ray, the GR00T client."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.embodiment import DEFAULT_POSE
from handprior.evaluation import store
from handprior.evaluation.grid import build_grid, episode_seed
from handprior.poses.diversified import diversified_poses
from handprior.poses.posefile import Pose, PoseSet, save_pose_set

TESTS = Path(__file__).parent
FAST = ["--cameras", "cam_high", "--image-size", "32", "--no-representations"]
"""The scripted expert needs no images: render one tiny camera so these tests spend their time on physics."""

_register()
runner = CliRunner()


@pytest.fixture(scope="module")
def pose_file(tmp_path_factory) -> Path:
    poses = PoseSet(
        [Pose("default", DEFAULT_POSE, {"method": "default"}), Pose("pose02", diversified_poses()["pose02"], {"method": "diversified"})]
    )
    return save_pose_set(poses, tmp_path_factory.mktemp("poses") / "poses.json")


def cli(*args: str):
    result = runner.invoke(app, list(args), catch_exceptions=False)
    return result


def episodes(run: Path) -> dict[str, dict]:
    table = store.read_episodes(run).to_pylist()
    return {row["episode_id"]: row for row in table}


def test_grid_pairs_episodes_by_seed_across_policies_poses_and_conditions():
    tasks = build_grid(["a", "b"], {"p": [0.0] * 28, "q": [0.1] * 28}, ["left", "right"], 3, ["none", "left"], base_seed=5)
    assert len(tasks) == 2 * 2 * 2 * 3 * 2
    for task in tasks:
        assert task.seed == episode_seed(5, task.apple_location, task.episode_index)
    assert len({t.seed for t in tasks if t.apple_location == "left"}) == 3
    ordered = sorted(tasks, key=lambda t: (t.policy, t.pose, t.condition, t.apple_location, t.episode_index))
    assert tasks != ordered, "execution order is shuffled"
    assert build_grid(["a", "b"], {"p": [0.0] * 28, "q": [0.1] * 28}, ["left", "right"], 3, ["none", "left"], base_seed=5) == tasks


def test_scripted_eval_on_two_workers_is_read_by_metrics(pose_file, tmp_path):
    run = tmp_path / "run"
    result = cli("eval", "--policy", "scripted", "--poses", str(pose_file), "--locations", "left,center,right",
                 "--episodes", "4", "--workers", "2", "--out", str(run), *FAST)
    assert result.exit_code == 0, result.output
    rows = episodes(run)
    assert len(rows) == 2 * 3 * 4
    assert np.mean([r["success"] for r in rows.values()]) >= 0.95
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["policies"]["scripted"]["kind"] == "scripted" and manifest["pose_set_hash"]
    metrics = cli("metrics", str(run), "--json")
    assert metrics.exit_code == 0
    doc = json.loads(metrics.stdout)
    assert {(c["pose"], c["condition"]) for c in doc["cells"]} == {("default", "none"), ("pose02", "none")}
    assert all(c["n_episodes"] == 12 for c in doc["cells"])

    again = cli("eval", "--policy", "scripted", "--poses", str(pose_file), "--locations", "left,center,right",
                "--episodes", "4", "--workers", "2", "--out", str(run), *FAST)
    assert again.exit_code == 0 and len(episodes(run)) == 24, "re-running a finished run adds nothing"


@pytest.mark.parametrize(
    ("factory", "status"),
    [("NaNPolicy", "nan_action"), ("WrongShapePolicy", "bad_shape"), ("RaisingPolicy", "policy_error"), ("HangingPolicy", "timeout")],
)
def test_faulty_policy_fails_its_episodes_and_the_run_goes_on(pose_file, tmp_path, monkeypatch, factory, status):
    monkeypatch.syspath_prepend(str(TESTS))
    run = tmp_path / "run"
    started = time.perf_counter()
    result = cli("eval", "--policy", f"bad=python:faulty_policies:{factory}", "--poses", str(pose_file), "--select", "default",
                 "--locations", "left,right", "--episodes", "3", "--workers", "1", "--query-timeout", "1", "--out", str(run), *FAST)
    assert result.exit_code == 0, result.output
    rows = list(episodes(run).values())
    assert len(rows) == 6
    for row in rows:
        if row["seed"] % 2:
            assert row["status"] == status and row["error"], row
        else:
            assert row["status"] == "ok" and row["success"], row
    assert any(r["seed"] % 2 for r in rows) and any(not r["seed"] % 2 for r in rows)
    if status == "timeout":  # each 120 s hang was cut at the 1 s timeout (bounds loose for a loaded machine)
        assert all(r["wall_time_s"] < 20 for r in rows if r["status"] == "timeout")
        assert time.perf_counter() - started < 120


def test_infeasible_pose_is_refused_before_any_rollout(tmp_path):
    bad = DEFAULT_POSE.copy()
    bad[3] = 5.0  # left elbow far past its limit
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"schema": "handprior.poses/1", "poses": [{"name": "broken", "values": bad.tolist()}]}))
    result = cli("eval", "--policy", "scripted", "--poses", str(path), "--episodes", "1", "--out", str(tmp_path / "run"))
    assert result.exit_code == 1
    assert "broken" in result.output and "left_elbow_joint" in result.output
    assert not (tmp_path / "run").exists()


def _eval_args(pose_file: Path, out: Path, *extra: str) -> list[str]:
    return ["eval", "--policy", "scripted", "--poses", str(pose_file), "--select", "default", "--locations", "left,right",
            "--episodes", "4", "--max-steps", "80", "--out", str(out), *FAST, *extra]


def _comparable(run: Path) -> dict[str, tuple]:
    rows = episodes(run)
    volatile = {"wall_time_s", "policy_time_s"}
    out = {}
    for eid, row in rows.items():
        q, a, _ = store.read_steps(run, [eid])
        out[eid] = (tuple(sorted((k, json.dumps(v)) for k, v in row.items() if k not in volatile)), q.tobytes(), a.tobytes())
    return out


def test_kill_9_then_resume_gives_exactly_the_uninterrupted_episodes(pose_file, tmp_path):
    reference = tmp_path / "reference"
    assert cli(*_eval_args(pose_file, reference, "--workers", "1")).exit_code == 0

    run = tmp_path / "killed"
    command = [sys.executable, "-m", "handprior", *_eval_args(pose_file, run, "--workers", "2")]
    process = subprocess.Popen(command, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((run / "episodes").glob("*.parquet"))) < 2:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    partial = len(list((run / "episodes").glob("*.parquet")))
    assert 2 <= partial < 8, "the kill must land mid-run"
    assert (run / ".lock").exists(), "the killed run leaves its lock behind"

    resumed = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert "already committed" in resumed.stderr
    assert _comparable(run) == _comparable(reference)


def test_local_and_ray_backends_give_identical_episodes(pose_file, tmp_path):
    pytest.importorskip("ray")
    local, ray_run = tmp_path / "local", tmp_path / "ray"
    assert cli(*_eval_args(pose_file, local, "--workers", "2")).exit_code == 0
    result = cli(*_eval_args(pose_file, ray_run, "--workers", "2", "--backend", "ray"))
    assert result.exit_code == 0, result.output
    assert _comparable(local) == _comparable(ray_run)


def test_silent_groot_server_times_out_each_episode_and_the_run_goes_on(pose_file, tmp_path):
    server = subprocess.Popen(
        [sys.executable, str(TESTS / "groot_server.py"), "--port", "0", "--mode", "silent", "--lifetime", "60"],
        stdout=subprocess.PIPE, text=True,
    )
    try:
        port = int(server.stdout.readline().split()[1])
        run = tmp_path / "run"
        started = time.perf_counter()
        result = cli("eval", "--policy", f"groot:tcp://127.0.0.1:{port}?timeout=1", "--poses", str(pose_file),
                     "--select", "default", "--locations", "left,right", "--episodes", "1", "--workers", "1",
                     "--out", str(run), "--image-size", "32", "--no-representations")
        elapsed = time.perf_counter() - started
    finally:
        server.kill()
        server.wait()
    assert result.exit_code == 0, result.output
    rows = list(episodes(run).values())
    assert [r["status"] for r in rows] == ["timeout", "timeout"]
    assert elapsed < 40, "two 1 s timeouts, plus the start of one worker process (slow on a loaded machine)"
