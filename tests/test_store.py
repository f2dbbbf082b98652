"""The rollout store: ids, atomic commits, reading, the lock."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

from handprior.embodiment import DOF
from handprior.fileio import LOCK_FILE
from handprior.evaluation.store import (
    EPISODES_SCHEMA,
    RolloutStore,
    StoreError,
    StoreLockedError,
    committed_ids,
    episode_id,
    is_run_dir,
    read_episodes,
    read_manifest,
    read_reps,
    read_steps,
)


def episode_row(**overrides) -> dict:
    row = dict(
        policy="A2", pose="teleop_default", pose_values=np.linspace(-1, 1, DOF), apple_location="left",
        condition="none", full_observation=True, episode_index=0, seed=1000, status="ok", success=True,
        hand="right", wrong_hand=True, bimanual_indecision=False, stage="lifted", control_hz=20.0,
        apple_position=[0.4, 0.1, 0.8],
    )
    row.update(overrides)
    return row


def steps_of(n: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, DOF)).astype(np.float32)
    return {"q": q, "a": q + rng.normal(size=(n, DOF)).astype(np.float32)}


def test_episode_id_is_deterministic_unique_and_safe():
    a = episode_id("A2", "teleop_default", "left", "none", 3)
    assert a == episode_id("A2", "teleop_default", "left", "none", 3)
    assert a.startswith("A2_teleop_default_left_none_00003_")
    others = {
        episode_id("A2", "teleop_default", "left", "none", 4),
        episode_id("A2", "teleop_default", "right", "none", 3),
        episode_id("A2", "teleop_default", "left", "wrist_mask_left", 3),
        episode_id("A 2", "teleop_default", "left", "none", 3),
        episode_id("A/2", "teleop_default", "left", "none", 3),
    }
    assert a not in others and len(others) == 5
    assert all("/" not in i and " " not in i for i in others)


def test_commit_and_read_back(tmp_path):
    run = tmp_path / "run"
    with RolloutStore(run) as store:
        store.write_manifest({"policies": {"A2": "builtin:ckpt"}, "episodes": 2})
        first = store.commit_episode(episode_row(), steps_of(30))
        second = store.commit_episode(
            episode_row(episode_index=1, status="nan_action", error="NaN at step 4", success=None, hand=None),
            steps_of(5, seed=1),
            reps={"t": [0, 0], "mask": ["none", "left"], "name": ["action", "action"],
                  "values": [np.ones(32), np.arange(32.0)]},
        )
        assert store.committed_ids() == {first, second}
        assert store.read_manifest()["episodes"] == 2
    assert is_run_dir(run) and read_manifest(run)["policies"] == {"A2": "builtin:ckpt"}
    table = read_episodes(run)
    assert table.schema.equals(EPISODES_SCHEMA)
    rows = {r["episode_id"]: r for r in table.to_pylist()}
    assert rows[first]["n_steps"] == 30 and rows[first]["error"] == "" and rows[first]["hand"] == "right"
    assert rows[second]["status"] == "nan_action" and rows[second]["success"] is None
    assert rows[first]["pose_values"] == pytest.approx(np.linspace(-1, 1, DOF).tolist())
    q, a, lengths = read_steps(run, [second, first])
    assert lengths.tolist() == [5, 30]
    np.testing.assert_array_equal(q[:5], steps_of(5, seed=1)["q"])
    np.testing.assert_array_equal(a[5:], steps_of(30)["a"])
    reps = read_reps(run, second)
    assert reps.column("mask").to_pylist() == ["none", "left"]
    assert reps.column("values").to_pylist()[1] == pytest.approx(list(range(32)))
    assert read_reps(run, first) is None


def test_steps_are_sorted_by_t_and_must_be_contiguous(tmp_path):
    with RolloutStore(tmp_path) as store:
        steps = steps_of(4)
        eid = store.commit_episode(episode_row(), {**steps, "t": [2, 0, 3, 1]})
        q, _, _ = read_steps(tmp_path, [eid])
        np.testing.assert_array_equal(q, steps["q"][[1, 3, 0, 2]])
        bad = store.commit_episode(episode_row(episode_index=1), {**steps_of(3), "t": [0, 1, 1]})
    with pytest.raises(StoreError, match="t = 0..n-1"):
        read_steps(tmp_path, [bad])


def test_a_step_file_without_its_episode_row_is_invisible(tmp_path):
    with RolloutStore(tmp_path) as store:
        eid = store.commit_episode(episode_row(), steps_of(3))
        # A killed run: a step file was renamed into place but its episode row never was; a temp file lingers.
        orphan = episode_id("A2", "teleop_default", "left", "none", 7)
        (tmp_path / "steps" / f"{orphan}.parquet").write_bytes((tmp_path / "steps" / f"{eid}.parquet").read_bytes())
        (tmp_path / "episodes" / ".tmp-123-x.parquet").write_bytes(b"half written")
        assert store.committed_ids() == {eid}
        assert read_episodes(tmp_path).num_rows == 1
        # Running the episode again overwrites the orphan.
        again = store.commit_episode(episode_row(episode_index=7), steps_of(6))
        assert again == orphan and read_steps(tmp_path, [orphan])[2].tolist() == [6]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episodes", "reps", "steps"]  # the lock is released


def test_rows_are_validated(tmp_path):
    with RolloutStore(tmp_path) as store:
        with pytest.raises(StoreError, match="unknown episode field"):
            store.commit_episode(episode_row(colour="red"), steps_of(2))
        with pytest.raises(StoreError, match="lacks seed"):
            store.commit_episode(episode_row(seed=None), steps_of(2))
        with pytest.raises(StoreError, match="apple_location"):
            store.commit_episode(episode_row(apple_location="middle"), steps_of(2))
        with pytest.raises(StoreError, match="pose_values"):
            store.commit_episode(episode_row(pose_values=[0.0] * 27), steps_of(2))
        with pytest.raises(StoreError, match=r"\(n, 28\)"):
            store.commit_episode(episode_row(), {"q": np.zeros((3, 27)), "a": np.zeros((3, 27))})
        with pytest.raises(StoreError, match="deterministic id"):
            store.commit_episode(episode_row(episode_id="mine"), steps_of(2))
        assert store.committed_ids() == set()


def test_writing_needs_the_lock(tmp_path):
    with pytest.raises(RuntimeError, match="lock"):
        RolloutStore(tmp_path).commit_episode(episode_row(), steps_of(2))


def test_corrupt_files_are_named(tmp_path):
    with RolloutStore(tmp_path) as store:
        eid = store.commit_episode(episode_row(), steps_of(3))
    data = (tmp_path / "episodes" / f"{eid}.parquet").read_bytes()
    (tmp_path / "episodes" / f"{eid}.parquet").write_bytes(data[: len(data) // 2])
    with pytest.raises(StoreError, match=eid):
        read_episodes(tmp_path)
    (tmp_path / "episodes" / f"{eid}.parquet").write_bytes(data)
    (tmp_path / "steps" / f"{eid}.parquet").unlink()
    with pytest.raises(StoreError, match="missing"):
        read_steps(tmp_path, [eid])


def test_a_live_lock_blocks_and_a_dead_one_is_taken_over(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", f"from handprior.evaluation.store import RolloutStore\n"
         f"RolloutStore({str(tmp_path)!r}).acquire()\nprint('held', flush=True)\nimport sys; sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,  # holds until killed: its stdin stays open
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(StoreLockedError, match=str(holder.pid)):
            RolloutStore(tmp_path).acquire()
    finally:
        holder.kill()
        holder.communicate()  # waits, and closes its pipes
    # The holder was killed: its lock file is left behind, but no one holds it, whatever it says.
    assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == holder.pid
    with RolloutStore(tmp_path) as store:
        assert json.loads((tmp_path / LOCK_FILE).read_text()) == {"pid": os.getpid(), "host": socket.gethostname()}
        store.commit_episode(episode_row(), steps_of(2))
    assert not (tmp_path / LOCK_FILE).exists()
    (tmp_path / LOCK_FILE).write_text(json.dumps({"pid": 1, "host": "another-machine"}))
    with RolloutStore(tmp_path):
        pass


def test_a_second_process_cannot_take_a_held_lock(tmp_path):
    with RolloutStore(tmp_path):
        code = (
            "import sys\nfrom handprior.evaluation.store import RolloutStore, StoreLockedError\n"
            f"try:\n    RolloutStore({str(tmp_path)!r}).acquire()\nexcept StoreLockedError as e:\n"
            "    print(e); sys.exit(3)\n"
        )
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
        assert done.returncode == 3, done.stderr
        assert str(os.getpid()) in done.stdout
    assert committed_ids(tmp_path) == set()


def test_the_schema_required_fields_and_report_columns_come_from_one_record(tmp_path):
    """A field added to EpisodeRecord reaches the store's schema; what a commit needs and what older stores lack
    are record fields; the readers hand the report one record per committed episode."""
    from dataclasses import fields

    from handprior.evaluation.episode_record import (
        ADDED_EPISODE_FIELDS,
        REQUIRED_EPISODE_FIELDS,
        EpisodeRecord,
    )

    names = [f.name for f in fields(EpisodeRecord)]
    assert EPISODES_SCHEMA.names == names
    assert set(REQUIRED_EPISODE_FIELDS) | set(ADDED_EPISODE_FIELDS) <= set(names)
    assert "status" in REQUIRED_EPISODE_FIELDS
    assert ADDED_EPISODE_FIELDS == ("attempt", "hand_mode", "early_end", "steps_saved")

    from synthetic_store import several_policies_plan, write_store

    from handprior.sources import read_runs

    run = write_store(tmp_path / "run", several_policies_plan(episodes=2))
    [records] = read_runs([run])
    assert all(type(e) is EpisodeRecord for e in records.episodes)
    assert [(e.episode_id, e.status, e.pose_values) for e in records.episodes] == [
        (row["episode_id"], row["status"], row["pose_values"]) for row in read_episodes(run).to_pylist()]
