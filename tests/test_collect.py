"""``handprior collect``: layout, fidelity and metadata of collected datasets, retries, kill -9 and resume,
corrupt inputs, and the CLI's errors.

Sizes are tiny (2 poses × 2 locations × 1–2 episodes) so that the file runs in about a minute on 2 cores.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

import handprior
from handprior.cli import _common, _register, app
from handprior.evaluation import demonstration as collect_module
from handprior.data import video
from handprior.evaluation.collect import CollectConfig, collect_dataset
from handprior.evaluation.demonstration import DemonstrationError
from handprior.evaluation.grid import demonstration_seed
from handprior.data.lerobot import DatasetError, open_dataset
from handprior.data.check import check_dataset
from handprior.data.v30 import write_v30_copy
from handprior.embodiment import DOF, JOINT_NAMES, load_embodiment
from handprior.poses.diversified import diversified_poses
from handprior.poses.posefile import Pose, PoseSet, save_pose_set
from test_video import MAX_MEAN_ABS_ERROR, assert_within_codec_tolerance

_register()
RUNNER = CliRunner()
POSES_ALL = diversified_poses()
POSES = {name: POSES_ALL[name] for name in ("pose01", "pose02")}
CAMERAS = ("cam_high", "cam_left_wrist", "cam_right_wrist")
LOCATIONS = ("left", "right")
SIZE = 128
"""Renders are held to the codec tolerance at 128 px; at 64 px their sharp edges cost > 3 grey levels."""
META_FIELDS = ("policy", "pose", "pose_values", "apple_location", "success", "hand", "seed", "attempt", "demo_index")


def write_poses(path: Path, poses: dict[str, np.ndarray]) -> Path:
    return save_pose_set(PoseSet(Pose(name, np.asarray(v, float), {"method": "test"}) for name, v in poses.items()), path)


@pytest.fixture(scope="module")
def pose_file(tmp_path_factory) -> Path:
    return write_poses(tmp_path_factory.mktemp("poses") / "poses.json", POSES_ALL)


STRUCTURAL_ARGS = ["--select", "pose01,pose02", "--locations", "left,right", "--episodes", "1",
                   "--cameras", "high,wrist", "--image-size", str(SIZE), "--workers", "2"]
"""The CLI form of the ``collected`` fixture's config (for resuming damaged copies of it)."""


@pytest.fixture(scope="module")
def collected(tmp_path_factory) -> Path:
    """pose01, pose02 × left, right × 1 episode, three cameras at 128 px, two worker processes."""
    out = tmp_path_factory.mktemp("collected") / "P_sim"
    config = CollectConfig(poses=POSES, locations=LOCATIONS, episodes=1, out=out, cameras="high,wrist",
                           image_size=(SIZE, SIZE), workers=2)
    summary = collect_dataset(config)
    assert (summary.added, summary.skipped, summary.retries) == (4, 0, 0)
    return out


@pytest.fixture(scope="module")
def state_only(tmp_path_factory) -> tuple[CollectConfig, Path]:
    """No cameras, left hand forced, jittered starts: pose01, pose02 × left, center × 2 episodes, in process."""
    out = tmp_path_factory.mktemp("state_only") / "coupled"
    config = CollectConfig(poses=POSES, locations=("left", "center"), episodes=2, out=out, cameras="none",
                           workers=1, hand="left", pose_jitter=0.05)
    assert collect_dataset(config).added == 8
    return config, out


def episode_rows(root: Path) -> list[dict]:
    return [json.loads(line) for line in (root / "meta/episodes.jsonl").read_text().splitlines()]


def video_path(root: Path, k: int, camera: str) -> Path:
    return root / f"videos/chunk-000/observation.images.{camera}/episode_{k:06d}.mp4"


def data_path(root: Path, k: int) -> Path:
    return root / f"data/chunk-000/episode_{k:06d}.parquet"


# --- structure and fidelity ----------------------------------------------------------------------------------


