"""Runs that heal (issue 18): every fault probe of the issue as a regression test.

Transient faults are retried on resume, damaged episodes are moved aside and re-run, a crashing policy is
contained in its worker, the query timeout cannot be swallowed, provenance identifies the model, and bad input
is refused with a message naming the file or flag.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.embodiment import DEFAULT_POSE
from handprior.evaluation import store
from handprior.evaluation.grid import build_grid, episode_seed
from handprior.evaluation.integrity import DAMAGED, check_store
from handprior.poses.posefile import Pose, PoseSet, load_pose_set, save_pose_set

TESTS = Path(__file__).parent
FAST = ["--cameras", "cam_high", "--image-size", "32", "--no-representations"]

_register()
runner = CliRunner()


def cli(*args: str):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def pose_file(tmp_path_factory) -> Path:
    poses = PoseSet([Pose("default", DEFAULT_POSE, {"method": "default"})])
    return save_pose_set(poses, tmp_path_factory.mktemp("poses") / "poses.json")


@pytest.fixture()
def faulty(monkeypatch):
    monkeypatch.syspath_prepend(str(TESTS))


def rows(run: Path) -> list[dict]:
    return store.read_episodes(run).to_pylist()


def one_odd_seed() -> int:
    """A base seed whose 4 episodes (left, right × 2) have exactly one odd seed: the faulty policies misbehave
    on odd seeds, so exactly one episode of 4 meets the fault."""
    for base in range(1000):
        seeds = [episode_seed(base, loc, k) for loc in ("left", "right") for k in range(2)]
        if sum(s % 2 for s in seeds) == 1:
            return base
    raise AssertionError("no such seed")


def eval_args(pose_file: Path, run: Path, policy: str, *extra) -> list:
    return ["eval", "--policy", policy, "--poses", pose_file, "--locations", "left,right", "--episodes", "2",
            "--max-steps", "40", "--out", run, *FAST, *extra]


# --- 3. a crashing episode is contained ------------------------------------------------------------------------


@pytest.mark.parametrize(("factory", "code"), [
    ("ExitingPolicy", "exit code 7"), pytest.param("SysExitPolicy", "exit code 3", marks=pytest.mark.slow),
])
def test_a_worker_that_dies_is_replaced_and_its_episode_recorded(pose_file, tmp_path, faulty, factory, code):
    run = tmp_path / "run"
    args = eval_args(pose_file, run, f"bad=python:faulty_policies:{factory}", "--workers", "2",
                     "--seed", one_odd_seed())
    result = cli(*args)
    assert result.exit_code == 0, result.output
    statuses = sorted(r["status"] for r in rows(run))
    assert statuses == ["ok", "ok", "ok", "worker_crashed"]
    crashed = next(r for r in rows(run) if r["status"] == "worker_crashed")
    assert code in crashed["error"] and crashed["seed"] % 2 == 1

    again = cli(*args)
    assert again.exit_code == 0 and "0 to run" in again.output, "a crash is not re-run by default"
    retried = cli(*args, "--retry-failed")
    assert retried.exit_code == 0 and "1 to run" in retried.output and "worker_crashed 1" in retried.output
    crashed = next(r for r in rows(run) if r["status"] == "worker_crashed")
    assert crashed["attempt"] == 2


# --- 4. the query timeout holds even if the policy does not let it ---------------------------------------------


def test_a_policy_that_swallows_exceptions_still_times_out(pose_file, tmp_path, faulty):
    run = tmp_path / "run"
    started = time.perf_counter()
    result = cli("eval", "--policy", "bad=python:faulty_policies:SwallowingHangPolicy", "--poses", pose_file,
                 "--locations", "left,right", "--episodes", "2", "--max-steps", "40", "--workers", "1",
                 "--query-timeout", "2", "--seed", one_odd_seed(), "--out", run, *FAST)
    elapsed = time.perf_counter() - started
    assert result.exit_code == 0, result.output
    timed_out = [r for r in rows(run) if r["status"] == "timeout"]
    assert len(timed_out) == 1 and "2 s" in timed_out[0]["error"] and "60" not in timed_out[0]["error"]
    assert elapsed < 40, "the 40 s hang was cut at 2 s (the rest is start-up and 3 healthy episodes)"
    assert timed_out[0]["wall_time_s"] < 10


@pytest.mark.slow
def test_a_policy_that_swallows_even_the_alarm_is_killed_from_outside(pose_file, tmp_path, faulty):
    run = tmp_path / "run"
    result = cli("eval", "--policy", "bad=python:faulty_policies:StubbornHangPolicy", "--poses", pose_file,
                 "--locations", "left,right", "--episodes", "2", "--max-steps", "40", "--workers", "1",
                 "--query-timeout", "2", "--seed", one_odd_seed(), "--out", run, *FAST)
    assert result.exit_code == 0, result.output
    statuses = sorted(r["status"] for r in rows(run))
    assert statuses == ["ok", "ok", "ok", "timeout"]
    assert "killed" in next(r for r in rows(run) if r["status"] == "timeout")["error"]


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf"])
def test_invalid_query_timeouts_are_refused_naming_the_flag(pose_file, tmp_path, value):
    result = cli("eval", "--policy", "scripted", "--poses", pose_file, "--episodes", "1", "--query-timeout", value,
                 "--out", tmp_path / "run")
    assert result.exit_code == 1 and "--query-timeout" in result.output
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("value", ["0", "-2", "nan", "inf"])
def test_invalid_groot_timeouts_are_refused(pose_file, tmp_path, value):
    result = cli("eval", "--policy", f"groot:tcp://127.0.0.1:1?timeout={value}", "--poses", pose_file,
                 "--episodes", "1", "--out", tmp_path / "run")
    assert result.exit_code == 1 and "timeout" in result.output
    assert not (tmp_path / "run").exists()


# --- 1. transient faults are retried; 5. provenance identifies the model ---------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _server(port: int, *extra: str) -> subprocess.Popen:
    from handprior.sim.env import TASK

    server = subprocess.Popen([sys.executable, str(TESTS / "groot_server.py"), "--port", str(port), "--lifetime",
                               "120", "--task", TASK, *extra], stdout=subprocess.PIPE, text=True)
    assert server.stdout.readline().startswith("READY")
    return server


@pytest.mark.slow
def test_groot_outage_then_recovery_completes_the_run_and_metrics_reads_it(pose_file, tmp_path):
    port = _free_port()
    run = tmp_path / "run"

    def groot_args(episodes: int) -> list:
        return ["eval", "--policy", f"g=groot:tcp://127.0.0.1:{port}?timeout=1", "--poses", pose_file,
                "--locations", "left,right", "--episodes", episodes, "--max-steps", "16", "--workers", "1",
                "--out", run, "--image-size", "32", "--no-representations"]

    args = groot_args(1)
    down = cli(*args)
    assert down.exit_code == 0, down.output
    assert [r["status"] for r in rows(run)] == ["timeout", "timeout"]
    assert all("within 1 s" in r["error"] and "60" not in r["error"] for r in rows(run)), "one timeout, stated once"
    assert cli(*args, "--no-retry").output.count("0 to run") == 1, "--no-retry keeps the timeouts"

    server = _server(port)
    try:
        back = cli(*args)
    finally:
        server.kill()
        server.wait()
    assert back.exit_code == 0, back.output
    assert "2 re-run: timeout 2" in back.output
    assert [(r["status"], r["attempt"]) for r in rows(run)] == [("ok", 2), ("ok", 2)]
    manifest = json.loads((run / "manifest.json").read_text())
    model = manifest["policies"]["g"]["model"]
    assert model["layout"] == "n1.5" and model["modality_config_sha256"]
    assert cli("metrics", run, "--json").exit_code == 0

    other = _server(port, "--video", "cam_high")  # another model behind the same address
    try:
        swapped = cli(*groot_args(2))
    finally:
        other.kill()
        other.wait()
    assert swapped.exit_code == 1
    assert model["modality_config_sha256"][:16] in swapped.output and "now reports" in swapped.output
    assert len(rows(run)) == 2, "nothing from the other model was committed"


def test_a_different_builtin_checkpoint_is_refused_naming_both(tmp_path):
    from handprior.evaluation.engine import EvaluationPlan, ManifestMismatch, _merged_manifest
    from handprior.policies.registry import parse_policy_spec

    checkpoint = tmp_path / "ckpt"
    checkpoint.mkdir()
    (checkpoint / "config.json").write_text('{"version": 1}')
    plan = EvaluationPlan(policies=(parse_policy_spec(f"b=builtin:{checkpoint}"),),
                          poses={"default": tuple(DEFAULT_POSE)}, locations=("left",), episodes=1)
    first = _merged_manifest({}, plan)
    old_hash = first["policies"]["b"]["checkpoint_sha256"]
    (checkpoint / "config.json").write_text('{"version": 2}')
    with pytest.raises(ManifestMismatch) as caught:
        _merged_manifest(first, plan)
    new_hash = _merged_manifest({}, plan)["policies"]["b"]["checkpoint_sha256"]
    assert old_hash[:16] in str(caught.value) and new_hash[:16] in str(caught.value)


@pytest.mark.slow
def test_a_lost_connection_is_transient_and_retried(pose_file, tmp_path, faulty):
    down = tmp_path / "down"
    down.touch()
    run = tmp_path / "run"
    args = eval_args(pose_file, run, f"c=python:faulty_policies:ConnectionLostPolicy?down_file={down}",
                     "--workers", "1")
    assert cli(*args).exit_code == 0
    assert {r["status"] for r in rows(run)} == {"connection_lost"}
    down.unlink()
    assert cli(*args).exit_code == 0
    assert {(r["status"], r["attempt"]) for r in rows(run)} == {("ok", 2)}


# --- 2. resume trusts only what reads back ---------------------------------------------------------------------


def test_damaged_and_missing_files_are_moved_aside_and_exactly_those_episodes_rerun(pose_file, tmp_path):
    run = tmp_path / "run"
    args = eval_args(pose_file, run, "scripted", "--workers", "1")
    assert cli(*args).exit_code == 0
    before = {r["episode_id"]: r for r in rows(run)}
    truncated, missing, intact = sorted(before)[:3]
    path = run / "episodes" / f"{truncated}.parquet"
    path.write_bytes(path.read_bytes()[:100])
    (run / "steps" / f"{missing}.parquet").unlink()
    (run / "steps" / "orphan.parquet").write_bytes(b"left by a killed run")

    report = cli("runs", "check", run, "--dry-run", "--json")
    assert report.exit_code == 1  # a dry run on a damaged store says so by its exit code
    found = json.loads(report.stdout)
    assert set(found["damaged"]) == {truncated, missing} and found["moved_to"] is None
    assert len(found["orphaned"]) == 1 and found["episodes"] == 2

    resumed = cli(*args)
    assert resumed.exit_code == 0, resumed.output
    assert "2 committed episode(s)" in resumed.output and "2 to run" in resumed.output
    after = {r["episode_id"]: r for r in rows(run)}
    assert set(after) == set(before)
    assert after[intact]["wall_time_s"] == before[intact]["wall_time_s"], "sound episodes are not re-run"
    assert after[missing]["wall_time_s"] != before[missing]["wall_time_s"]
    moved = list((run / DAMAGED).rglob("*.parquet"))
    assert {p.name for p in moved} >= {f"{truncated}.parquet", f"{missing}.parquet", "orphan.parquet"}
    assert check_store(run).healthy
    assert cli("metrics", run, "--json").exit_code == 0


def test_a_resume_reads_back_only_its_plans_episodes(pose_file, tmp_path):
    run = tmp_path / "run"
    args = eval_args(pose_file, run, "scripted", "--workers", "1")
    assert cli(*args).exit_code == 0
    right = sorted(r["episode_id"] for r in rows(run) if r["apple_location"] == "right")[0]
    path = run / "episodes" / f"{right}.parquet"
    path.write_bytes(path.read_bytes()[:100])
    (run / "reps" / "orphan.parquet").write_bytes(b"left by a killed run")

    left_only = [*args[:args.index("--locations") + 1], "left", *args[args.index("--locations") + 2:]]
    resumed = cli(*left_only)
    assert resumed.exit_code == 0, resumed.output
    assert "0 to run" in resumed.output
    assert path.is_file(), "an episode outside the plan is not read, so not moved"
    assert not (run / "reps" / "orphan.parquet").exists(), "orphans are found in the whole store"
    assert set(check_store(run).damaged) == {right}

    assert "1 to run" in cli(*args).output, "the whole plan reads it back, moves it aside and runs it again"
    assert check_store(run).healthy and right in {r["episode_id"] for r in rows(run)}


def test_runs_check_repairs_a_store_and_names_what_it_moved(tmp_path):
    run = tmp_path / "run"
    _commit(run, statuses=("ok", "timeout"))
    eid = sorted(store.committed_ids(run))[0]
    (run / "steps" / f"{eid}.parquet").write_bytes(b"garbage")
    result = cli("runs", "check", run)
    assert result.exit_code == 0
    assert eid in result.output and "moved aside" in result.output
    assert check_store(run).healthy and eid not in store.committed_ids(run)
    assert cli("runs", "check", tmp_path / "nowhere").exit_code == 1


def _commit(run: Path, statuses=("ok",), pose="default") -> None:
    with store.RolloutStore(run) as s:
        s.write_manifest({"schema": "handprior.run/1", "policies": {}})
        for k, status in enumerate(statuses):
            n = 30 if status == "ok" else 0
            q = np.tile(DEFAULT_POSE, (n, 1)) + np.linspace(0, 0.1, n)[:, None]
            s.commit_episode({"policy": "p", "pose": pose, "pose_values": DEFAULT_POSE, "apple_location": "left",
                              "condition": "none", "full_observation": True, "episode_index": k, "seed": k,
                              "status": status, "control_hz": 20.0, "hand": "left" if n else None,
                              "error": "" if n else "server did not answer",
                              "success": bool(n)}, {"q": q, "a": q})


def test_a_store_written_before_attempts_were_recorded_still_reads(tmp_path):
    run = tmp_path / "run"
    _commit(run)
    path = next((run / "episodes").glob("*.parquet"))
    pq.write_table(pq.read_table(path).drop(["attempt"]), path)
    assert store.read_episodes(run).column("attempt").to_pylist() == [None]
    assert check_store(run).healthy and list(check_store(run).attempts.values()) == [1]


def test_statuses_have_one_definition():
    from handprior import vocabulary
    from handprior.evaluation import rollout
    from handprior.report.sections import stages

    assert stages.STATUSES is store.STATUSES is vocabulary.STATUSES and not hasattr(rollout, "STATUSES")
    assert set(vocabulary.RETRIED_BY_DEFAULT) <= set(vocabulary.INFRASTRUCTURE_FAULTS)
    assert not set(vocabulary.POLICY_FAULTS) & set(vocabulary.INFRASTRUCTURE_FAULTS)


# --- 6. pose sets load in linear time --------------------------------------------------------------------------


def test_an_unknown_pose_among_many_is_named_briefly(tmp_path):
    poses = PoseSet(Pose(f"p{i}", DEFAULT_POSE, {}) for i in range(5000))
    assert "p4999" in poses and "nope" not in poses
    with pytest.raises(KeyError) as caught:
        poses["nope"]
    assert len(str(caught.value)) < 400 and "5000 poses" in str(caught.value)
    path = save_pose_set(poses, tmp_path / "many.json")
    assert len(load_pose_set(path)) == 5000
    result = cli("eval", "--policy", "scripted", "--poses", path, "--select", "nope", "--out", tmp_path / "run")
    assert result.exit_code == 1 and "'nope'" in result.output and len(result.output) < 600


def test_a_bad_pose_deep_in_a_large_file_is_named(tmp_path):
    entries = [{"name": f"p{i}", "values": DEFAULT_POSE.tolist()} for i in range(3000)]
    entries[2345]["values"][5] = "0.1"
    path = tmp_path / "poses.json"
    path.write_text(json.dumps({"schema": "handprior.poses/1", "poses": entries}))
    with pytest.raises(ValueError, match=r"poses\[2345\].*'p2345'.*'values'\[5\]"):
        load_pose_set(path)
    entries[2345]["values"][5] = DEFAULT_POSE[5]
    entries[2999]["values"][3] = 5.0
    path.write_text(json.dumps({"schema": "handprior.poses/1", "poses": entries}))
    from handprior.embodiment import load_embodiment

    with pytest.raises(ValueError, match=r"poses\[2999\].*left_elbow_joint"):
        load_pose_set(path, load_embodiment())
    entries[2999] = dict(entries[0])
    path.write_text(json.dumps({"schema": "handprior.poses/1", "poses": entries}))
    with pytest.raises(ValueError, match=r"poses\[2999\]: duplicate pose name 'p0'"):
        load_pose_set(path)


# --- --episode-start -------------------------------------------------------------------------------------------


def test_episode_start_gives_fresh_indices_with_the_same_seed_function():
    tasks = build_grid(["a"], {"p": [0.0] * 28}, ["left", "right"], 3, base_seed=4, episode_start=10)
    assert sorted({t.episode_index for t in tasks}) == [10, 11, 12]
    assert all(t.seed == episode_seed(4, t.apple_location, t.episode_index) for t in tasks)
    with pytest.raises(ValueError, match="--episode-start"):
        build_grid(["a"], {"p": [0.0] * 28}, ["left"], 1, episode_start=-1)


@pytest.mark.slow
def test_eval_episode_start_runs_those_indices_and_adds_to_the_run(pose_file, tmp_path):
    run = tmp_path / "run"
    common = ["eval", "--policy", "scripted", "--poses", pose_file, "--locations", "left", "--episodes", "1",
              "--max-steps", "16", "--workers", "1", "--out", run, *FAST]
    assert cli(*common).exit_code == 0
    assert cli(*common, "--episode-start", "5").exit_code == 0
    assert sorted(r["episode_index"] for r in rows(run)) == [0, 5]
    assert "--episode-start" in cli("eval", "--help").output


# --- 7. tracebacks become messages -----------------------------------------------------------------------------


def test_a_pose_file_that_is_a_directory(tmp_path):
    poses = tmp_path / "poses"
    poses.mkdir()
    result = cli("eval", "--policy", "scripted", "--poses", poses, "--out", tmp_path / "run")
    assert result.exit_code == 1 and "is a directory" in result.output and str(poses) in result.output


def test_eval_out_that_is_a_file_or_cannot_be_written(pose_file, tmp_path):
    a_file = tmp_path / "file"
    a_file.write_text("mine")
    for out in (a_file, a_file / "run", Path("/proc/heal-cannot-write")):
        result = cli("eval", "--policy", "scripted", "--poses", pose_file, "--episodes", "1", "--out", out, *FAST)
        assert result.exit_code == 1, (out, result.output)
        assert str(out) in result.output
    assert a_file.read_text() == "mine"


@pytest.mark.parametrize("content", ["{not json", "[1, 2]", '"text"', '{"schema": "something/else"}'])
def test_a_corrupt_or_foreign_manifest_is_named_on_resume_and_report(pose_file, tmp_path, content):
    run = tmp_path / "run"
    _commit(run)
    (run / "manifest.json").write_text(content)
    resumed = cli("eval", "--policy", "scripted", "--poses", pose_file, "--episodes", "1", "--out", run, *FAST)
    assert resumed.exit_code == 1 and "manifest.json" in resumed.output
    assert (run / "manifest.json").read_text() == content, "the manifest is left as it was"
    if content != '{"schema": "something/else"}':  # a foreign but well-formed object is only shown by report
        reported = cli("report", run, "--out", tmp_path / "r.html")
        assert reported.exit_code == 1 and "manifest.json" in reported.output


def test_report_out_that_is_a_directory_leaves_nothing_behind(tmp_path):
    run = tmp_path / "run"
    _commit(run)
    target = tmp_path / "existing"
    target.mkdir()
    result = cli("report", run, "--out", target)
    assert result.exit_code == 1 and str(target) in result.output and "directory" in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["existing", "run"]


@pytest.mark.parametrize("command", ["metrics", "report"])
@pytest.mark.parametrize("value", ["nan", "-1", "inf"])
def test_lam_must_be_finite_and_not_negative(tmp_path, command, value):
    run = tmp_path / "run"
    _commit(run)
    extra = ["--json"] if command == "metrics" else ["--out", tmp_path / "r.html"]
    result = cli(command, run, "--lam", value, *extra)
    assert result.exit_code == 1 and "--lam" in result.output
    assert result.stdout.strip() == "" or not result.stdout.startswith("{")


# --- 8. silent wrong results -----------------------------------------------------------------------------------


def test_report_out_json_does_not_overwrite_the_html(tmp_path):
    run = tmp_path / "run"
    _commit(run)
    result = cli("report", run, "--out", tmp_path / "x.json")
    assert result.exit_code == 1 and "--out" in result.output and ".json" in result.output
    assert not (tmp_path / "x.json").exists()


@pytest.mark.parametrize(("flag", "value"), [("--locations", ","), ("--select", ","), ("--mask", " , "),
                                             ("--workers", "-5")])
def test_flags_that_name_nothing_are_refused(pose_file, tmp_path, flag, value):
    result = cli("eval", "--policy", "scripted", "--poses", pose_file, "--episodes", "1", flag, value,
                 "--out", tmp_path / "run", *FAST)
    assert result.exit_code in (1, 2) and flag in result.output  # 2: typer's own range check, a usage error
    assert not (tmp_path / "run").exists()


def test_a_bad_policy_name_is_called_a_bad_name(pose_file, tmp_path):
    result = cli("eval", "--policy", "my policy=scripted", "--poses", pose_file, "--out", tmp_path / "run")
    assert result.exit_code == 1 and "bad policy name 'my policy'" in result.output
    assert "unknown policy kind" not in result.output


def test_a_dataset_whose_fps_disagrees_with_its_timestamps_is_refused(tmp_path):
    from test_lerobot_reader import make_episodes, write_v21

    root = write_v21(tmp_path / "ds", make_episodes(np.random.default_rng(0)))
    info = json.loads((root / "meta" / "info.json").read_text())
    info["fps"] = info["fps"] * 2
    (root / "meta" / "info.json").write_text(json.dumps(info))
    result = cli("metrics", root, "--json")
    assert result.exit_code == 1 and "info.json" in result.output and "fps" in result.output


def test_the_report_shows_pose_names_literally_and_a_run_whose_episodes_all_failed(tmp_path):
    ok_run, failed_run = tmp_path / "ok", tmp_path / "failed"
    name = "cost$\\undefined a_b$"  # mathtext would fail on it
    _commit(ok_run, statuses=("ok", "ok", "nan_action"), pose=name)
    result = cli("report", ok_run, "--out", tmp_path / "ok.html")
    assert result.exit_code == 0, result.output
    assert name in (tmp_path / "ok.html").read_text()

    _commit(failed_run, statuses=("timeout", "worker_crashed"))
    result = cli("report", failed_run, "--out", tmp_path / "failed.html")
    assert result.exit_code == 0, result.output
    assert "failures only" in result.output
    page = (tmp_path / "failed.html").read_text()
    assert "worker_crashed" in page and "timeout" in page
    assert "server did not answer" in page, "the report says why the episodes failed"
    doc = json.loads((tmp_path / "failed.json").read_text())
    assert doc["metrics"]["cells"][0]["n_episodes"] == 0


def test_pyarrow_reads_old_and_new_schema_files_together(tmp_path):
    run = tmp_path / "run"
    _commit(run, statuses=("ok", "ok"))
    first = sorted((run / "episodes").glob("*.parquet"))[0]
    pq.write_table(pq.read_table(first).drop(["attempt"]), first)
    table = store.read_episodes(run)
    assert sorted(table.column("attempt").to_pylist(), key=str) == [1, None]
    assert table.schema.field("attempt").type == pa.int64()


def test_metrics_on_a_run_without_ok_episodes_or_with_damage_says_what_to_do(tmp_path):
    failed, damaged = tmp_path / "failed", tmp_path / "damaged"
    _commit(failed, statuses=("timeout", "timeout"))
    result = cli("metrics", failed, "--json")
    assert result.exit_code == 1 and "nothing to score" in result.output and "retries" in result.output
    _commit(damaged, statuses=("ok",))
    next((damaged / "steps").glob("*.parquet")).unlink()
    result = cli("metrics", damaged)
    assert result.exit_code == 1 and "runs check" in result.output and "missing" in result.output
