"""The LeRobot reader, v2.1 and v3.0, on datasets these tests write themselves with pyarrow.

``write_v21`` and ``write_v30`` are also used by ``test_cli_metrics.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from handprior.data.lerobot import DatasetError, open_dataset, parse_field_map, read_episodes_meta
from handprior.embodiment import DOF

FPS = 10
CAMERA = "observation.images.cam_high"
UNITREE_NAMES = [["kLeftShoulderPitch"] + [f"k{i}" for i in range(1, DOF)]]
LAYOUT_KEYS = ("data/", "videos/", "dataset_from_index", "dataset_to_index", "meta/")
FEATURE_NAMES = {"flat": [f"j{i}" for i in range(DOF)], "nested": UNITREE_NAMES, None: None}


def make_episodes(rng, n=4, length=12, locations=("left", "right"), policy="A1", pose="pose01") -> list[dict]:
    """Episode content: metadata, state and action frames; the apple's side moves more."""
    episodes = []
    for k in range(n):
        location = locations[k % len(locations)]
        state = rng.normal(size=(length + k, DOF)).astype(np.float32)
        delta = rng.normal(size=state.shape).astype(np.float32)
        delta[:, slice(7, 14) if location == "right" else slice(0, 7)] *= 3  # the apple's arm moves more
        episodes.append({
            "meta": {"policy": policy, "pose": pose, "pose_values": rng.normal(size=DOF).round(3).tolist(),
                     "apple_location": location, "success": bool(k % 2),
                     "hand": "right" if location == "center" else location, "seed": 100 + k},
            "state": state,
            "action": state + delta,
        })
    return episodes


def _features(names, video: bool) -> dict:
    vector = {"dtype": "float32", "shape": [DOF], **({"names": names} if names is not None else {})}
    features = {"observation.state": vector, "action": dict(vector)}
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        features[key] = {"dtype": "float32" if key == "timestamp" else "int64", "shape": [1], "names": None}
    if video:
        features[CAMERA] = {"dtype": "video", "shape": [32, 32, 3], "names": ["height", "width", "channel"]}
    return features


def _frames_table(episode: dict, k: int, start_index: int, vector_type, columns=("observation.state", "action")):
    n = len(episode["state"])
    data = {
        "observation.state": pa.array(list(episode["state"]), type=vector_type),
        "action": pa.array(list(episode["action"]), type=vector_type),
        "timestamp": pa.array(np.arange(n, dtype=np.float32) / FPS),
        "frame_index": pa.array(np.arange(n, dtype=np.int64)),
        "episode_index": pa.array(np.full(n, k, dtype=np.int64)),
        "index": pa.array(np.arange(start_index, start_index + n, dtype=np.int64)),
        "task_index": pa.array(np.zeros(n, dtype=np.int64)),
    }
    renamed = dict(zip(("observation.state", "action"), columns))
    return pa.table({renamed.get(name, name): column for name, column in data.items()})


def write_v21(root: Path, episodes: list[dict], *, names="flat", meta_in_dataset=True, tasks=True, videos=None,
              columns=("observation.state", "action")) -> Path:
    """A v2.1 dataset (one parquet per episode, ``list<float>`` vectors, episodes.jsonl)."""
    (root / "meta").mkdir(parents=True)
    info = {
        "codebase_version": "v2.1", "fps": FPS, "chunks_size": 1000, "total_episodes": len(episodes),
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
        "features": _features(FEATURE_NAMES[names], videos is not None),
    }
    (root / "meta" / "info.json").write_text(json.dumps(info))
    lines, start = [], 0
    for k, episode in enumerate(episodes):
        path = root / "data" / "chunk-000" / f"episode_{k:06d}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(_frames_table(episode, k, start, pa.list_(pa.float32()), columns), path)
        start += len(episode["state"])
        row = {"episode_index": k, "tasks": ["pick the apple"], "length": len(episode["state"])}
        lines.append(json.dumps({**row, **(episode["meta"] if meta_in_dataset else {})}))
        if videos is not None:
            video = root / "videos" / "chunk-000" / CAMERA / f"episode_{k:06d}.mp4"
            write_mp4(video, videos[k])
    (root / "meta" / "episodes.jsonl").write_text("\n".join(lines) + "\n")
    if tasks:
        (root / "meta" / "tasks.jsonl").write_text(json.dumps({"task_index": 0, "task": "pick the apple"}) + "\n")
    return root