def test_every_file_of_the_layout_and_equal_frame_counts(collected: Path) -> None:
    for name in ("info.json", "episodes.jsonl", "tasks.jsonl", "episodes_stats.jsonl", "modality.json"):
        assert (collected / "meta" / name).is_file(), name
    info = json.loads((collected / "meta/info.json").read_text())
    assert info["codebase_version"] == "v2.1" and info["fps"] == 20
    assert info["features"]["observation.state"]["names"] == list(JOINT_NAMES)
    assert info["features"]["action"]["shape"] == [DOF]
    assert [k for k, f in info["features"].items() if f["dtype"] == "video"] == [
        f"observation.images.{c}" for c in CAMERAS
    ]
    rows = episode_rows(collected)
    assert [r["episode_index"] for r in rows] == [0, 1, 2, 3]
    assert info["total_episodes"] == 4 and info["total_frames"] == sum(r["length"] for r in rows)
    stats = [json.loads(line) for line in (collected / "meta/episodes_stats.jsonl").read_text().splitlines()]
    assert [s["episode_index"] for s in stats] == [0, 1, 2, 3]
    for row in rows:
        k = row["episode_index"]
        assert pq.read_metadata(data_path(collected, k)).num_rows == row["length"]
        for camera in CAMERAS:
            assert video.count_frames(video_path(collected, k, camera)) == row["length"]
    assert not list(collected.glob(".staging/*")), "no staged episode is left behind"
    assert check_dataset(collected) == [], "a fresh collection is what lerobot and GR00T load unchanged"


def test_modality_slices_cover_the_28_dims(collected: Path) -> None:
    modality = json.loads((collected / "meta/modality.json").read_text())
    for part in ("state", "action"):
        covered = sorted(i for s in modality[part].values() for i in range(s["start"], s["end"]))
        assert covered == list(range(DOF))
    assert set(modality["video"]) == {*CAMERAS, "rs_view"}  # rs_view: the head camera for GR00T's unitree_g1 config


def yuv420p(frames: np.ndarray) -> np.ndarray:
    """``frames`` through the pixel format alone (half-resolution chroma), without the codec."""
    return np.stack([
        av.VideoFrame.from_ndarray(f, format="rgb24").reformat(format="yuv420p").reformat(format="rgb24").to_ndarray()
        for f in frames
    ])


def test_replaying_the_recorded_actions_reproduces_states_and_images(collected: Path) -> None:
    from handprior.sim.env import PickAppleEnv

    dataset = open_dataset(collected)
    env = PickAppleEnv(cameras=CAMERAS, image_size=(SIZE, SIZE), render_every=1, apple_jitter=0.015)
    try:
        for episode in (dataset.episodes[0], dataset.episodes[-1]):  # one per hand
            k = episode["episode_index"]
            frames = dataset.read_frames([k])
            observation, _ = env.reset(seed=episode["seed"], options={
                "pose": frames["observation.state"][0].astype(float), "apple_location": episode["apple_location"]})
            states, rendered = [], {c: [] for c in CAMERAS}
            for action in frames["action"]:
                states.append(observation["agent_pos"])
                for camera in CAMERAS:
                    rendered[camera].append(observation["pixels"][camera])
                observation, _, terminated, truncated, info = env.step(action.astype(float))
            assert terminated and info["episode_label"].success
            np.testing.assert_array_equal(np.array(states), frames["observation.state"])
            for camera in CAMERAS:
                decoded = dataset.video_frames(k, f"observation.images.{camera}")
                images = np.array(rendered[camera])
                # The mean error is held to the codec tolerance of test_writer.py against the renders themselves;
                # the per-frame PSNR bound against the renders after yuv420p's chroma halving, which alone costs
                # sharp-edged renders ~32 dB.
                assert np.abs(decoded.astype(int) - images.astype(int)).mean() <= MAX_MEAN_ABS_ERROR
                assert_within_codec_tolerance(decoded, yuv420p(images))
    finally:
        env.close()


def test_reader_and_v30_copy_return_what_was_written(collected: Path, tmp_path: Path) -> None:
    v21 = open_dataset(collected)
    rows = episode_rows(collected)
    assert [{k: e[k] for k in rows[0]} for e in v21.episodes] == rows
    frames = v21.read_frames()
    for row in rows:
        table = pq.read_table(data_path(collected, row["episode_index"]))
        mine = frames["episode_index"] == row["episode_index"]
        for column in ("observation.state", "action"):
            written = np.array(table.column(column).to_pylist(), dtype=np.float32)
            np.testing.assert_array_equal(frames[column][mine], written)
    v30 = open_dataset(write_v30_copy(collected, tmp_path / "v30"))
    assert v30.version == "v3.0"
    assert check_dataset(v30.root) == []
    assert [{k: e[k] for k in rows[0]} for e in v30.episodes] == rows
    for name, values in v30.read_frames().items():
        np.testing.assert_array_equal(values, frames[name], err_msg=name)
    for k in (0, 3):
        for camera in CAMERAS:
            key = f"observation.images.{camera}"
            np.testing.assert_array_equal(v30.video_frames(k, key), v21.video_frames(k, key))


