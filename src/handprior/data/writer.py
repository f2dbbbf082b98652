"""LeRobot v2.1 datasets: the writer behind ``handprior collect``, and a v3.0 copy for tools that want it.

Layout (``docs/datasets.md`` documents every field)::

    meta/info.json              codebase_version "v2.1", fps, totals, path templates, features
    meta/episodes.jsonl         one line per committed episode: episode_index, tasks, length + episode metadata
    meta/tasks.jsonl            task_index, task
    meta/episodes_stats.jsonl   per-episode min/max/mean/std/count of every feature
    meta/modality.json          GR00T: 28-D slices per arm/hand, video keys, annotation
    data/chunk-000/episode_000000.parquet
    videos/chunk-000/observation.images.cam_high/episode_000000.mp4

Crash safety. An episode is *committed* by appending its line to ``meta/episodes.jsonl``; that is the last of
its writes. Before it, the parquet and the videos are written under temporary names and renamed into place, and
the stats line is appended. After it, ``info.json`` is rewritten atomically (so after a ``kill -9`` its totals may
lag ``episodes.jsonl`` by one episode). Opening a :class:`DatasetWriter` on an existing directory repairs
it: a torn last line is cut, files of uncommitted episodes and temporary files are deleted, stats lines of
uncommitted episodes are dropped and ``info.json`` is recomputed. Writing then continues after the last
committed episode.

Parallel collection. Workers call :func:`stage_episode` (validate, encode the videos, compute the stats) into
the dataset's staging directory and hand the small :class:`StagedEpisode` to the one process that owns the
:class:`DatasetWriter`, which commits episodes strictly in ``episode_index`` order, holding back those that
arrive early. The global ``index`` column is only known at commit time and is added then.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from handprior import fileio
from handprior.data import video
from handprior.embodiment import DOF, JOINT_NAMES, group_slice
from handprior.vocabulary import CAMERAS, HIGH_CAMERA

CODEBASE_VERSION = "v2.1"
ROBOT_TYPE = "unitree_g1_dex3"
CHUNKS_SIZE = 1000
"""Episodes per ``chunk-XXX`` directory."""
DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
DEFAULT_TASK = "pick up the apple and place it on the plate"
TASK_INDEX = 0
"""A handprior dataset holds one task."""

CAMERA_SETS: dict[str, tuple[str, ...]] = {
    "high": (HIGH_CAMERA,),
    "high,wrist": CAMERAS,
    "none": (),
}
"""``--cameras`` values: the paper's H (head camera only) and W (head + both wrists); ``none`` writes a
state/action-only dataset without videos (fast to collect, e.g. to derive poses from its first frames)."""

REQUIRED_EPISODE_FIELDS = ("policy", "pose", "pose_values", "apple_location", "success", "hand", "seed")
_RESERVED_EPISODE_FIELDS = ("episode_index", "tasks", "length")

META = "meta"
INFO = "meta/info.json"
EPISODES = "meta/episodes.jsonl"
TASKS = "meta/tasks.jsonl"
EPISODES_STATS = "meta/episodes_stats.jsonl"
MODALITY = "meta/modality.json"
STAGING = ".staging"
"""Per-episode work directories of :func:`stage_episode`; never part of a committed dataset."""


def video_key(camera: str) -> str:
    """LeRobot feature key of a camera: ``cam_high`` → ``observation.images.cam_high``."""
    return f"observation.images.{camera}"


def parse_cameras(spec: str) -> tuple[str, ...]:
    """Camera names for ``--cameras high``, ``--cameras high,wrist`` or ``--cameras none`` (no cameras)."""
    key = ",".join(part.strip() for part in spec.split(","))
    if key not in CAMERA_SETS:
        raise ValueError(f"--cameras {spec!r}: use one of {', '.join(CAMERA_SETS)}")
    return CAMERA_SETS[key]


@dataclass(frozen=True)
class DatasetSpec:
    """What every episode of one dataset shares.

    Attributes:
        fps: frames per second of both the parquet rows and the videos (the control rate for collect).
        cameras: camera names, a value of :data:`CAMERA_SETS`.
        image_size: (height, width) of every camera image in pixels; both even (yuv420p).
        task: the language instruction stored in ``tasks.jsonl``.
        robot_type: ``info.json``'s robot_type.
    """

    fps: float
    cameras: tuple[str, ...]
    image_size: tuple[int, int]
    task: str = DEFAULT_TASK
    robot_type: str = ROBOT_TYPE

    def __post_init__(self) -> None:
        if tuple(self.cameras) not in CAMERA_SETS.values():
            raise ValueError(f"cameras {self.cameras}: use one of {list(CAMERA_SETS.values())}")
        height, width = self.image_size
        if height <= 0 or width <= 0 or height % 2 or width % 2:
            raise ValueError(f"image_size {self.image_size}: height and width must be positive and even")
        video.fps_fraction(self.fps)

    @property
    def video_keys(self) -> tuple[str, ...]:
        return tuple(video_key(c) for c in self.cameras)

    def features(self) -> dict[str, dict]:
        """``info.json`` features: 28-D state/action with joint names, one video per camera, index columns."""
        height, width = self.image_size
        joint_vector = {"dtype": "float32", "shape": [DOF], "names": list(JOINT_NAMES)}
        features: dict[str, dict] = {"observation.state": dict(joint_vector), "action": dict(joint_vector)}
        for key in self.video_keys:
            features[key] = {
                "dtype": "video",
                "shape": [height, width, 3],
                "names": ["height", "width", "channel"],
                "info": {
                    "video.height": height,
                    "video.width": width,
                    "video.codec": video.CODEC,
                    "video.pix_fmt": video.PIX_FMT,
                    "video.is_depth_map": False,
                    "video.fps": _number(self.fps),
                    "video.channels": 3,
                    "has_audio": False,
                },
            }
        features["timestamp"] = {"dtype": "float32", "shape": [1], "names": None}
        for name in ("frame_index", "episode_index", "index", "task_index"):
            features[name] = {"dtype": "int64", "shape": [1], "names": None}
        return features

    def info(self, total_episodes: int, total_frames: int) -> dict:
        """The complete ``meta/info.json`` for a dataset holding these totals."""
        return {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": self.robot_type,
            "total_episodes": total_episodes,
            "total_frames": total_frames,
            "total_tasks": 1,
            "total_videos": total_episodes * len(self.cameras),
            "total_chunks": math.ceil(total_episodes / CHUNKS_SIZE),
            "chunks_size": CHUNKS_SIZE,
            "fps": _number(self.fps),
            "splits": {"train": f"0:{total_episodes}"},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if self.cameras else None,  # LeRobot's value for a dataset without videos
            "features": self.features(),
        }


def modality_json(cameras: Iterable[str]) -> dict:
    """GR00T's ``meta/modality.json``: per-limb slices of the 28-D state/action, video keys, the task annotation."""
    limbs = (("left", "arm"), ("right", "arm"), ("left", "hand"), ("right", "hand"))

    def slices() -> dict:
        return {
            f"{side}_{group}": {"start": group_slice(side, group).start, "end": group_slice(side, group).stop}
            for side, group in limbs
        }

    return {
        "state": slices(),
        "action": slices(),
        "video": {camera: {"original_key": video_key(camera)} for camera in cameras},
        "annotation": {"human.task_description": {"original_key": "task_index"}},
    }