def write_v30(root: Path, episodes: list[dict], *, episodes_per_file=2, videos=None) -> Path:
    """The same content as a v3.0 dataset (several episodes per data/video file, fixed-size vectors)."""
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    info = {
        "codebase_version": "v3.0", "fps": FPS, "chunks_size": 1000, "total_episodes": len(episodes),
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": _features([f"j{i}" for i in range(DOF)], videos is not None),
    }
    (root / "meta" / "info.json").write_text(json.dumps(info))
    (root / "meta" / "stats.json").write_text(json.dumps({}))
    pq.write_table(pa.table({"task_index": [0], "task": ["pick the apple"]}), root / "meta" / "tasks.parquet")
    rows, start = [], 0
    for first in range(0, len(episodes), episodes_per_file):
        file_index = first // episodes_per_file
        group = list(range(first, min(first + episodes_per_file, len(episodes))))
        tables, clock = [], 0.0
        for k in group:
            n = len(episodes[k]["state"])
            tables.append(_frames_table(episodes[k], k, start, pa.list_(pa.float32(), DOF)))
            row = {"episode_index": k, "tasks": ["pick the apple"], "length": n, "data/chunk_index": 0,
                   "data/file_index": file_index, "dataset_from_index": start, "dataset_to_index": start + n,
                   "stats/action/mean": [0.0] * DOF, **episodes[k]["meta"]}
            if videos is not None:
                row.update({f"videos/{CAMERA}/chunk_index": 0, f"videos/{CAMERA}/file_index": file_index,
                            f"videos/{CAMERA}/from_timestamp": clock, f"videos/{CAMERA}/to_timestamp": clock + n / FPS})
            clock += n / FPS
            start += n
            rows.append(row)
        path = root / "data" / "chunk-000" / f"file-{file_index:03d}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.concat_tables(tables), path)
        if videos is not None:
            write_mp4(root / "videos" / CAMERA / "chunk-000" / f"file-{file_index:03d}.mp4",
                      np.concatenate([videos[k] for k in group]))
    pq.write_table(pa.Table.from_pylist(rows), root / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    return root


def write_mp4(path: Path, frames: np.ndarray) -> None:
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=FPS)
        stream.width, stream.height, stream.pix_fmt = frames.shape[2], frames.shape[1], "yuv420p"
        stream.options = {"crf": "10", "g": "4"}
        for image in frames:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")))
        container.mux(stream.encode())


def solid_frames(values) -> np.ndarray:
    return np.stack([np.full((32, 32, 3), v, dtype=np.uint8) for v in values])


def without_layout(episode: dict) -> dict:
    return {k: v for k, v in episode.items() if not k.startswith(LAYOUT_KEYS)}


@pytest.fixture()
def content():
    return make_episodes(np.random.default_rng(0))


def test_v21_and_v30_read_identically(tmp_path, content):
    v21 = open_dataset(write_v21(tmp_path / "v21", content))
    v30 = open_dataset(write_v30(tmp_path / "v30", content, episodes_per_file=3))
    assert (v21.version, v30.version, v21.fps, v30.fps) == ("v2.1", "v3.0", FPS, FPS)
    assert [without_layout(e) for e in v21.episodes] == [without_layout(e) for e in v30.episodes]
    assert v21.episodes[1]["apple_location"] == "right" and v21.episodes[1]["length"] == 13
    assert v21.tasks == v30.tasks == {0: "pick the apple"}
    a, b = v21.read_frames(), v30.read_frames()
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
    np.testing.assert_array_equal(a["action"][12:25], content[1]["action"])
    assert a["observation.state"].dtype == np.float32 and a["observation.state"].shape == (12 + 13 + 14 + 15, DOF)
    subset = v30.read_frames([3, 1])
    assert subset["episode_index"][0] == 3 and len(subset["action"]) == 15 + 13


