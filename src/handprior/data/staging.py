"""Staging: everything expensive about one episode (validation, video encoding, stats, its parquet rows),
runnable in a worker process.

Workers call :func:`stage_episode` into the dataset's ``.staging`` directory and hand the small
:class:`StagedEpisode` to the one process that owns the :class:`~handprior.data.writer.DatasetWriter`, which
commits it (in ``episode_index`` order). The global ``index`` column is only known at commit time and is added
then.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from handprior.errors import InputError
from handprior import fileio
from handprior.data import video
from handprior.data.stats import ImageStats, vector_stats
from handprior.data.v21 import (
    ACTION,
    STATE,
    REQUIRED_DEMONSTRATION_FIELDS,
    RESERVED_EPISODE_FIELDS,
    STAGING,
    TASK_INDEX,
    DatasetSpec,
    video_key,
)
from handprior.embodiment import DOF, JOINT_NAMES

FRAMES_FILE = "frames.parquet"
"""The staged parquet rows in a staging directory."""

@dataclass(frozen=True)
class StagedEpisode:
    """An episode validated, encoded and waiting in ``<root>/.staging`` to be committed.

    Small and picklable: worker processes return it to the process owning the :class:`DatasetWriter`.

    Attributes:
        episode_index: the index it will be committed under.
        length: number of frames (parquet rows = video frames).
        metadata: the episode fields of ``episodes.jsonl`` beyond episode_index/tasks/length.
        stats: per-feature stats as in ``episodes_stats.jsonl``, except ``index`` (added at commit).
        staging_dir: holds :data:`FRAMES_FILE` and one ``<video_key>.mp4`` per camera.
    """

    episode_index: int
    length: int
    metadata: dict
    stats: dict
    staging_dir: Path


def stage_episode(
    root: str | Path,
    spec: DatasetSpec,
    episode_index: int,
    states: np.ndarray,
    actions: np.ndarray,
    images: Mapping[str, np.ndarray | Iterable[np.ndarray]],
    metadata: Mapping[str, Any],
) -> StagedEpisode:
    """Validate one episode, encode its videos and write its rows into the staging area of ``root``.

    Args:
        root: the dataset directory (a :class:`DatasetWriter` must own it to commit the result).
        spec: the dataset's :class:`DatasetSpec`.
        episode_index: the index the episode will be committed under (≥ 0).
        states: (n, 28) joint positions q_t in radians, DESIGN order (``observation.state``).
        actions: (n, 28) joint position targets a_t in radians (``action``).
        images: camera name (``cam_high``, …) → uint8 (n, H, W, 3) RGB frames, as an array or any iterable
            of (H, W, 3) frames (consumed once, camera by camera); exactly the cameras of ``spec``.
        metadata: the fields of DESIGN "Formats": policy, pose, pose_values (28 floats), apple_location,
            success, hand, seed; optionally condition and further JSON-serialisable fields.

    Raises:
        ValueError: for bad input; the message names the dataset, episode and field (and frame).
    """
    root = Path(root)
    where = f"{root}: episode {episode_index}"
    if not isinstance(episode_index, (int, np.integer)) or episode_index < 0:
        raise ValueError(f"{root}: episode_index must be a non-negative integer, got {episode_index!r}")
    episode_index = int(episode_index)
    states = _joint_matrix(states, f"{where}: observation.state")
    actions = _joint_matrix(actions, f"{where}: action")
    n = len(states)
    if n == 0:
        raise ValueError(f"{where}: observation.state has no frames")
    if len(actions) != n:
        raise ValueError(f"{where}: action has {len(actions)} frames but observation.state has {n}")
    metadata = _episode_metadata(metadata, where)
    missing = [c for c in spec.cameras if c not in images]
    extra = [c for c in images if c not in spec.cameras]
    if missing or extra:
        raise ValueError(
            f"{where}: images must hold exactly the cameras {list(spec.cameras)}"
            + (f"; missing {missing}" if missing else "")
            + (f"; unexpected {extra}" if extra else "")
        )

    staging_root = root / STAGING
    staging_root.mkdir(parents=True, exist_ok=True)
    staging_dir = Path(tempfile.mkdtemp(prefix=f"episode_{episode_index:06d}-", dir=staging_root))
    try:
        stats = {STATE: vector_stats(states), ACTION: vector_stats(actions)}
        for camera in spec.cameras:
            key = video_key(camera)
            accumulated = ImageStats()
            frames = _checked_frames(images[camera], n, spec.image_size, f"{where}: {key}", accumulated)
            video.encode_video(staging_dir / f"{key}.mp4", frames, spec.fps, durable=False)
            stats[key] = accumulated.result()
        table = _frame_table(states, actions, spec.fps, episode_index, stats)
        # Scratch files: the commit moves or rewrites them into the dataset durably (staging dies with a crash).
        fileio.atomic_write(staging_dir / FRAMES_FILE, lambda f: pq.write_table(table, f), durable=False)
    except BaseException:
        shutil.rmtree(staging_dir, ignore_errors=True)
        raise
    return StagedEpisode(episode_index, n, metadata, stats, staging_dir)


def _frame_table(states: np.ndarray, actions: np.ndarray, fps: float, episode_index: int, stats: dict) -> pa.Table:
    """The episode's parquet rows (without the global ``index``, known only at commit); adds the index columns'
    stats to ``stats``."""
    n = len(states)
    columns = {
        "timestamp": (np.arange(n) / fps).astype(np.float32),
        "frame_index": np.arange(n, dtype=np.int64),
        "episode_index": np.full(n, episode_index, dtype=np.int64),
        "task_index": np.full(n, TASK_INDEX, dtype=np.int64),
    }
    for name, values in columns.items():
        stats[name] = vector_stats(values[:, None])
    return pa.table({
        STATE: _fixed_list(states),
        ACTION: _fixed_list(actions),
        "timestamp": pa.array(columns["timestamp"], pa.float32()),
        **{name: pa.array(columns[name]) for name in ("frame_index", "episode_index", "task_index")},
    })


def _joint_matrix(values, name: str) -> np.ndarray:
    array = np.asarray(values)
    if array.ndim != 2 or array.shape[1] != DOF:
        raise ValueError(f"{name} has shape {array.shape}; expected (n, {DOF}): one {DOF}-D joint vector per frame")
    if not np.issubdtype(array.dtype, np.number):
        raise ValueError(f"{name} has dtype {array.dtype}; expected floats (radians)")
    array = array.astype(np.float32)
    bad = np.argwhere(~np.isfinite(array))
    if len(bad):
        frame, joint = bad[0]
        raise ValueError(f"{name} is not finite at frame {frame}, joint {JOINT_NAMES[joint]}")
    return array


def _episode_metadata(metadata: Mapping[str, Any], where: str) -> dict:
    missing = [k for k in REQUIRED_DEMONSTRATION_FIELDS if k not in metadata]
    if missing:
        raise InputError(f"{where}: metadata lacks {missing} (required: {list(REQUIRED_DEMONSTRATION_FIELDS)})")
    reserved = [k for k in RESERVED_EPISODE_FIELDS if k in metadata]
    if reserved:
        raise ValueError(f"{where}: metadata must not set {reserved}; the writer fills them in")
    pose_values = np.asarray(metadata["pose_values"], dtype=float)
    if pose_values.shape != (DOF,) or not np.all(np.isfinite(pose_values)):
        raise ValueError(
            f"{where}: metadata field pose_values must be {DOF} finite floats, got shape {pose_values.shape}"
        )
    ordered = {k: metadata[k] for k in REQUIRED_DEMONSTRATION_FIELDS}
    ordered.update({k: v for k, v in metadata.items() if k not in ordered})
    ordered["pose_values"] = pose_values.tolist()
    try:
        return json.loads(json.dumps(ordered, default=_json_default))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: metadata is not JSON-serialisable ({exc})") from exc


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} {value!r}")


def _checked_frames(
    frames: np.ndarray | Iterable[np.ndarray], n: int, image_size: tuple[int, int], name: str, stats: ImageStats
) -> Iterator[np.ndarray]:
    """Yield ``frames`` after checking each, feeding ``stats``; raise if there are not exactly ``n``."""
    expected = (*image_size, 3)
    if isinstance(frames, np.ndarray) and frames.ndim == 4 and len(frames) != n:
        raise ValueError(f"{name} has {len(frames)} frames but observation.state has {n}")
    count = 0
    for frame in frames:
        frame = np.asarray(frame)
        if count == n:
            raise ValueError(f"{name} has more frames than observation.state ({n})")
        if frame.shape != expected or frame.dtype != np.uint8:
            raise ValueError(f"{name} frame {count} is {frame.dtype} {frame.shape}; expected uint8 {expected}")
        stats.add(frame)
        count += 1
        yield frame
    if count != n:
        raise ValueError(f"{name} has {count} frames but observation.state has {n}")


def _fixed_list(matrix: np.ndarray) -> pa.FixedSizeListArray:
    return pa.FixedSizeListArray.from_arrays(pa.array(matrix.reshape(-1), pa.float32()), matrix.shape[1])