def episode_chunk(episode_index: int) -> int:
    return episode_index // CHUNKS_SIZE


def data_file(root: Path, episode_index: int) -> Path:
    """Path of an episode's parquet file in a v2.1 dataset."""
    return root / DATA_PATH.format(episode_chunk=episode_chunk(episode_index), episode_index=episode_index)


def video_file(root: Path, episode_index: int, key: str) -> Path:
    """Path of an episode's video of feature ``key`` (``observation.images.<camera>``) in a v2.1 dataset."""
    return root / VIDEO_PATH.format(
        episode_chunk=episode_chunk(episode_index), video_key=key, episode_index=episode_index
    )


# --------------------------------------------------------------------------------------------------------------
# Staging: everything expensive about an episode, runnable in a worker process
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StagedEpisode:
    """An episode validated, encoded and waiting in ``<root>/.staging`` to be committed.

    Small and picklable: worker processes return it to the process owning the :class:`DatasetWriter`.

    Attributes:
        episode_index: the index it will be committed under.
        length: number of frames (parquet rows = video frames).
        metadata: the episode fields of ``episodes.jsonl`` beyond episode_index/tasks/length.
        stats: per-feature stats as in ``episodes_stats.jsonl``, except ``index`` (added at commit).
        staging_dir: holds ``frames.parquet`` and one ``<video_key>.mp4`` per camera.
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
        timestamps = (np.arange(n) / spec.fps).astype(np.float32)
        frame_index = np.arange(n, dtype=np.int64)
        episode_column = np.full(n, episode_index, dtype=np.int64)
        task_column = np.full(n, TASK_INDEX, dtype=np.int64)
        stats = {
            "observation.state": _vector_stats(states),
            "action": _vector_stats(actions),
        }
        for camera in spec.cameras:
            key = video_key(camera)
            image_stats = _ImageStats()
            frames = _checked_frames(images[camera], n, spec.image_size, f"{where}: {key}", image_stats)
            video.encode_video(staging_dir / f"{key}.mp4", frames, spec.fps, durable=False)
            stats[key] = image_stats.result()
        stats["timestamp"] = _vector_stats(timestamps[:, None])
        stats["frame_index"] = _vector_stats(frame_index[:, None])
        stats["episode_index"] = _vector_stats(episode_column[:, None])
        stats["task_index"] = _vector_stats(task_column[:, None])
        table = pa.table(
            {
                "observation.state": _fixed_list(states),
                "action": _fixed_list(actions),
                "timestamp": pa.array(timestamps, pa.float32()),
                "frame_index": pa.array(frame_index),
                "episode_index": pa.array(episode_column),
                "task_index": pa.array(task_column),
            }
        )
        pq.write_table(table, staging_dir / "frames.parquet")
    except BaseException:
        shutil.rmtree(staging_dir, ignore_errors=True)
        raise
    return StagedEpisode(episode_index, n, metadata, stats, staging_dir)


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
    missing = [k for k in REQUIRED_EPISODE_FIELDS if k not in metadata]
    if missing:
        raise ValueError(f"{where}: metadata lacks {missing} (required: {list(REQUIRED_EPISODE_FIELDS)})")
    reserved = [k for k in _RESERVED_EPISODE_FIELDS if k in metadata]
    if reserved:
        raise ValueError(f"{where}: metadata must not set {reserved}; the writer fills them in")
    pose_values = np.asarray(metadata["pose_values"], dtype=float)
    if pose_values.shape != (DOF,) or not np.all(np.isfinite(pose_values)):
        raise ValueError(
            f"{where}: metadata field pose_values must be {DOF} finite floats, got shape {pose_values.shape}"
        )
    ordered = {k: metadata[k] for k in REQUIRED_EPISODE_FIELDS}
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


class _ImageStats:
    """Per-channel min/max/mean/std of pixel values scaled to [0, 1], accumulated frame by frame."""

    def __init__(self) -> None:
        self.count = 0
        self.pixels = 0
        self.sum = np.zeros(3)
        self.sum_sq = np.zeros(3)
        self.min = np.full(3, np.inf)
        self.max = np.full(3, -np.inf)

    def add(self, frame: np.ndarray) -> None:
        channels = frame.reshape(-1, 3).astype(np.float64) / 255.0
        self.count += 1
        self.pixels += len(channels)
        self.sum += channels.sum(axis=0)
        self.sum_sq += (channels**2).sum(axis=0)
        self.min = np.minimum(self.min, channels.min(axis=0))
        self.max = np.maximum(self.max, channels.max(axis=0))

    def result(self) -> dict:
        mean = self.sum / self.pixels
        std = np.sqrt(np.maximum(self.sum_sq / self.pixels - mean**2, 0.0))

        def shaped(v: np.ndarray) -> list:  # LeRobot keeps image stats as (3, 1, 1)
            return v.reshape(3, 1, 1).tolist()

        return {"min": shaped(self.min), "max": shaped(self.max), "mean": shaped(mean), "std": shaped(std),
                "count": [self.count]}


def _checked_frames(
    frames: np.ndarray | Iterable[np.ndarray], n: int, image_size: tuple[int, int], name: str, stats: _ImageStats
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


def _vector_stats(values: np.ndarray) -> dict:
    values = np.asarray(values, dtype=np.float64)
    return {
        "min": values.min(axis=0).tolist(),
        "max": values.max(axis=0).tolist(),
        "mean": values.mean(axis=0).tolist(),
        "std": values.std(axis=0).tolist(),
        "count": [len(values)],
    }


def _fixed_list(matrix: np.ndarray) -> pa.FixedSizeListArray:
    return pa.FixedSizeListArray.from_arrays(pa.array(matrix.reshape(-1), pa.float32()), matrix.shape[1])


# --------------------------------------------------------------------------------------------------------------
# The writer: commit in order, recover on open
# --------------------------------------------------------------------------------------------------------------


class DatasetWriter:
    """Owns one v2.1 dataset directory: creates or repairs it, then commits episodes in index order.

    ``DatasetWriter(root, fps=20.0, cameras="high,wrist", image_size=(128, 128))`` creates ``root`` or, if it
    holds a dataset, checks that it has the same fps, cameras, image size and task, repairs it (see the module
    docstring) and continues after its last committed episode. One process at a time: the directory is locked
    (a :class:`~handprior.fileio.DirectoryLock`) for the writer's lifetime.

    Single process: :meth:`add_episode`. Several worker processes: open the writer first, let the workers call
    :func:`stage_episode` with ``writer.root`` and ``writer.spec``, and pass each :class:`StagedEpisode` to
    :meth:`commit` here, in any order. Use it as a context manager, or call :meth:`close`.

    Args:
        root: dataset directory (created if missing).
        fps: frames per second (the control rate for collect).
        cameras: ``"high"``, ``"high,wrist"``, ``"none"`` or a value of :data:`CAMERA_SETS`.
        image_size: (height, width) in pixels of every camera.
        task: the language instruction of every episode.
    """

    def __init__(
        self,
        root: str | Path,
        fps: float,
        cameras: str | tuple[str, ...] = "high,wrist",
        image_size: tuple[int, int] = (128, 128),
        task: str = DEFAULT_TASK,
    ) -> None:
        self.root = Path(root)
        cameras = parse_cameras(cameras) if isinstance(cameras, str) else tuple(cameras)
        self.spec = DatasetSpec(float(fps), cameras, (int(image_size[0]), int(image_size[1])), task)
        self._episodes: list[dict] = []
        self._pending: dict[int, StagedEpisode] = {}
        self._total_frames = 0
        self._directory_lock = fileio.DirectoryLock(self.root)
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock()
        try:
            if (self.root / INFO).exists():
                self._check_existing_spec()
                self._recover()
            else:
                self._create()
        except BaseException:
            self._unlock()
            raise

    # -- public ------------------------------------------------------------------------------------------------

    @property
    def num_episodes(self) -> int:
        """Committed episodes; they are exactly the indices ``0 .. num_episodes - 1``."""
        return len(self._episodes)

    @property
    def num_frames(self) -> int:
        """Frames of all committed episodes."""
        return self._total_frames

    @property
    def episodes(self) -> list[dict]:
        """The ``episodes.jsonl`` rows of the committed episodes, in index order (copies)."""
        return [dict(e) for e in self._episodes]

    @property
    def pending_indices(self) -> list[int]:
        """Staged episodes waiting for a lower index to arrive before they can be committed."""
        return sorted(self._pending)

    def add_episode(
        self,
        states: np.ndarray,
        actions: np.ndarray,
        images: Mapping[str, np.ndarray | Iterable[np.ndarray]],
        metadata: Mapping[str, Any],
        episode_index: int | None = None,
    ) -> int:
        """Stage and commit one episode (arguments as :func:`stage_episode`); returns its episode_index.

        ``episode_index`` defaults to the next free index. An index above the next one is held back until
        every index below it has been added.
        """
        self._check_open()
        if episode_index is None:
            episode_index = max([self.num_episodes, *(i + 1 for i in self._pending)])
        self._check_index_free(int(episode_index))
        staged = stage_episode(self.root, self.spec, episode_index, states, actions, images, metadata)
        self.commit(staged)
        return staged.episode_index

    def commit(self, staged: StagedEpisode) -> list[int]:
        """Accept a staged episode; commit every episode that is now next in order. Returns those indices."""
        self._check_open()
        self._check_index_free(staged.episode_index)
        if staged.staging_dir.resolve().parent != (self.root / STAGING).resolve():
            raise ValueError(f"{staged.staging_dir} was not staged for {self.root}")
        self._pending[staged.episode_index] = staged
        committed = []
        while self.num_episodes in self._pending:
            try:
                self._commit_now(self._pending.pop(self.num_episodes))
            except BaseException:  # e.g. disk full: stop here; reopening repairs the directory
                self._pending.clear()
                self._unlock()
                raise
            committed.append(self.num_episodes - 1)
        return committed

    def close(self) -> None:
        """Release the directory. Raises if staged episodes are still waiting for missing lower indices
        (they are discarded: a rerun produces them again)."""
        if not self._directory_lock.held:
            return
        pending = self.pending_indices
        for staged in self._pending.values():
            shutil.rmtree(staged.staging_dir, ignore_errors=True)
        self._pending.clear()
        self._unlock()
        if pending:
            raise RuntimeError(
                f"{self.root}: episodes {pending} were staged but not committed: episode {self.num_episodes} "
                "never arrived"
            )

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:  # leave the directory as a crash would; the next writer repairs it
            self._pending.clear()
            self._unlock()

    # -- committing ----------------------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if not self._directory_lock.held:
            raise RuntimeError(f"{self.root}: the writer is closed (reopen it to continue)")

    def _check_index_free(self, episode_index: int) -> None:
        if episode_index < self.num_episodes:
            raise ValueError(f"{self.root}: episode {episode_index} is already committed")
        if episode_index in self._pending:
            raise ValueError(f"{self.root}: episode {episode_index} is already staged")

    def _commit_now(self, staged: StagedEpisode) -> None:
        k, n = staged.episode_index, staged.length
        first_index = self._total_frames
        table = pq.read_table(staged.staging_dir / "frames.parquet")
        if table.num_rows != n:
            raise ValueError(f"{staged.staging_dir}/frames.parquet has {table.num_rows} rows, expected {n}")
        global_index = np.arange(first_index, first_index + n, dtype=np.int64)
        table = table.add_column(table.schema.get_field_index("episode_index") + 1, "index", pa.array(global_index))
        fileio.atomic_write(data_file(self.root, k), lambda f: pq.write_table(table, f))
        for key in self.spec.video_keys:
            target = video_file(self.root, k, key)
            target.parent.mkdir(parents=True, exist_ok=True)
            fileio.move_into_place(staged.staging_dir / f"{key}.mp4", target)
        stats = dict(staged.stats)
        stats["index"] = _vector_stats(global_index[:, None])
        fileio.append_line(self.root / EPISODES_STATS, json.dumps({"episode_index": k, "stats": stats}))
        row = {"episode_index": k, "tasks": [self.spec.task], "length": n, **staged.metadata}
        fileio.append_line(self.root / EPISODES, json.dumps(row))  # the commit point
        self._episodes.append(row)
        self._total_frames += n
        self._write_info()
        shutil.rmtree(staged.staging_dir, ignore_errors=True)

    def _write_info(self) -> None:
        fileio.write_json(self.root / INFO, self.spec.info(self.num_episodes, self._total_frames), indent=4)

    # -- creating, checking and repairing ---------------------------------------------------------------------------

    def _create(self) -> None:
        expected = ("meta", "data", "videos", STAGING, fileio.LOCK_FILE)
        unexpected = sorted(p.name for p in self.root.iterdir() if p.name not in expected)
        if unexpected:
            raise ValueError(
                f"{self.root} is neither empty nor a dataset (it holds {unexpected[:5]}); choose a new directory"
            )
        if (self.root / EPISODES).exists():
            raise ValueError(
                f"{self.root}: {EPISODES} exists but {INFO} does not; not a dataset this writer can continue"
            )
        (self.root / META).mkdir(parents=True, exist_ok=True)
        fileio.write_text(self.root / TASKS, json.dumps({"task_index": TASK_INDEX, "task": self.spec.task}) + "\n")
        fileio.write_json(self.root / MODALITY, modality_json(self.spec.cameras), indent=4)
        for name in (EPISODES, EPISODES_STATS):
            fileio.write_text(self.root / name, "")
        self._remove_uncommitted_files()
        self._write_info()  # last: info.json marks an initialised dataset

    def _check_existing_spec(self) -> None:
        info_path = self.root / INFO
        try:
            info = json.loads(info_path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{info_path} is not valid JSON ({exc})") from exc
        expected = self.spec.info(0, 0)
        for key in ("codebase_version", "robot_type", "fps"):
            if info.get(key) != expected[key]:
                raise ValueError(
                    f"{info_path}: field {key!r} is {info.get(key)!r}; the writer was asked for {expected[key]!r}"
                )
        if info.get("features") != expected["features"]:
            raise ValueError(
                f"{info_path}: field 'features' describes {_describe_features(info.get('features') or {})}; "
                f"the writer was asked for {_describe_features(expected['features'])}"
            )
        tasks = [row.get("task") for row in _read_jsonl(self.root / TASKS)[0]]
        if tasks != [self.spec.task]:
            raise ValueError(
                f"{self.root / TASKS} holds the tasks {tasks}; the writer was asked for [{self.spec.task!r}]"
            )

    def _recover(self) -> None:
        episodes_path = self.root / EPISODES
        rows, torn = _read_jsonl(episodes_path)
        if torn:
            _truncate_to_last_line(episodes_path)
        indices = [r.get("episode_index") for r in rows]
        if indices != list(range(len(rows))):
            raise ValueError(
                f"{episodes_path}: episode_index values must be 0, 1, 2, … in order to continue writing; got "
                f"{indices[:10]}{' …' if len(indices) > 10 else ''}"
            )
        self._episodes = rows
        self._total_frames = sum(int(r["length"]) for r in rows)
        committed = set(indices)

        stats_path = self.root / EPISODES_STATS
        stats_rows, stats_torn = _read_jsonl(stats_path) if stats_path.exists() else ([], False)
        kept = [r for r in stats_rows if r.get("episode_index") in committed]
        if stats_torn or len(kept) != len(stats_rows) or not stats_path.exists():
            fileio.write_text(stats_path, "".join(json.dumps(r) + "\n" for r in kept))

        self._remove_uncommitted_files(committed)
        for k in indices:
            for path in [data_file(self.root, k), *(video_file(self.root, k, key) for key in self.spec.video_keys)]:
                if not path.is_file():
                    raise ValueError(f"{self.root}: committed episode {k} lacks {path.relative_to(self.root)}")
        self._write_info()

    def _remove_uncommitted_files(self, committed: set[int] = frozenset()) -> None:
        """Delete the staging area, temporary files, and episode files whose episode is not committed."""
        shutil.rmtree(self.root / STAGING, ignore_errors=True)
        for pattern in ("data/*/*", "videos/*/*/*", "meta/*"):
            for path in self.root.glob(pattern):
                if not path.is_file():
                    continue
                episode = _episode_of(path)
                if path.name.endswith(fileio.PARTIAL_SUFFIX) or (episode is not None and episode not in committed):
                    path.unlink()

    # -- locking ---------------------------------------------------------------------------------------------------

    def _lock(self) -> None:
        try:
            self._directory_lock.acquire()
        except fileio.LockHeldError as exc:
            raise ValueError(f"{self.root}: another process is writing this dataset ({exc})") from None

    def _unlock(self) -> None:
        self._directory_lock.release()


def _episode_of(path: Path) -> int | None:
    """Episode index of ``episode_000012.parquet`` / ``episode_000012.mp4``; None for other names."""
    stem = path.name.split(".")[0]
    if stem.startswith("episode_") and stem[len("episode_"):].isdigit():
        return int(stem[len("episode_"):])
    return None


def _describe_features(features: Mapping[str, dict]) -> str:
    cameras = [k for k, f in features.items() if f.get("dtype") == "video"]
    shapes = sorted({tuple(features[k].get("shape", ())) for k in cameras})
    state = features.get("observation.state", {})
    return (
        f"cameras {cameras} of shape {shapes or 'none'}, "
        f"observation.state {state.get('shape')} {'with' if state.get('names') else 'without'} names"
    )


# --------------------------------------------------------------------------------------------------------------
# Small atomic file helpers
# --------------------------------------------------------------------------------------------------------------


def _number(value: float) -> int | float:
    """20.0 → 20 (as LeRobot writes fps), 29.97 stays a float."""
    return int(value) if float(value).is_integer() else float(value)


def _read_jsonl(path: Path) -> tuple[list[dict], bool]:
    """Rows of a JSON-lines file and whether it ends in a torn line (bytes after the last newline: a crash
    during the append). Every line is appended with its newline in one write, so a complete line that is not
    JSON is corruption, not a crash, and raises ValueError naming the file and line."""
    if not path.is_file():
        raise ValueError(f"{path} does not exist")
    lines = path.read_bytes().split(b"\n")
    torn = lines[-1] != b""
    rows = []
    for number, line in enumerate(lines[:-1], start=1):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise ValueError(f"{path}: line {number} is not valid JSON") from None
    return rows, torn


def _truncate_to_last_line(path: Path) -> None:
    """Cut the bytes after the last newline (a torn final line) off ``path``."""
    data = path.read_bytes()
    with open(path, "rb+") as f:
        f.truncate(data.rfind(b"\n") + 1)
        os.fsync(f.fileno())


# --------------------------------------------------------------------------------------------------------------
# LeRobot v3.0 copy
# --------------------------------------------------------------------------------------------------------------

V30_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
V30_VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
V30_EPISODES = "meta/episodes/chunk-000/file-000.parquet"


def write_v30_copy(src: str | Path, dst: str | Path) -> Path:
    """Write the v2.1 dataset ``src`` as a LeRobot v3.0 dataset at ``dst`` (which must not exist yet, or be empty).

    Every episode goes into one data file and, per camera, one video file (chunk 0, file 0); an episode's
    rows are ``[dataset_from_index, dataset_to_index)`` of the data file and its frames are
    ``[from_timestamp, to_timestamp)`` seconds of the video file. Videos written by :func:`video.encode_video`
    are joined without re-encoding, so decoded frames are identical to the v2.1 ones. ``meta/episodes`` carries
    LeRobot's columns, the flattened per-episode stats and every other ``episodes.jsonl`` field (the handprior
    episode metadata). ``dst`` appears complete or not at all (built beside it, then renamed).

    Raises:
        ValueError: ``src`` is not a v2.x dataset, or an episode's files disagree with ``episodes.jsonl``
            (the message names the file).
    """
    src, dst = Path(src), Path(dst)
    if dst.exists() and any(dst.iterdir()):
        raise ValueError(f"{dst} exists and is not empty")
    info_path = src / INFO
    if not info_path.is_file():
        raise ValueError(f"{src}: no {INFO}; not a LeRobot dataset")
    info = json.loads(info_path.read_text())
    if not str(info.get("codebase_version", "")).startswith("v2."):
        raise ValueError(f"{info_path}: codebase_version is {info.get('codebase_version')!r}; expected v2.x")
    episodes, torn = _read_jsonl(src / EPISODES)
    if torn:
        raise ValueError(f"{src / EPISODES} ends in a torn line; open it with DatasetWriter to repair it first")
    if not episodes:
        raise ValueError(f"{src / EPISODES}: the dataset has no episodes")
    episodes.sort(key=lambda e: e["episode_index"])
    stats_path = src / EPISODES_STATS
    stats_by_episode = (
        {row["episode_index"]: row["stats"] for row in _read_jsonl(stats_path)[0]} if stats_path.is_file() else {}
    )
    tasks = sorted(_read_jsonl(src / TASKS)[0], key=lambda t: t["task_index"])
    fps = float(info["fps"])
    video_keys = [k for k, f in info["features"].items() if f.get("dtype") == "video"]

    work = dst.with_name(dst.name + fileio.PARTIAL_SUFFIX)
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    try:
        rows = _v30_data(src, info, episodes, work)
        for key in video_keys:
            _v30_video(src, info, episodes, key, fps, work, rows)
        _v30_episodes(episodes, stats_by_episode, rows, work)
        _v30_meta(info, tasks, episodes, stats_by_episode, video_keys, src, work)
        if dst.exists():
            dst.rmdir()
        os.replace(work, dst)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return dst


def _v2_path(src: Path, info: dict, template_key: str, episode_index: int, **extra) -> Path:
    chunk = episode_index // int(info.get("chunks_size", CHUNKS_SIZE))
    return src / info[template_key].format(episode_chunk=chunk, episode_index=episode_index, **extra)


def _v30_data(src: Path, info: dict, episodes: list[dict], work: Path) -> list[dict]:
    tables, rows, start = [], [], 0
    for episode in episodes:
        k, n = episode["episode_index"], int(episode["length"])
        path = _v2_path(src, info, "data_path", k)
        if not path.is_file():
            raise ValueError(f"{src}: episode {k} lacks {path.relative_to(src)}")
        try:
            table = pq.read_table(path)
        except (pa.ArrowInvalid, OSError) as exc:
            raise ValueError(f"{path}: cannot read parquet ({exc})") from exc
        if table.num_rows != n:
            raise ValueError(f"{path} has {table.num_rows} rows but {EPISODES} says length {n}")
        tables.append(table)
        rows.append({
            "episode_index": k,
            "data/chunk_index": 0,
            "data/file_index": 0,
            "dataset_from_index": start,
            "dataset_to_index": start + n,
        })
        start += n
    out = work / V30_DATA_PATH.format(chunk_index=0, file_index=0)
    out.parent.mkdir(parents=True)
    try:
        data = pa.concat_tables(tables)
    except pa.ArrowInvalid as exc:
        raise ValueError(f"{src}: episode parquet files have different columns ({exc})") from exc
    pq.write_table(data, out)
    return rows


def _v30_video(src: Path, info: dict, episodes: list[dict], key: str, fps: float, work: Path, rows: list[dict]) -> None:
    paths, lengths = [], []
    for episode in episodes:
        k, n = episode["episode_index"], int(episode["length"])
        path = _v2_path(src, info, "video_path", k, video_key=key)
        if not path.is_file():
            raise ValueError(f"{src}: episode {k} lacks {path.relative_to(src)}")
        frames = video.count_frames(path)
        if frames != n:
            raise ValueError(f"{path} has {frames} frames but {EPISODES} says length {n}")
        paths.append(path)
        lengths.append(n)
    out = work / V30_VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0)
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
    out = work / V30_EPISODES
    out.parent.mkdir(parents=True)
    pq.write_table(pa.table({name: pa.array(values) for name, values in columns.items()}), out)


def _v30_meta(
    info: dict, tasks: list[dict], episodes: list[dict], stats_by_episode: dict, video_keys: list[str], src: Path,
    work: Path,
) -> None:
    info = json.loads(json.dumps(info))
    info["codebase_version"] = "v3.0"
    info.pop("total_chunks", None)
    info.pop("total_videos", None)
    info["data_files_size_in_mb"] = 100
    info["video_files_size_in_mb"] = 500
    info["data_path"] = V30_DATA_PATH
    info["video_path"] = V30_VIDEO_PATH if video_keys else None
    for key, feature in info["features"].items():
        if feature.get("dtype") == "video":
            feature.setdefault("info", {})["video.codec"] = video.probe_codec(
                work / V30_VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0)
            )
        else:
            feature["fps"] = info["fps"]
    fileio.write_json(work / INFO, info, indent=4)
    if stats_by_episode:
        per_episode = [stats_by_episode[e["episode_index"]] for e in episodes]
        fileio.write_json(work / "meta/stats.json", aggregate_stats(per_episode), indent=4)
    _write_tasks_parquet(tasks, work / "meta/tasks.parquet")
    if (src / MODALITY).is_file():
        shutil.copyfile(src / MODALITY, work / MODALITY)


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
    pq.write_table(table, path)


def aggregate_stats(per_episode: list[dict]) -> dict:
    """Dataset stats from per-episode stats (``episodes_stats.jsonl`` rows' ``stats``): min of mins, max of
    maxes, count-weighted mean, and the std of the pooled data (parallel-variance formula)."""
    features = dict.fromkeys(k for stats in per_episode for k in stats)
    out = {}
    for feature in features:
        items = [s[feature] for s in per_episode if feature in s]
        counts = np.array([float(np.ravel(s["count"])[0]) for s in items])
        means = np.array([s["mean"] for s in items], dtype=float)
        variances = np.array([s["std"] for s in items], dtype=float) ** 2
        weights = counts.reshape(-1, *([1] * (means.ndim - 1)))
        total = counts.sum()
        mean = (means * weights).sum(axis=0) / total
        variance = ((variances + (means - mean) ** 2) * weights).sum(axis=0) / total
        out[feature] = {
            "min": np.min([s["min"] for s in items], axis=0).tolist(),
            "max": np.max([s["max"] for s in items], axis=0).tolist(),
            "mean": mean.tolist(),
            "std": np.sqrt(variance).tolist(),
            "count": [int(total)],
        }
    return out
