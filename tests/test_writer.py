"""The LeRobot v2.1 writer: layout, contents, crash repair, refusal of bad input, and the v3.0 copy."""

from __future__ import annotations

import json
import shutil
import os
import signal
import subprocess
import sys
import textwrap
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from handprior.data import v21, video
from handprior.fileio import LOCK_FILE
from handprior.data.staging import stage_episode
from handprior.data.stats import STAT_KEYS
from handprior.data.v30 import write_v30_copy
from handprior.data.writer import DatasetWriter
from handprior.embodiment import DOF, JOINT_NAMES, group_slice

from test_video import assert_within_codec_tolerance, smooth_frames

FPS = 20.0
SIZE = (64, 64)
WRIST_SET = ("cam_high", "cam_left_wrist", "cam_right_wrist")


def make_episode(n: int, seed: int, cameras=WRIST_SET, size=SIZE):
    rng = np.random.default_rng(seed)
    states = np.cumsum(rng.normal(scale=0.01, size=(n, DOF)), axis=0).astype(np.float32)
    actions = states + 0.05
    images = {c: smooth_frames(n, size=size[0], phase=0.1 * seed + 0.25 * i) for i, c in enumerate(cameras)}
    metadata = {
        "policy": "expert",
        "pose": f"pose{seed % 3:02d}",
        "pose_values": rng.normal(size=DOF).tolist(),
        "apple_location": ("left", "right")[seed % 2],
        "success": True,
        "hand": ("left", "right")[seed % 2],
        "seed": 1000 + seed,
    }
    return states, actions, images, metadata


LENGTHS = [23, 31, 17]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> tuple[Path, list]:
    root = tmp_path_factory.mktemp("ds") / "P_sim"
    episodes = [make_episode(n, k) for k, n in enumerate(LENGTHS)]
    with DatasetWriter(root, fps=FPS, cameras="high,wrist", image_size=SIZE) as w:
        for k, episode in enumerate(episodes):
            assert w.add_episode(*episode) == k
    return root, episodes


def layout_files(n_episodes: int, cameras) -> set[str]:
    files = {f"meta/{name}" for name in ("info.json", "episodes.jsonl", "tasks.jsonl", "episodes_stats.jsonl",
                                         "modality.json", "stats.json")}
    for k in range(n_episodes):
        files.add(f"data/chunk-000/episode_{k:06d}.parquet")
        files |= {f"videos/chunk-000/observation.images.{c}/episode_{k:06d}.mp4" for c in cameras}
    return files


def all_files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


def column_matrix(table: pa.Table, name: str) -> np.ndarray:
    return np.stack(table.column(name).to_numpy(zero_copy_only=False))


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def check_dataset(root: Path, expected_lengths: list[int], cameras=WRIST_SET) -> None:
    """Structural check of a complete dataset: the layout and nothing else (but the lock file of a writer that
    has it open), totals, equal frame counts."""
    assert all_files(root) - {LOCK_FILE} == layout_files(len(expected_lengths), cameras)
    info = json.loads((root / "meta/info.json").read_text())
    assert info["total_episodes"] == len(expected_lengths)
    assert info["total_frames"] == sum(expected_lengths)
    assert info["total_videos"] == len(expected_lengths) * len(cameras)
    episodes = read_jsonl(root / "meta/episodes.jsonl")
    assert [e["episode_index"] for e in episodes] == list(range(len(expected_lengths)))
    assert [e["length"] for e in episodes] == expected_lengths
    stats = read_jsonl(root / "meta/episodes_stats.jsonl")
    assert [s["episode_index"] for s in stats] == list(range(len(expected_lengths)))
    start = 0
    for k, n in enumerate(expected_lengths):
        table = pq.read_table(root / f"data/chunk-000/episode_{k:06d}.parquet")
        assert table.num_rows == n
        assert table.column("index").to_pylist() == list(range(start, start + n))
        start += n
        for c in cameras:
            assert video.count_frames(root / f"videos/chunk-000/observation.images.{c}/episode_{k:06d}.mp4") == n