def test_episode_metadata_and_exactly_one_per_cell(collected: Path) -> None:
    rows = episode_rows(collected)
    assert Counter((r["pose"], r["apple_location"]) for r in rows) == {(p, x): 1 for p in POSES for x in LOCATIONS}
    frames = open_dataset(collected).read_frames()
    for row in rows:
        assert all(name in row for name in META_FIELDS)
        assert row["policy"] == "expert" and row["success"] is True
        assert row["hand"] == row["apple_location"]  # the default hand rule
        np.testing.assert_array_equal(row["pose_values"], POSES[row["pose"]])
        assert row["seed"] == demonstration_seed(0, row["pose"], row["apple_location"], row["demo_index"], row["attempt"])
        start = frames["observation.state"][frames["episode_index"] == row["episode_index"]][0]
        np.testing.assert_array_equal(start, np.float32(POSES[row["pose"]]))  # no jitter: starts at the pose


# --- options ------------------------------------------------------------------------------------------------


def test_forced_hand_jittered_starts_and_no_cameras(state_only) -> None:
    config, root = state_only
    rows = episode_rows(root)
    cells = Counter((r["pose"], r["apple_location"], r["demo_index"]) for r in rows)
    assert cells == {(p, x, k): 1 for p in POSES for x in ("left", "center") for k in range(2)}
    assert {r["hand"] for r in rows} == {"left"}  # also for the centre apple
    assert not (root / "videos").exists()
    info = json.loads((root / "meta/info.json").read_text())
    assert info["video_path"] is None and not [f for f in info["features"].values() if f["dtype"] == "video"]
    frames = open_dataset(root).read_frames()
    embodiment = load_embodiment()
    offsets = []
    for row in rows:
        start = frames["observation.state"][frames["episode_index"] == row["episode_index"]][0].astype(float)
        offset = start - np.asarray(row["pose_values"])
        assert np.abs(offset).max() > 1e-3, "a jittered start differs from the nominal pose"
        assert not embodiment.limit_violations(start)
        offsets.append(offset)
    offsets = np.array(offsets)
    assert len({o.tobytes() for o in offsets}) == len(offsets), "every demonstration draws its own jitter"
    assert np.abs(offsets[:, 14:]).mean() < np.abs(offsets[:, :14]).mean() < 0.1  # hands: half the arms' σ


def test_rerunning_adds_nothing_and_other_settings_are_refused(state_only) -> None:
    config, root = state_only
    before = (root / "meta/episodes.jsonl").read_bytes()
    summary = collect_dataset(config)
    assert (summary.added, summary.skipped, summary.total_episodes) == (0, 8, 8)
    assert (root / "meta/episodes.jsonl").read_bytes() == before
    with pytest.raises(ValueError, match=r"episodes.jsonl: episode 0 \(pose01\) was collected with pose_jitter 0.05"):
        collect_dataset(dataclasses.replace(config, pose_jitter=0.1))
    with pytest.raises(ValueError, match=r"info.json: field 'features' describes cameras \[\]"):
        collect_dataset(dataclasses.replace(config, cameras="high"))
    moved = dict(POSES, pose01=POSES["pose01"] + 0.01 * (np.arange(DOF) == 0))  # shoulder pitch moved
    with pytest.raises(ValueError, match="episode 0 \\(pose01\\) has other pose_values"):
        collect_dataset(dataclasses.replace(config, poses=moved))
    assert (root / "meta/episodes.jsonl").read_bytes() == before


def test_an_episode_does_not_depend_on_what_ran_before_it(tmp_path: Path) -> None:
    """With expert variation and start jitter, each cell's episode is the same whatever order the cells run in."""
    frames_by_cell = []
    for name, locations in (("a", ("left", "right")), ("b", ("right", "left"))):
        config = CollectConfig(poses={"pose05": POSES_ALL["pose05"]}, locations=locations, episodes=1,
                               out=tmp_path / name, cameras="none", workers=1, variation=0.7, pose_jitter=0.03)
        collect_dataset(config)
        dataset = open_dataset(config.out)
        frames = dataset.read_frames()
        frames_by_cell.append({
            e["apple_location"]: frames["action"][frames["episode_index"] == e["episode_index"]]
            for e in dataset.episodes
        })
    for location in ("left", "right"):
        np.testing.assert_array_equal(frames_by_cell[0][location], frames_by_cell[1][location])


