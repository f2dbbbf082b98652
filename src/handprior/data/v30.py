"""A LeRobot v3.0 copy of a v2.1 dataset (``handprior dataset convert --to v3.0 SRC DST``).

v3.0 layout::

    meta/info.json, meta/stats.json, meta/tasks.parquet, meta/modality.json (copied)
    meta/episodes/chunk-000/file-000.parquet    episode_index, tasks, length, data/…, videos/<key>/…, per-episode
                                                stats/<feature>/<min|max|mean|std|count|q01|q10|q50|q90|q99>,
                                                the handprior episode metadata
    data/chunk-000/file-000.parquet             every episode's rows
    videos/<video_key>/chunk-000/file-000.mp4   every episode's frames, cut by from/to timestamps

The per-episode quantile columns are those lerobot 0.4 writes (without them, appending to the copy with lerobot
fails on reload because the episodes files' columns differ).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from handprior.errors import InputError
from handprior import fileio
from handprior.data import v21, video
from handprior.data.stats import aggregate_stats, has_quantiles, image_stats, vector_stats
from handprior.data.v21 import read_jsonl

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_DIR = "meta/episodes"
EPISODES_PATH = EPISODES_DIR + "/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES = EPISODES_PATH.format(chunk_index=0, file_index=0)
"""The one episodes file this converter writes."""
TASKS_PARQUET = "meta/tasks.parquet"


def write_v30_copy(src: str | Path, dst: str | Path) -> Path:
    """Write the v2.1 dataset ``src`` as a LeRobot v3.0 dataset at ``dst`` (which must not exist yet, or be empty).

    Every episode goes into one data file and, per camera, one video file (chunk 0, file 0); an episode's
    rows are ``[dataset_from_index, dataset_to_index)`` of the data file and its frames are
    ``[from_timestamp, to_timestamp)`` seconds of the video file. Videos written by :func:`video.encode_video`
    are joined without re-encoding, so decoded frames are identical to the v2.1 ones. ``meta/episodes`` carries
    LeRobot's columns, the flattened per-episode stats and every other ``episodes.jsonl`` field (the handprior
    episode metadata). ``dst`` appears complete or not at all (built beside it, then renamed).

    Raises:
        ValueError: ``src`` is not a v2.x dataset, an episode's files disagree with ``episodes.jsonl``, or a
            parquet file lacks a (non-video) feature ``info.json`` declares (the message names the file).
    """
    src, dst = Path(src), Path(dst)
    if dst.exists() and any(dst.iterdir()):
        raise InputError(f"{dst} exists and is not empty")
    info_path = src / v21.INFO
    if not info_path.is_file():
        raise InputError(f"{src}: no {v21.INFO}; not a LeRobot dataset")
    try:
        info = json.loads(info_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{info_path}: not valid JSON ({exc}); repair or re-collect the dataset") from None
    if not isinstance(info, dict):
        raise InputError(f"{info_path}: expected a JSON object (LeRobot's info.json), got a {type(info).__name__}")
    if not str(info.get("codebase_version", "")).startswith("v2."):
        raise InputError(f"{info_path}: codebase_version is {info.get('codebase_version')!r}; expected v2.x")
    features = info.get("features")
    if not isinstance(features, dict) or not all(isinstance(f, dict) for f in features.values()):
        raise InputError(f"{info_path}: field 'features' must map each feature name to an object")
    try:
        float(info["fps"])
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{info_path}: field 'fps' must be a number, got {info.get('fps')!r}") from None
    episodes, torn = read_jsonl(src / v21.EPISODES)
    if torn:
        raise InputError(f"{src / v21.EPISODES} ends in a torn line; open it with DatasetWriter to repair it first")
    if not episodes:
        raise InputError(f"{src / v21.EPISODES}: the dataset has no episodes")
    episodes.sort(key=lambda e: e["episode_index"])
    stats_path = src / v21.EPISODES_STATS
    stats_by_episode = (
        {row["episode_index"]: row["stats"] for row in read_jsonl(stats_path)[0]} if stats_path.is_file() else {}
    )
    tasks = sorted(read_jsonl(src / v21.TASKS)[0], key=lambda t: t["task_index"])
    fps = float(info["fps"])
    video_keys = [k for k, f in info["features"].items() if f.get("dtype") == "video"]

    work = fileio.temporary_path(dst)
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    try:
        rows, tables = _v30_data(src, info, episodes, work)
        _complete_stats(src, info, episodes, stats_by_episode, tables, video_keys)
        for key in video_keys:
            _v30_video(src, info, episodes, key, fps, work, rows)
        _v30_episodes(episodes, stats_by_episode, rows, work)
        _v30_meta(info, tasks, episodes, stats_by_episode, video_keys, src, work)
        if dst.exists():
            dst.rmdir()
        os.replace(work, dst)
        fileio.fsync_path(dst.parent)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return dst


def _v2_path(src: Path, info: dict, template_key: str, episode_index: int, **extra) -> Path:
    chunk = episode_index // int(info.get("chunks_size", v21.CHUNKS_SIZE))
    return src / info[template_key].format(episode_chunk=chunk, episode_index=episode_index, **extra)


def _v30_data(src: Path, info: dict, episodes: list[dict], work: Path) -> tuple[list[dict], list[pa.Table]]:
    tables, rows, start = [], [], 0
    columns = [name for name, feature in info["features"].items() if feature.get("dtype") != "video"]
    for episode in episodes:
        k, n = episode["episode_index"], int(episode["length"])
        path = _v2_path(src, info, "data_path", k)
        if not path.is_file():
            raise InputError(f"{src}: episode {k} lacks {path.relative_to(src)}")
        try:
            table = pq.read_table(path)
        except (pa.ArrowInvalid, OSError) as exc:
            raise InputError(f"{path}: cannot read parquet ({exc})") from exc
        if table.num_rows != n:
            raise InputError(f"{path} has {table.num_rows} rows but {v21.EPISODES} says length {n}")
        absent = [name for name in columns if name not in table.column_names]
        if absent:  # the copy's info.json would declare a feature its data lacks
            raise InputError(f"{path} lacks the column {absent[0]!r}, a feature of {src / v21.INFO}")
        tables.append(table)
        rows.append({
            "episode_index": k,
            "data/chunk_index": 0,
            "data/file_index": 0,
            "dataset_from_index": start,
            "dataset_to_index": start + n,
        })
        start += n
    out = work / DATA_PATH.format(chunk_index=0, file_index=0)
    out.parent.mkdir(parents=True)
    try:
        data = pa.concat_tables(tables)
    except pa.ArrowInvalid as exc:
        raise InputError(f"{src}: episode parquet files have different columns ({exc})") from exc
    fileio.atomic_write(out, lambda f: pq.write_table(data, f))
    return rows, tables


def _v30_video(src: Path, info: dict, episodes: list[dict], key: str, fps: float, work: Path, rows: list[dict]) -> None:
    paths, lengths = [], []
    for episode in episodes:
        k, n = episode["episode_index"], int(episode["length"])
        path = _v2_path(src, info, "video_path", k, video_key=key)
        if not path.is_file():
            raise InputError(f"{src}: episode {k} lacks {path.relative_to(src)}")
        frames = video.count_frames(path)
        if frames != n:
            raise InputError(f"{path} has {frames} frames but {v21.EPISODES} says length {n}")
        paths.append(path)
        lengths.append(n)
    out = work / VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0)
    video.concatenate_videos(paths, out, fps, lengths)
    start = 0
    for row, n in zip(rows, lengths):
        row[f"videos/{key}/chunk_index"] = 0
        row[f"videos/{key}/file_index"] = 0
        row[f"videos/{key}/from_timestamp"] = start / fps
        row[f"videos/{key}/to_timestamp"] = (start + n) / fps
        start += n


def _v30_episodes(episodes: list[dict], stats_by_episode: dict, rows: list[dict], work: Path) -> None:
    columns: dict[str, list] = {"episode_index": [], "tasks": [], "length": []}
    for name in (*rows[0], *(k for e in episodes for k in e)):
        columns.setdefault(name, [])
    stat_names = sorted({
        f"stats/{feature}/{stat}"
        for stats in stats_by_episode.values() for feature, by_stat in stats.items() for stat in by_stat
    })
    for name in stat_names:
        columns[name] = []
    columns["meta/episodes/chunk_index"] = []
    columns["meta/episodes/file_index"] = []
    for episode, row in zip(episodes, rows):
        stats = stats_by_episode.get(episode["episode_index"], {})
        values = {**row, **episode, "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0}
        for name in stat_names:
            _, feature, stat = name.split("/", 2)
            values[name] = stats.get(feature, {}).get(stat)
        for name, column in columns.items():
            column.append(values.get(name))
    out = work / EPISODES
    out.parent.mkdir(parents=True)
    table = pa.table({name: pa.array(values) for name, values in columns.items()})
    fileio.atomic_write(out, lambda f: pq.write_table(table, f))


def _complete_stats(
    src: Path, info: dict, episodes: list[dict], stats_by_episode: dict, tables: list[pa.Table], video_keys: list[str]
) -> None:
    """Give every episode whose ``episodes_stats.jsonl`` line lacks a feature or a quantile (datasets written before
    quantiles, or by other tools) stats computed from its frames: its parquet columns and decoded videos."""
    numeric = [k for k, f in info["features"].items() if f.get("dtype") not in ("video", "image", "string")]
    for episode, table in zip(episodes, tables):
        k = episode["episode_index"]
        have = stats_by_episode.get(k, {})
        if all(name in have for name in (*numeric, *video_keys)) and has_quantiles(have):
            continue
        stats = {}
        for name in numeric:
            if name in table.column_names:
                column = np.asarray(table.column(name).to_pylist(), dtype=np.float64)
                stats[name] = vector_stats(column.reshape(len(column), -1))
        for key in video_keys:
            stats[key] = image_stats(video.decode_frames(_v2_path(src, info, "video_path", k, video_key=key)))
        stats_by_episode[k] = stats


def _v30_meta(
    info: dict, tasks: list[dict], episodes: list[dict], stats_by_episode: dict, video_keys: list[str], src: Path,
    work: Path,
) -> None:
    info = json.loads(json.dumps(info))
    info["codebase_version"] = CODEBASE_VERSION
    info.pop("total_chunks", None)
    info.pop("total_videos", None)
    info["data_files_size_in_mb"] = 100
    info["video_files_size_in_mb"] = 500
    info["data_path"] = DATA_PATH
    info["video_path"] = VIDEO_PATH if video_keys else None
    for key, feature in info["features"].items():
        if feature.get("dtype") == "video":
            feature.setdefault("info", {})["video.codec"] = video.probe_codec(
                work / VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0)
            )
        else:
            feature["fps"] = info["fps"]
    fileio.write_json(work / v21.INFO, info, indent=4)
    per_episode = [stats_by_episode[e["episode_index"]] for e in episodes]
    fileio.write_json(work / v21.STATS, aggregate_stats(per_episode), indent=4)
    _write_tasks_parquet(tasks, work / TASKS_PARQUET)
    if (src / v21.MODALITY).is_file():
        fileio.write_bytes(work / v21.MODALITY, (src / v21.MODALITY).read_bytes())


def _write_tasks_parquet(tasks: list[dict], path: Path) -> None:
    """``meta/tasks.parquet``: columns task_index and task; pandas reads ``task`` back as the index, as LeRobot
    expects (``pd.read_parquet(path).index`` are the task strings)."""
    pandas_metadata = {
        "index_columns": ["task"],
        "column_indexes": [
            {"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
             "metadata": {"encoding": "UTF-8"}},
        ],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object",
             "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    table = pa.table({
        "task_index": pa.array([int(t["task_index"]) for t in tasks], pa.int64()),
        "task": pa.array([str(t["task"]) for t in tasks], pa.string()),
    }).replace_schema_metadata({"pandas": json.dumps(pandas_metadata)})
    fileio.atomic_write(path, lambda f: pq.write_table(table, f))