def test_layout_and_frame_counts(dataset) -> None:
    root, _ = dataset
    check_dataset(root, LENGTHS)
    assert not (root / LOCK_FILE).exists(), "a closed writer leaves no lock file"


def test_info_json(dataset) -> None:
    root, _ = dataset
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v2.1"
    assert info["robot_type"] == "unitree_g1_dex3"
    assert info["fps"] == 20
    assert (info["total_tasks"], info["total_chunks"], info["chunks_size"]) == (1, 1, 1000)
    assert info["splits"] == {"train": "0:3"}
    assert info["data_path"] == "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
    assert info["video_path"] == "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
    features = info["features"]
    for key in ("observation.state", "action"):
        assert features[key] == {"dtype": "float32", "shape": [28], "names": list(JOINT_NAMES)}
    for camera in WRIST_SET:
        feature = features[f"observation.images.{camera}"]
        assert feature["dtype"] == "video"
        assert feature["shape"] == [64, 64, 3]
        assert feature["names"] == ["height", "width", "channel"]
        assert feature["info"]["video.codec"] == "h264"
        assert feature["info"]["video.pix_fmt"] == "yuv420p"
        assert feature["info"]["video.fps"] == 20
    assert features["timestamp"]["dtype"] == "float32"
    for key in ("frame_index", "episode_index", "index", "task_index"):
        assert features[key]["dtype"] == "int64"


def test_episode_rows_and_tasks(dataset) -> None:
    root, episodes = dataset
    rows = read_jsonl(root / "meta/episodes.jsonl")
    assert read_jsonl(root / "meta/tasks.jsonl") == [{"task_index": 0, "task": v21.DEFAULT_TASK}]
    for row, (_, _, _, metadata) in zip(rows, episodes):
        assert row["tasks"] == [v21.DEFAULT_TASK]
        for field in v21.REQUIRED_DEMONSTRATION_FIELDS:
            assert row[field] == metadata[field]


def test_parquet_contents(dataset) -> None:
    root, episodes = dataset
    for k, (states, actions, _, _) in enumerate(episodes):
        table = pq.read_table(root / f"data/chunk-000/episode_{k:06d}.parquet")
        assert table.column_names == [
            "observation.state", "action", "timestamp", "frame_index", "episode_index", "index", "task_index"
        ]
        for key in ("observation.state", "action"):
            column_type = table.schema.field(key).type
            assert pa.types.is_fixed_size_list(column_type) and column_type.list_size == 28
            assert column_type.value_type == pa.float32()
        np.testing.assert_array_equal(column_matrix(table, "observation.state"), states)
        np.testing.assert_array_equal(column_matrix(table, "action"), actions)
        n = len(states)
        np.testing.assert_allclose(table.column("timestamp").to_numpy(), np.arange(n) / FPS, atol=1e-6)
        assert table.column("frame_index").to_pylist() == list(range(n))
        assert set(table.column("episode_index").to_pylist()) == {k}
        assert set(table.column("task_index").to_pylist()) == {0}


def test_decoded_videos_equal_written_frames(dataset) -> None:
    root, episodes = dataset
    for k, (_, _, images, _) in enumerate(episodes):
        for camera, frames in images.items():
            decoded = video.decode_frames(root / f"videos/chunk-000/observation.images.{camera}/episode_{k:06d}.mp4")
            assert_within_codec_tolerance(decoded, frames)