def failing(attempts: set[int]):
    """A ``run_demonstration`` whose listed seeds' demonstrations come out as failures (the test hook)."""
    real = collect_module.run_demonstration

    def run(env, expert, pose_values, apple_location, seed, pose_jitter=0.0):
        demo = real(env, expert, pose_values, apple_location, seed, pose_jitter)
        if seed in attempts:
            return dataclasses.replace(demo, label=dataclasses.replace(demo.label, success=False, stage="transport"))
        return demo

    return run


def test_a_failed_demonstration_is_retried_with_the_next_seed(tmp_path: Path, monkeypatch) -> None:
    first = demonstration_seed(0, "pose01", "right", 1, 0)
    monkeypatch.setattr(collect_module, "run_demonstration", failing({first}))
    config = CollectConfig(poses={"pose01": POSES["pose01"]}, locations=("right",), episodes=2, out=tmp_path / "d",
                           cameras="none", workers=1)
    summary = collect_dataset(config)
    assert (summary.added, summary.retries) == (2, 1)
    rows = episode_rows(tmp_path / "d")
    assert [(r["demo_index"], r["attempt"]) for r in rows] == [(0, 0), (1, 1)]
    assert rows[1]["seed"] == demonstration_seed(0, "pose01", "right", 1, 1)


def test_a_collection_compiles_its_scene_once(tmp_path: Path, monkeypatch) -> None:
    """The feasibility check builds the workers' scene, at their image size: with the disk cache off, a one-worker
    collection (run in this process) compiles it once; otherwise the workers load what it stored."""
    from handprior.sim import scene

    monkeypatch.setenv("HANDPRIOR_SCENE_CACHE", "off")
    scene.build_model.cache_clear()
    built, build_spec = [], scene.build_spec
    monkeypatch.setattr(scene, "build_spec", lambda config: built.append(config) or build_spec(config))
    config = CollectConfig(poses={"pose01": POSES["pose01"]}, locations=("right",), episodes=1, out=tmp_path / "d",
                           cameras="none", image_size=(48, 48), workers=1)
    assert collect_dataset(config).added == 1
    assert built == [scene.SceneConfig(image_size=(48, 48))]


def test_retries_are_bounded(tmp_path: Path, monkeypatch) -> None:
    doomed = {demonstration_seed(0, "pose02", "left", 0, attempt) for attempt in range(2)}
    monkeypatch.setattr(collect_module, "run_demonstration", failing(doomed))
    config = CollectConfig(poses={"pose02": POSES["pose02"]}, locations=("left",), episodes=1, out=tmp_path / "d",
                           cameras="none", workers=1, max_retries=1)
    with pytest.raises(DemonstrationError, match="pose 'pose02', apple left, demonstration 0: all 2 attempts failed"):
        collect_dataset(config)
    assert open_dataset(tmp_path / "d").episodes == []


# --- kill -9 and resume ---------------------------------------------------------------------------------------


def test_kill_9_leaves_a_readable_or_refused_dataset_and_rerunning_completes_it(pose_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "handprior", "collect", "--poses", str(pose_file), "--select", "pose01,pose02",
               "--locations", "left", "--episodes", "2", "--cameras", "high", "--image-size", "64",
               "--workers", "2", "--out", str(out)]
    # The child runs the handprior under test, whichever checkout the installed package points to.
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(handprior.__file__).parents[1]),
                                                         os.environ.get("PYTHONPATH", "")])}
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
                               env=env)
    episodes_file = out / "meta/episodes.jsonl"
    deadline = time.monotonic() + 120
    while not (episodes_file.is_file() and episodes_file.read_bytes().count(b"\n") >= 1):
        assert process.poll() is None, process.stderr.read().decode()
        assert time.monotonic() < deadline, "no episode committed within 120 s"
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGKILL)  # the parent and its workers
    process.wait()
    process.stderr.close()

    try:
        dataset = open_dataset(out)
        dataset.read_frames()
        for episode in dataset.episodes:
            assert len(dataset.video_frames(episode["episode_index"], "observation.images.cam_high")) == episode["length"]
    except DatasetError as refusal:
        assert str(out) in str(refusal)
    killed_with = len(episode_rows(out))
    assert killed_with < 4, "the kill came too late to test anything"

    done = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    assert f"wrote {out}" in done.stdout
    rows = episode_rows(out)
    assert sorted((r["pose"], r["apple_location"], r["demo_index"]) for r in rows) == [
        (p, "left", k) for p in POSES for k in range(2)
    ]
    dataset = open_dataset(out)
    assert len(dataset.read_frames()["action"]) == sum(r["length"] for r in rows)
    for row in rows:
        assert len(dataset.video_frames(row["episode_index"], "observation.images.cam_high")) == row["length"]