def test_unitree_style_minimal_dataset_with_map_and_episodes_meta(tmp_path, content):
    root = write_v21(tmp_path / "unitree", content, names="nested", meta_in_dataset=False, tasks=False)
    info = json.loads((root / "meta" / "info.json").read_text())
    info["features"]["observation.images.cam_left_high"] = {"dtype": "video", "shape": [480, 640, 3]}
    (root / "meta" / "info.json").write_text(json.dumps(info))
    bare = open_dataset(root)
    assert set(bare.episodes[0]) == {"episode_index", "tasks", "length"} and bare.tasks == {}
    csv_path = tmp_path / "meta.csv"
    header = "episode_index,policy,pose,pose_values,apple_location,success,hand,seed"
    lines = [header] + [
        f"{k},A1,pose01,\"{json.dumps(e['meta']['pose_values'])}\",{e['meta']['apple_location']},"
        f"{'True' if e['meta']['success'] else 'false'},{e['meta']['hand']},{e['meta']['seed']}"
        for k, e in enumerate(content)
    ]
    csv_path.write_text("\n".join(lines) + "\n")
    rename = parse_field_map("observation.images.cam_left_high=observation.images.cam_high")
    dataset = open_dataset(root, field_map=rename, episodes_meta=csv_path)
    assert dataset.video_keys == ["observation.images.cam_high"]
    for episode, expected in zip(dataset.episodes, content):
        assert without_layout(episode) == {"episode_index": episode["episode_index"], "tasks": ["pick the apple"],
                                           "length": len(expected["state"]), **expected["meta"]}
    jsonl_path = tmp_path / "meta.jsonl"
    jsonl_path.write_text("".join(json.dumps({"episode_index": k, **e["meta"]}) + "\n" for k, e in enumerate(content)))
    assert open_dataset(root, episodes_meta=jsonl_path).episodes == dataset.episodes
    assert dataset.field_source(0, "apple_location") == str(csv_path)


def test_field_map_renames_data_columns(tmp_path, content):
    root = write_v21(tmp_path / "d", content, columns=("state", "act"))
    info = json.loads((root / "meta" / "info.json").read_text())
    old_names = {"observation.state": "state", "action": "act"}
    info["features"] = {old_names.get(k, k): v for k, v in info["features"].items()}
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError, match="no column 'observation.state'"):
        open_dataset(root).read_frames()
    frames = open_dataset(root, field_map=parse_field_map(["state=observation.state", "act=action"])).read_frames()
    np.testing.assert_array_equal(frames["action"][:12], content[0]["action"])


def test_parse_field_map():
    assert parse_field_map("a=b, c=d") == {"a": "b", "c": "d"}
    assert parse_field_map(["a=b", "c=d"]) == {"a": "b", "c": "d"}
    assert parse_field_map(None) == {}
    with pytest.raises(DatasetError, match="old=new"):
        parse_field_map("a")


def _drop_column(path: Path, column: str) -> None:
    table = pq.read_table(path)
    pq.write_table(table.drop_columns([column]), path)


def _replace_column(path: Path, column: str, values, type_) -> None:
    table = pq.read_table(path)
    pq.write_table(table.set_column(table.column_names.index(column), column, pa.array(values, type=type_)), path)


def _edit_jsonl(path: Path, k: int, **fields) -> None:
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    rows[k].update(fields)
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _with_nan(actions: np.ndarray, frame: int, joint: int) -> list[list[float]]:
    rows = [list(map(float, a)) for a in actions]
    rows[frame][joint] = float("nan")
    return rows


EPISODE_2 = "data/chunk-000/episode_000002.parquet"


@pytest.mark.parametrize(
    ("corrupt", "needles"),
    [
        (lambda r, c: _drop_column(r / EPISODE_2, "action"), [EPISODE_2, "'action'"]),
        (lambda r, c: _replace_column(r / EPISODE_2, "observation.state", [list(s[:27]) for s in c[2]["state"]],
                                      pa.list_(pa.float32())), [EPISODE_2, "observation.state", "27"]),
        (lambda r, c: _replace_column(r / EPISODE_2, "action", _with_nan(c[2]["action"], frame=3, joint=5),
                                      pa.list_(pa.float32())),
         [EPISODE_2, "'action'", "NaN", "episode 2", "frame 3"]),
        (lambda r, c: _edit_jsonl(r / "meta" / "episodes.jsonl", 1, apple_location="middle"),
         ["episodes.jsonl", "episode 1", "'middle'"]),
        (lambda r, c: _truncate(r / EPISODE_2), [EPISODE_2, "unreadable"]),
        (lambda r, c: _edit_jsonl(r / "meta" / "episodes.jsonl", 2, length=99), [EPISODE_2, "episode 2", "99"]),
        (lambda r, c: (r / EPISODE_2).unlink(), [EPISODE_2, "missing"]),
        (lambda r, c: _edit_jsonl(r / "meta" / "episodes.jsonl", 0, pose_values=[1.0] * 27),
         ["episodes.jsonl", "episode 0", "pose_values"]),
    ],
    ids=["missing-action", "27-D-state", "nan-action", "unknown-location", "truncated", "length-mismatch",
         "missing-file", "short-pose-values"],
)
def test_malformed_v21_datasets_are_refused_with_the_place(tmp_path, content, corrupt, needles):
    root = write_v21(tmp_path / "bad", content)
    corrupt(root, content)
    with pytest.raises(DatasetError) as failure:
        open_dataset(root).read_frames()
    for needle in needles:
        assert needle in str(failure.value)


