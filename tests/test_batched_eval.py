"""``eval --envs-per-worker K`` (issue 17, point 3): K episodes stepped side by side in each worker with one
batched policy query per control round give the episodes of K = 1, fault for fault and bit for bit; a GR00T
server gets one request per round instead of K.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.embodiment import DEFAULT_POSE, DOF
from handprior.evaluation import store
from handprior.poses.diversified import diversified_poses
from handprior.poses.posefile import Pose, PoseSet, save_pose_set
from groot_server import get_action_count
from test_faults import one_odd_seed
from test_groot_client import groot_server

TESTS = Path(__file__).parent
FAST = ["--cameras", "cam_high", "--image-size", "32", "--no-representations"]
TIMING = ("wall_time_s", "policy_time_s")
"""Row fields that measure the run, not the episode."""

_register()
runner = CliRunner()


def cli(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def pose_file(tmp_path_factory) -> Path:
    poses = PoseSet([Pose("default", DEFAULT_POSE, {"method": "default"}),
                     Pose("pose02", diversified_poses()["pose02"], {"method": "diversified"})])
    return save_pose_set(poses, tmp_path_factory.mktemp("poses") / "poses.json")


@pytest.fixture()
def faulty(monkeypatch):
    monkeypatch.syspath_prepend(str(TESTS))


def run_both(tmp_path: Path, args: list, ks=(1, 3)) -> list[Path]:
    runs = []
    for k in ks:
        run = tmp_path / f"k{k}"
        result = cli(*args, "--envs-per-worker", k, "--out", run)
        assert result.exit_code == 0, result.output
        runs.append(run)
    return runs


def assert_same_episodes(a: Path, b: Path) -> list[dict]:
    """The two runs hold the same episodes: rows (but for the timings), steps and representations."""
    rows_a = {r["episode_id"]: r for r in store.read_episodes(a).to_pylist()}
    rows_b = {r["episode_id"]: r for r in store.read_episodes(b).to_pylist()}
    assert rows_a.keys() == rows_b.keys() and rows_a
    for eid, row in rows_a.items():
        assert {k: v for k, v in row.items() if k not in TIMING} == {
            k: v for k, v in rows_b[eid].items() if k not in TIMING}, eid
    ids = sorted(rows_a)
    for x, y in zip(store.read_steps(a, ids), store.read_steps(b, ids)):
        np.testing.assert_array_equal(x, y)
    for eid in ids:
        reps_a, reps_b = store.read_reps(a, eid), store.read_reps(b, eid)
        assert (reps_a is None) == (reps_b is None)
        assert reps_a is None or reps_a.equals(reps_b), eid
    return list(rows_a.values())


def test_episodes_do_not_depend_on_envs_per_worker(pose_file, tmp_path):
    args = ["eval", "--policy", "scripted", "--poses", pose_file, "--locations", "left,right", "--episodes", "2",
            "--mask", "none,left", "--max-steps", "48", "--workers", "2", *FAST]
    rows = assert_same_episodes(*run_both(tmp_path, args))
    assert len(rows) == 2 * 2 * 2 * 2 and {r["status"] for r in rows} == {"ok"}


def test_builtin_episodes_and_representations_do_not_depend_on_envs_per_worker(pose_file, tmp_path):
    import torch

    from handprior.policies.builtin import BuiltinModel, Normalization, save_checkpoint
    from handprior.policies.builtin_config import BuiltinConfig
    from handprior.vocabulary import CAMERAS

    torch.manual_seed(0)
    config = BuiltinConfig(cameras=CAMERAS, image_size=32, chunk=8, steps_per_query=4, channels=(8, 8, 8, 8),
                           visual_dim=16, token_dim=16, layers=1, heads=2)
    rng = np.random.default_rng(0)
    norm = Normalization(DEFAULT_POSE, np.full(DOF, 0.3), DEFAULT_POSE + rng.normal(0, 0.05, DOF), np.full(DOF, 0.1))
    checkpoint = save_checkpoint(tmp_path / "W", BuiltinModel(config), norm, {"datasets": []})
    args = ["eval", "--policy", f"builtin:{checkpoint}", "--poses", pose_file, "--select", "default",
            "--locations", "left,right", "--episodes", "2", "--max-steps", "16", "--steps-per-query", "4",
            "--image-size", "32", "--workers", "1"]
    rows = assert_same_episodes(*run_both(tmp_path, args, ks=(1, 2)))
    assert {r["status"] for r in rows} == {"ok"}
    assert store.read_reps(tmp_path / "k2", rows[0]["episode_id"]) is not None, "representations were stored"


@pytest.mark.parametrize(("factory", "status"), [
    ("BatchNaNPolicy", "nan_action"), ("BatchRaisingPolicy", "policy_error"), ("HangingPolicy", "timeout"),
])
def test_a_fault_in_a_batch_fails_only_its_episode(pose_file, tmp_path, faulty, factory, status):
    args = ["eval", "--policy", f"bad=python:faulty_policies:{factory}", "--poses", pose_file, "--select", "default",
            "--locations", "left,right", "--episodes", "3", "--max-steps", "40", "--workers", "1",
            "--query-timeout", "1", *FAST]
    ks = (1, 3) if status != "timeout" else (3,)
    runs = run_both(tmp_path, args, ks)
    rows = assert_same_episodes(*runs) if len(runs) == 2 else store.read_episodes(runs[0]).to_pylist()
    assert len(rows) == 6
    for row in rows:
        assert row["status"] == (status if row["seed"] % 2 else "ok"), row
    assert {r["seed"] % 2 for r in rows} == {0, 1}


def test_a_worker_that_dies_holding_several_episodes_pins_the_crash_on_its_episode(pose_file, tmp_path, faulty):
    args = ["eval", "--policy", "bad=python:faulty_policies:ExitingPolicy", "--poses", pose_file, "--select",
            "default", "--locations", "left,right", "--episodes", "2", "--max-steps", "40", "--workers", "2",
            "--seed", one_odd_seed(), *FAST]
    (run,) = run_both(tmp_path, args, ks=(2,))
    rows = store.read_episodes(run).to_pylist()
    assert sorted(r["status"] for r in rows) == ["ok", "ok", "ok", "worker_crashed"]
    crashed = next(r for r in rows if r["status"] == "worker_crashed")
    assert crashed["seed"] % 2 == 1 and "exit code 7" in crashed["error"]


@pytest.mark.parametrize(("mode", "layout"), [("ok", "n1.5"), ("n16", "n1.6"), ("n15-obs", "auto")])
def test_a_groot_server_gets_one_request_per_round_for_all_episodes_of_a_worker(pose_file, tmp_path, mode, layout):
    rounds, episodes = 3, 4  # --max-steps 24 at 8 steps per query
    counts = []
    for k in (1, 4):
        with groot_server("--mode", mode, "--lifetime", "300") as server:
            result = cli("eval", "--policy", f"g=groot:{server.address}?layout={layout}", "--poses", pose_file,
                         "--select", "default", "--locations", "left,right", "--episodes", episodes // 2,
                         "--max-steps", 8 * rounds, "--workers", "1", "--image-size", "32", "--no-representations",
                         "--envs-per-worker", k, "--out", tmp_path / f"k{k}")
            assert result.exit_code == 0, result.output
            counts.append(get_action_count(server.address))
    rows = assert_same_episodes(tmp_path / "k1", tmp_path / "k4")
    assert {r["status"] for r in rows} == {"ok"}
    models = [json.loads((tmp_path / f"k{k}" / "manifest.json").read_text())["policies"]["g"]["model"] for k in (1, 4)]
    assert models[0]["layout"] == {"n1.5": "n1.5", "n1.6": "n1.6", "auto": "n1.5-obs"}[layout]
    assert {k: v for k, v in models[0].items() if k != "address"} == {k: v for k, v in models[1].items() if k != "address"}
    queries = [-(-r["n_steps"] // 8) for r in rows]  # the server's actions may end an episode early
    if layout == "auto":  # n15-obs rejects the first guess (n1.5) once per connection
        assert counts[0] == sum(queries) + 1 and max(queries) + 1 <= counts[1] <= max(queries) + episodes
    else:  # K = 4: the 4 episodes start together, one request per round while any of them runs
        assert counts == [sum(queries), max(queries)]
    assert counts[1] < counts[0]


def test_envs_per_worker_is_checked(pose_file, tmp_path):
    base = ["eval", "--policy", "scripted", "--poses", pose_file, "--out", tmp_path / "run", *FAST]
    for extra in (["--envs-per-worker", "0"], ["--envs-per-worker", "2", "--backend", "ray"]):
        result = cli(*base, *extra)
        assert result.exit_code == 1 and "--envs-per-worker" in result.output, result.output