# --- corrupt inputs -----------------------------------------------------------------------------------------


def damage(root: Path, case: str) -> Path:
    """Damage a copy of a collected dataset; returns the file that is now wrong."""
    if case == "missing video":
        path = video_path(root, 1, "cam_left_wrist")
        path.unlink()
    elif case == "truncated parquet":
        path = data_path(root, 2)
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif case == "27-D state":
        path = data_path(root, 0)
        table = pq.read_table(path)
        narrow = [row[:27] for row in table.column("observation.state").to_pylist()]
        column = table.schema.get_field_index("observation.state")
        pq.write_table(table.set_column(column, "observation.state", pa.array(narrow, pa.list_(pa.float32(), 27))), path)
    elif case == "short video":
        path = video_path(root, 3, "cam_high")
        video.encode_video(path, video.decode_frames(path)[:-2], 20.0)
    elif case == "length mismatch":
        path = root / "meta/episodes.jsonl"
        rows = episode_rows(root)
        rows[2]["length"] += 1
        path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


CORRUPTIONS = {
    "missing video": "episode_000001.mp4",
    "truncated parquet": "episode_000002.parquet",
    "27-D state": "episode_000000.parquet",
    "short video": "episode_000003.mp4",
    "length mismatch": "episode_000002.parquet",
}
"""Damage → the file name the refusal must contain."""


def read_everything(root: Path) -> None:
    dataset = open_dataset(root)
    dataset.read_frames()
    for episode in dataset.episodes:
        for key in dataset.video_keys:
            dataset.video_frames(episode["episode_index"], key)


@pytest.mark.parametrize("case", list(CORRUPTIONS))
def test_corrupt_datasets_are_refused_by_the_reader_and_by_collect(
    case: str, collected: Path, pose_file: Path, tmp_path: Path, monkeypatch
) -> None:
    root = tmp_path / "damaged"
    shutil.copytree(collected, root)
    damage(root, case)
    with pytest.raises((DatasetError, ValueError), match=CORRUPTIONS[case]):
        read_everything(root)
    monkeypatch.setattr(_common.err, "width", 10_000)  # keep messages on one line
    result = RUNNER.invoke(app, ["collect", "--poses", str(pose_file), *STRUCTURAL_ARGS, "--out", str(root)])
    assert result.exit_code == 1, result.output
    assert CORRUPTIONS[case] in result.stderr and "Traceback" not in result.stderr


# --- the command line ---------------------------------------------------------------------------------------


def invoke(*args: str, monkeypatch):
    monkeypatch.setattr(_common.err, "width", 10_000)
    return RUNNER.invoke(app, ["collect", *args])


def test_bad_inputs_exit_1_with_a_message(pose_file: Path, tmp_path: Path, monkeypatch) -> None:
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{")
    folded = dict(POSES, folded=np.array(POSES["pose01"]))
    folded["folded"][3] = 9.0  # the left elbow far past its limit
    infeasible = write_poses(tmp_path / "infeasible.json", folded)
    out = tmp_path / "never"
    cases = [
        (["--poses", str(bad_json)], ["bad.json", "not valid JSON"]),
        (["--poses", str(pose_file), "--select", "pose01,pose99"], ["poses.json", "unknown pose 'pose99'"]),
        (["--poses", str(pose_file), "--locations", "left,up"], ["apple locations", "'up'"]),
        (["--poses", str(infeasible), "--select", "folded"], ["pose 'folded'", "left_elbow_joint", "outside"]),
        (["--poses", str(pose_file), "--cameras", "wrist"], ["--cameras 'wrist'"]),
        (["--poses", str(pose_file), "--hand", "both"], ["hand 'both'"]),
    ]
    for args, needles in cases:
        argv = ["--locations", "left", "--episodes", "1", "--out", str(out), *args]
        result = invoke(*argv, monkeypatch=monkeypatch)
        assert result.exit_code == 1, (args, result.output)
        assert "Traceback" not in result.stderr
        for needle in needles:
            assert needle in result.stderr, (needle, result.stderr)
    assert not out.exists(), "bad input must not create the dataset directory"


def test_help_explains_every_flag(monkeypatch) -> None:
    result = RUNNER.invoke(app, ["collect", "--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0
    for flag in ("--poses", "--select", "--locations", "--episodes", "--cameras", "--workers", "--hand",
                 "--pose-jitter", "--variation", "--seed", "--apple-jitter", "--image-size", "--max-retries", "--out"):
        assert flag in result.output, flag