def test_malformed_v30_datasets_are_refused_with_the_place(tmp_path, content):
    root = write_v30(tmp_path / "v30", content)
    data = root / "data" / "chunk-000" / "file-001.parquet"
    table = pq.read_table(data)
    pq.write_table(table.slice(0, table.num_rows - 1), data)
    with pytest.raises(DatasetError, match=r"file-001.parquet: episode 3 has 14 frames .* length 15"):
        open_dataset(root).read_frames()
    _truncate(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    with pytest.raises(DatasetError, match="file-000.parquet: unreadable"):
        open_dataset(root)


def test_metadata_problems_name_their_file(tmp_path, content):
    root = write_v21(tmp_path / "d", content, meta_in_dataset=False)
    meta = tmp_path / "meta.jsonl"
    meta.write_text(json.dumps({"episode_index": 1, "apple_location": "up"}) + "\n")
    with pytest.raises(DatasetError, match=r"meta.jsonl: episode 1: apple_location 'up'"):
        open_dataset(root, episodes_meta=meta)
    with pytest.raises(DatasetError, match="no feature or episode field 'cam_left_high'"):
        open_dataset(root, field_map={"cam_left_high": "cam_high"})
    info = json.loads((root / "meta" / "info.json").read_text())
    info["features"]["observation.state"]["shape"] = [27]
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError, match=r"info.json: feature 'observation.state' has shape \[27\]"):
        open_dataset(root)
    (root / "meta" / "info.json").write_text(json.dumps({**info, "codebase_version": "v1.6"}))
    with pytest.raises(DatasetError, match="v1.6"):
        open_dataset(root)
    (root / "meta" / "info.json").write_text("{")
    with pytest.raises(DatasetError, match="info.json: not valid JSON"):
        open_dataset(root)
    with pytest.raises(DatasetError, match="row 1 has no episode_index"):
        (tmp_path / "x.csv").write_text("pose\npose01\n")
        read_episodes_meta(tmp_path / "x.csv")


def test_video_frames_per_episode_in_both_layouts(tmp_path):
    pytest.importorskip("handprior.data.video")
    content = make_episodes(np.random.default_rng(1), n=3, length=6)
    videos = [solid_frames(range(10 * k, 10 * k + len(e["state"]) * 30, 30)) for k, e in enumerate(content)]
    v21 = open_dataset(write_v21(tmp_path / "v21", content, videos=videos))
    v30 = open_dataset(write_v30(tmp_path / "v30", content, episodes_per_file=3, videos=videos))
    for dataset in (v21, v30):
        for k in (0, 2):
            frames = dataset.video_frames(k, CAMERA)
            assert frames.shape == (len(content[k]["state"]), 32, 32, 3)
            np.testing.assert_allclose(frames.mean(axis=(1, 2, 3)), videos[k][:, 0, 0, 0], atol=6)
        with pytest.raises(DatasetError, match="no camera 'observation.images.cam_left_wrist'"):
            dataset.video_frames(0, "observation.images.cam_left_wrist")
    renamed = open_dataset(tmp_path / "v30", field_map={CAMERA: "observation.images.head"})
    assert renamed.video_frames(1, "observation.images.head").shape[0] == len(content[1]["state"])
    (tmp_path / "v21" / "videos" / "chunk-000" / CAMERA / "episode_000001.mp4").unlink()
    with pytest.raises(DatasetError, match="episode_000001.mp4: video of episode 1"):
        v21.video_frames(1, CAMERA)