def test_episode_stats(dataset) -> None:
    root, episodes = dataset
    for row, (states, _, images, _) in zip(read_jsonl(root / "meta/episodes_stats.jsonl"), episodes):
        stats = row["stats"]
        np.testing.assert_allclose(stats["observation.state"]["mean"], states.mean(axis=0), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(stats["observation.state"]["min"], states.min(axis=0))
        assert stats["observation.state"]["count"] == [len(states)]
        high = stats["observation.images.cam_high"]
        assert np.asarray(high["mean"]).shape == (3, 1, 1)
        pixels = images["cam_high"].reshape(-1, 3) / 255
        np.testing.assert_allclose(np.ravel(high["mean"]), pixels.mean(axis=0), atol=1e-9)
        np.testing.assert_allclose(np.ravel(high["std"]), pixels.std(axis=0), atol=1e-9)
        assert 0 <= np.min(high["min"]) <= np.max(high["max"]) <= 1
        assert set(stats) == {"observation.state", "action", "timestamp", "frame_index", "episode_index", "index",
                              "task_index", *(f"observation.images.{c}" for c in WRIST_SET)}
        values = np.sort(images["cam_high"].reshape(-1, 3), axis=0)
        for stat in ("q01", "q50", "q99"):  # exact: the smallest 8-bit value whose cumulative share reaches q
            rank = np.ceil(int(stat[1:]) / 100 * len(values)).astype(int) - 1
            np.testing.assert_allclose(np.ravel(high[stat]), values[rank] / 255)
        np.testing.assert_allclose(stats["observation.state"]["q90"], np.quantile(states, 0.9, axis=0), rtol=1e-6)


def test_dataset_stats_json_has_what_groot_needs(dataset) -> None:
    root, episodes = dataset
    stats = json.loads((root / "meta/stats.json").read_text())
    states = np.concatenate([e[0] for e in episodes])
    for feature in ("observation.state", "action"):
        assert {"min", "max", "mean", "std", "q01", "q99"} <= set(stats[feature])
        # every stat, count included, one value per dimension: GR00T N1.5 slices each by the modality slices
        assert {s: np.shape(v) for s, v in stats[feature].items()} == {s: (DOF,) for s in STAT_KEYS}
        assert stats[feature]["count"] == [sum(LENGTHS)] * DOF
    for camera in WRIST_SET:  # camera stats keep lerobot's shapes: (3, 1, 1), count [n]
        high = stats[f"observation.images.{camera}"]
        assert {s: np.shape(v) for s, v in high.items()} == {**{s: (3, 1, 1) for s in STAT_KEYS}, "count": (1,)}
    np.testing.assert_allclose(stats["observation.state"]["min"], states.min(axis=0))
    np.testing.assert_allclose(stats["observation.state"]["std"], states.std(axis=0), rtol=1e-4, atol=1e-6)
    assert (np.array(stats["observation.state"]["q01"]) <= np.array(stats["observation.state"]["q99"])).all()


def test_modality_slices_cover_the_28_dims(dataset) -> None:
    root, _ = dataset
    modality = json.loads((root / "meta/modality.json").read_text())
    for part in ("state", "action"):
        covered = sorted(i for s in modality[part].values() for i in range(s["start"], s["end"]))
        assert covered == list(range(28))
        for name, s in modality[part].items():
            side, group = name.split("_")
            assert (s["start"], s["end"]) == (group_slice(side, group).start, group_slice(side, group).stop)
    assert modality["video"] == {**{c: {"original_key": f"observation.images.{c}"} for c in WRIST_SET},
                                 "rs_view": {"original_key": "observation.images.cam_high"}}  # GR00T's unitree_g1
    assert modality["annotation"] == {"human.task_description": {"original_key": "task_index"}}


def test_high_camera_only(tmp_path: Path) -> None:
    root = tmp_path / "P_real"
    with DatasetWriter(root, fps=FPS, cameras="high", image_size=SIZE) as w:
        w.add_episode(*make_episode(12, 0, cameras=("cam_high",)))
    check_dataset(root, [12], cameras=("cam_high",))
    assert list(json.loads((root / "meta/modality.json").read_text())["video"]) == ["cam_high", "rs_view"]


def test_streamed_images(tmp_path: Path) -> None:
    states, actions, images, metadata = make_episode(15, 4, cameras=("cam_high",))
    with DatasetWriter(tmp_path / "d", fps=FPS, cameras="high", image_size=SIZE) as w:
        w.add_episode(states, actions, {"cam_high": (f for f in images["cam_high"])}, metadata)
    check_dataset(tmp_path / "d", [15], cameras=("cam_high",))


def _stage_in_worker(args):
    root, spec, k, n = args
    return stage_episode(root, spec, k, *make_episode(n, k))


def test_workers_stage_out_of_order_and_the_writer_commits_in_order(tmp_path: Path) -> None:
    root = tmp_path / "parallel"
    lengths = [9, 14, 11, 10]
    with DatasetWriter(root, fps=FPS, image_size=SIZE) as w:
        with ProcessPoolExecutor(2) as pool:
            staged = list(pool.map(_stage_in_worker, [(root, w.spec, k, n) for k, n in enumerate(lengths)]))
        assert w.commit(staged[2]) == []
        assert w.commit(staged[3]) == []
        assert w.pending_indices == [2, 3]
        assert w.commit(staged[0]) == [0]
        assert w.commit(staged[1]) == [1, 2, 3]
    check_dataset(root, lengths)


def test_close_with_a_missing_episode_raises(tmp_path: Path) -> None:
    w = DatasetWriter(tmp_path / "gap", fps=FPS, image_size=SIZE)
    w.add_episode(*make_episode(5, 1), episode_index=1)
    with pytest.raises(RuntimeError, match=r"episodes \[1\].*episode 0 never arrived"):
        w.close()
    assert not (tmp_path / "gap" / v21.STAGING).exists() or not any((tmp_path / "gap" / v21.STAGING).iterdir())


def test_simulated_crash_is_repaired_and_resumed(tmp_path: Path) -> None:
    root = tmp_path / "crashed"
    lengths = [10, 12, 8, 9]
    with DatasetWriter(root, fps=FPS, image_size=SIZE) as w:
        for k in range(2):
            w.add_episode(*make_episode(lengths[k], k))
    # What a kill -9 during the commit of episode 2 can leave: its files renamed into place, its stats line,
    # a torn episodes.jsonl line, temporary files, a staging directory, and info.json totals of the past.
    staged = stage_episode(root, v21.DatasetSpec(FPS, WRIST_SET, SIZE), 2, *make_episode(lengths[2], 2))
    for camera in WRIST_SET:
        key = f"observation.images.{camera}"
        os.replace(staged.staging_dir / f"{key}.mp4", root / f"videos/chunk-000/{key}/episode_000002.mp4")
    os.replace(staged.staging_dir / "frames.parquet", root / "data/chunk-000/episode_000002.parquet")
    (root / "data/chunk-000/episode_000003.parquet.partial").write_bytes(b"PAR1 half")
    with open(root / "meta/episodes_stats.jsonl", "a") as f:
        f.write(json.dumps({"episode_index": 2, "stats": staged.stats}) + "\n")
    with open(root / "meta/episodes.jsonl", "a") as f:
        f.write('{"episode_index": 2, "tasks": ["pick up the ap')
    (root / "meta/info.json.partial").write_text("{")

    with DatasetWriter(root, fps=FPS, image_size=SIZE) as w:
        assert w.num_episodes == 2
        check_dataset(root, lengths[:2])
        for k in range(2, 4):
            w.add_episode(*make_episode(lengths[k], k))
    check_dataset(root, lengths)


def test_info_totals_lagging_after_a_crash_are_recomputed(tmp_path: Path) -> None:
    root = tmp_path / "lag"
    with DatasetWriter(root, fps=FPS, cameras="high", image_size=SIZE) as w:
        for k in range(2):
            w.add_episode(*make_episode(6, k, cameras=("cam_high",)))
    info = json.loads((root / "meta/info.json").read_text())
    info["total_episodes"], info["total_frames"] = 1, 6
    (root / "meta/info.json").write_text(json.dumps(info))
    DatasetWriter(root, fps=FPS, cameras="high", image_size=SIZE).close()
    check_dataset(root, [6, 6], cameras=("cam_high",))


CRASH_SCRIPT = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {tests!r})
    from handprior.data.writer import DatasetWriter
    from test_writer import make_episode
    w = DatasetWriter({root!r}, fps=20.0, image_size=(64, 64))
    print("ready", flush=True)
    for k in range(w.num_episodes, 1000):
        w.add_episode(*make_episode(8 + k % 5, k))
        print("added", k, flush=True)
    """
)


def test_kill_9_leaves_a_repairable_dataset(tmp_path: Path) -> None:
    root = tmp_path / "killed"
    script = CRASH_SCRIPT.format(tests=str(Path(__file__).parent), root=str(root))
    for delay in (0.9, 0.55):
        process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
        assert process.stdout.readline().strip() == "ready"
        # one episode committed for certain (a slow machine need not have written one in a fixed time), then the
        # kill lands wherever the writer is after `delay`: mid-episode or between two
        assert process.stdout.readline().startswith("added")
        time.sleep(delay)
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
        process.stdout.close()
        # Before any repair, every complete episodes.jsonl line names an episode whose files are all there.
        lines = (root / "meta/episodes.jsonl").read_text().split("\n")
        for row in map(json.loads, filter(None, lines[:-1])):
            k = row["episode_index"]
            assert pq.read_table(root / f"data/chunk-000/episode_{k:06d}.parquet").num_rows == row["length"]
            for camera in WRIST_SET:
                mp4 = root / f"videos/chunk-000/observation.images.{camera}/episode_{k:06d}.mp4"
                assert video.count_frames(mp4) == row["length"]
    with DatasetWriter(root, fps=FPS, image_size=SIZE) as w:
        committed = w.num_episodes
        assert committed > 0
        w.add_episode(*make_episode(8 + committed % 5, committed))
    check_dataset(root, [8 + k % 5 for k in range(committed + 1)])


def corrupted_episode(case: str):
    """A 10-frame episode with one defect."""
    states, actions, images, metadata = make_episode(10, 1)
    high = images["cam_high"]
    if case == "27-D state":
        states = states[:, :27]
    elif case == "short action":
        actions = actions[:9]
    elif case == "short video array":
        images["cam_high"] = high[:9]
    elif case == "short video stream":
        images["cam_high"] = iter(high[:4])
    elif case == "empty video stream":
        images["cam_high"] = iter(())
    elif case == "long video stream":
        images["cam_high"] = iter(smooth_frames(11, size=64))
    elif case == "missing wrist cameras":
        images = {"cam_high": high}
    elif case == "wrong image size":
        images["cam_high"] = smooth_frames(10, size=32)
    elif case == "missing metadata field":
        del metadata["hand"]
    elif case == "27 pose values":
        metadata["pose_values"] = [0.0] * 27
    elif case == "NaN state":
        states[0, 5] = np.nan
    return states, actions, images, metadata


@pytest.mark.parametrize(
    "case, message",
    [
        ("27-D state", r"observation.state has shape \(10, 27\)"),
        ("short action", "action has 9 frames but observation.state has 10"),
        ("short video array", "observation.images.cam_high has 9 frames but observation.state has 10"),
        ("short video stream", "observation.images.cam_high has 4 frames but"),
        ("empty video stream", "observation.images.cam_high has 0 frames but"),
        ("long video stream", "observation.images.cam_high has more frames"),
        ("missing wrist cameras", r"missing \['cam_left_wrist', 'cam_right_wrist'\]"),
        ("wrong image size", r"observation.images.cam_high frame 0 is uint8 \(32, 32, 3\); expected uint8 \(64, 64, 3\)"),
        ("missing metadata field", r"metadata lacks \['hand'\]"),
        ("27 pose values", "pose_values must be 28 finite floats"),
        ("NaN state", "observation.state is not finite at frame 0, joint left_wrist_pitch_joint"),
    ],
)
def test_corrupt_input_is_refused(tmp_path: Path, case: str, message: str) -> None:
    root = tmp_path / "refuse"
    with DatasetWriter(root, fps=FPS, image_size=SIZE) as w:
        w.add_episode(*make_episode(10, 0))
        with pytest.raises(ValueError, match=message) as info:
            w.add_episode(*corrupted_episode(case))
        assert f"{root}: episode 1" in str(info.value)
        assert w.num_episodes == 1
    check_dataset(root, [10])  # unchanged, nothing left in .staging


def test_reopening_with_other_settings_is_refused(dataset, tmp_path: Path) -> None:
    root, _ = dataset
    with pytest.raises(ValueError, match=r"info.json: field 'fps' is 20; the writer was asked for 30"):
        DatasetWriter(root, fps=30.0, image_size=SIZE)
    with pytest.raises(ValueError, match=r"info.json: field 'features' describes cameras"):
        DatasetWriter(root, fps=FPS, cameras="high", image_size=SIZE)
    with pytest.raises(ValueError, match="tasks.jsonl holds the tasks"):
        DatasetWriter(root, fps=FPS, image_size=SIZE, task="stack the cups")


def test_one_writer_at_a_time(tmp_path: Path) -> None:
    with DatasetWriter(tmp_path / "d", fps=FPS, image_size=SIZE):
        with pytest.raises(ValueError, match="another process is writing"):
            DatasetWriter(tmp_path / "d", fps=FPS, image_size=SIZE)


def test_damage_that_is_not_a_crash_is_refused(tmp_path: Path) -> None:
    root = tmp_path / "damaged"
    with DatasetWriter(root, fps=FPS, cameras="high", image_size=SIZE) as w:
        for k in range(2):
            w.add_episode(*make_episode(5, k, cameras=("cam_high",)))
    video_path = root / "videos/chunk-000/observation.images.cam_high/episode_000001.mp4"
    video_path.rename(video_path.with_suffix(".bak"))
    missing = "committed episode 1 lacks videos/chunk-000/observation.images.cam_high/episode_000001.mp4"
    with pytest.raises(ValueError, match=missing):
        DatasetWriter(root, fps=FPS, cameras="high", image_size=SIZE)
    video_path.with_suffix(".bak").rename(video_path)
    lines = (root / "meta/episodes.jsonl").read_text().splitlines()
    (root / "meta/episodes.jsonl").write_text("\n".join(["{broken", lines[1]]) + "\n")
    with pytest.raises(ValueError, match="episodes.jsonl: line 1 is not valid JSON"):
        DatasetWriter(root, fps=FPS, cameras="high", image_size=SIZE)


def test_v30_copy(dataset, tmp_path: Path) -> None:
    src, _ = dataset
    dst = write_v30_copy(src, tmp_path / "v30")
    assert all_files(dst) == {
        "meta/info.json", "meta/stats.json", "meta/tasks.parquet", "meta/modality.json",
        "meta/episodes/chunk-000/file-000.parquet", "data/chunk-000/file-000.parquet",
        *(f"videos/observation.images.{c}/chunk-000/file-000.mp4" for c in WRIST_SET),
    }
    info = json.loads((dst / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    assert info["total_episodes"] == 3 and info["total_frames"] == sum(LENGTHS)
    assert info["features"]["observation.state"]["fps"] == 20

    data = pq.read_table(dst / "data/chunk-000/file-000.parquet")
    episodes = pq.read_table(dst / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    v21_rows = read_jsonl(src / "meta/episodes.jsonl")
    for row, source_row in zip(episodes, v21_rows):
        k = row["episode_index"]
        for field, value in source_row.items():
            assert row[field] == value
        part = data.slice(row["dataset_from_index"], row["dataset_to_index"] - row["dataset_from_index"])
        assert part.equals(pq.read_table(src / f"data/chunk-000/episode_{k:06d}.parquet"))
        assert row["data/chunk_index"] == row["data/file_index"] == 0
        for camera in WRIST_SET:
            key = f"observation.images.{camera}"
            frames = video.decode_frames(
                dst / f"videos/{key}/chunk-000/file-000.mp4",
                row[f"videos/{key}/from_timestamp"], row[f"videos/{key}/to_timestamp"],
            )
            v21_frames = video.decode_frames(src / f"videos/chunk-000/{key}/episode_{k:06d}.mp4")
            np.testing.assert_array_equal(frames, v21_frames)
        assert np.asarray(row["stats/observation.images.cam_high/mean"]).shape == (3, 1, 1)
        for stat in ("q01", "q10", "q50", "q90", "q99"):  # the per-episode quantiles lerobot 0.4 writes
            assert np.asarray(row[f"stats/observation.images.cam_high/{stat}"]).shape == (3, 1, 1)
            states = column_matrix(part, "observation.state")
            np.testing.assert_allclose(row[f"stats/observation.state/{stat}"],
                                       np.quantile(states, int(stat[1:]) / 100, axis=0), rtol=1e-6, atol=1e-7)

    stats = json.loads((dst / "meta/stats.json").read_text())
    all_states = column_matrix(data, "observation.state")
    np.testing.assert_allclose(stats["observation.state"]["mean"], all_states.mean(axis=0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(stats["observation.state"]["std"], all_states.std(axis=0), rtol=1e-4, atol=1e-6)
    assert stats["observation.state"]["count"] == [sum(LENGTHS)]
    tasks = pq.read_table(dst / "meta/tasks.parquet")
    assert tasks.to_pylist() == [{"task_index": 0, "task": v21.DEFAULT_TASK}]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]

    with pytest.raises(ValueError, match="exists and is not empty"):
        write_v30_copy(src, dst)


def test_v30_copy_of_a_dataset_without_quantiles_computes_them(dataset, tmp_path: Path) -> None:
    src, _ = dataset
    old = tmp_path / "old"
    shutil.copytree(src, old)
    rows = read_jsonl(old / "meta/episodes_stats.jsonl")
    stripped = [{**r, "stats": {f: {k: v for k, v in s.items() if not k.startswith("q")} for f, s in r["stats"].items()}}
                for r in rows]
    (old / "meta/episodes_stats.jsonl").write_text("".join(json.dumps(r) + "\n" for r in stripped))
    dst = write_v30_copy(old, tmp_path / "v30")
    episodes = pq.read_table(dst / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    for row, original in zip(episodes, rows):
        np.testing.assert_allclose(row["stats/observation.state/q10"], original["stats"]["observation.state"]["q10"])
        assert np.asarray(row["stats/observation.images.cam_left_wrist/q90"]).shape == (3, 1, 1)
    assert "q99" in json.loads((dst / "meta/stats.json").read_text())["action"]


def test_v30_copy_refuses_inconsistent_sources(dataset, tmp_path: Path) -> None:
    src, _ = dataset
    copy = tmp_path / "copy"
    shutil.copytree(src, copy)
    (copy / "videos/chunk-000/observation.images.cam_left_wrist/episode_000001.mp4").unlink()
    with pytest.raises(ValueError, match="episode_000001.mp4"):
        write_v30_copy(copy, tmp_path / "v30")
    assert not (tmp_path / "v30").exists()


def test_v30_copy_refuses_a_source_whose_parquets_lack_a_declared_feature(dataset, tmp_path: Path) -> None:
    src, _ = dataset
    copy = tmp_path / "copy"
    shutil.copytree(src, copy)
    path = copy / "data/chunk-000/episode_000002.parquet"
    pq.write_table(pq.read_table(path).drop_columns(["action"]), path)
    with pytest.raises(ValueError, match="episode_000002.parquet lacks the column 'action'"):
        write_v30_copy(copy, tmp_path / "v30")
    assert not (tmp_path / "v30").exists()


def test_a_foreign_directory_is_not_taken_over(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match=r"neither empty nor a dataset \(it holds \['notes.txt'\]\)"):
        DatasetWriter(tmp_path, fps=FPS, image_size=SIZE)
    assert all_files(tmp_path) == {"notes.txt"}
