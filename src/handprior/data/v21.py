"""The LeRobot v2.1 format as handprior writes it: path templates, ``info.json``, ``modality.json``, file names.

Layout (``docs/datasets.md`` documents every field)::

    meta/info.json              codebase_version "v2.1", fps, totals, path templates, features
    meta/episodes.jsonl         one line per committed episode: episode_index, tasks, length + episode metadata
    meta/tasks.jsonl            task_index, task
    meta/episodes_stats.jsonl   per-episode min/max/mean/std/count and quantiles q01…q99 of every feature
    meta/stats.json             the same stats over the whole dataset (GR00T N1.5 reads it)
    meta/modality.json          GR00T: 28-D slices per arm/hand, video keys, annotation
    data/chunk-000/episode_000000.parquet
    videos/chunk-000/observation.images.cam_high/episode_000000.mp4

The writer (:mod:`handprior.data.writer`), the staging of episodes (:mod:`handprior.data.staging`), the v3.0
converter (:mod:`handprior.data.v30`), the reader (:mod:`handprior.data.lerobot`) and the check
(:mod:`handprior.data.check`) take every name and template from here.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from handprior.errors import InputError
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

HIGH_CAMERAS = "high"
ALL_CAMERAS = "high,wrist"
CAMERA_SETS: dict[str, tuple[str, ...]] = {
    HIGH_CAMERAS: (HIGH_CAMERA,),
    ALL_CAMERAS: CAMERAS,
    "none": (),
}
"""``--cameras`` values: the paper's H (head camera only) and W (head + both wrists); ``none`` writes a
state/action-only dataset without videos (fast to collect, e.g. to derive poses from its first frames)."""

REQUIRED_DEMONSTRATION_FIELDS = ("policy", "pose", "pose_values", "apple_location", "success", "hand", "seed")
"""Fields every dataset episode (a demonstration's line of ``meta/episodes.jsonl``) carries, first and in this
order; the rollout store's episode record is another thing (:mod:`handprior.evaluation.episode_record`)."""
RESERVED_EPISODE_FIELDS = ("episode_index", "tasks", "length")

META = "meta"
INFO = "meta/info.json"
EPISODES = "meta/episodes.jsonl"
TASKS = "meta/tasks.jsonl"
EPISODES_STATS = "meta/episodes_stats.jsonl"
MODALITY = "meta/modality.json"
STATS = "meta/stats.json"
"""Dataset-wide stats of every feature (min/max/mean/std/count and the quantiles of :data:`~handprior.data.stats.QUANTILES`):
GR00T N1.5 reads the v2.1 file (counts per dimension, :func:`~handprior.data.stats.v21_dataset_stats`), lerobot 0.4 the
v3.0 copy's; lerobot 0.3 (v2.1) aggregates ``episodes_stats.jsonl`` instead."""
GROOT_HEAD_VIDEO = "rs_view"
"""modality.json's second name for the head camera: Isaac-GR00T N1.5's own ``unitree_g1`` data config loads
``video.rs_view`` (the G1's RealSense head camera), so the alias lets that config load a handprior dataset unchanged."""
STAGING = ".staging"
"""Per-episode work directories of :func:`stage_episode`; never part of a committed dataset."""

STATE = "observation.state"
ACTION = "action"
"""LeRobot's feature keys of the 28-D joint state and commanded targets (the readers import them from here)."""
VIDEO_KEY_PREFIX = "observation.images."


def video_key(camera: str) -> str:
    """LeRobot feature key of a camera: ``cam_high`` → ``observation.images.cam_high``."""
    return f"{VIDEO_KEY_PREFIX}{camera}"


def parse_cameras(spec: str) -> tuple[str, ...]:
    """Camera names for ``--cameras high``, ``--cameras high,wrist`` or ``--cameras none`` (no cameras)."""
    key = ",".join(part.strip() for part in spec.split(","))
    if key not in CAMERA_SETS:
        raise InputError(f"--cameras {spec!r}: use one of {', '.join(CAMERA_SETS)}")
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
            raise InputError(f"cameras {self.cameras}: use one of {list(CAMERA_SETS.values())}")
        height, width = self.image_size
        if height <= 0 or width <= 0 or height % 2 or width % 2:
            raise InputError(f"image_size {self.image_size}: height and width must be positive and even")
        video.fps_fraction(self.fps)

    @property
    def video_keys(self) -> tuple[str, ...]:
        return tuple(video_key(c) for c in self.cameras)

    def features(self) -> dict[str, dict]:
        """``info.json`` features: 28-D state/action with joint names, one video per camera, index columns."""
        height, width = self.image_size
        joint_vector = {"dtype": "float32", "shape": [DOF], "names": list(JOINT_NAMES)}
        features: dict[str, dict] = {STATE: dict(joint_vector), ACTION: dict(joint_vector)}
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
                    "video.fps": json_number(self.fps),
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
            "fps": json_number(self.fps),
            "splits": {"train": f"0:{total_episodes}"},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if self.cameras else None,  # LeRobot's value for a dataset without videos
            "features": self.features(),
        }


def modality_json(cameras: Iterable[str]) -> dict:
    """GR00T's ``meta/modality.json``: per-limb slices of the 28-D state/action, video keys (the head camera also
    as :data:`GROOT_HEAD_VIDEO`), the task annotation."""
    limbs = (("left", "arm"), ("right", "arm"), ("left", "hand"), ("right", "hand"))

    def slices() -> dict:
        return {
            f"{side}_{group}": {"start": group_slice(side, group).start, "end": group_slice(side, group).stop}
            for side, group in limbs
        }

    return {
        "state": slices(),
        "action": slices(),
        "video": {
            **{camera: {"original_key": video_key(camera)} for camera in cameras},
            **({GROOT_HEAD_VIDEO: {"original_key": video_key(HIGH_CAMERA)}} if HIGH_CAMERA in cameras else {}),
        },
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



def json_number(value: float) -> int | float:
    """20.0 → 20 (as LeRobot writes fps), 29.97 stays a float."""
    return int(value) if float(value).is_integer() else float(value)


def read_jsonl(path: Path) -> tuple[list[dict], bool]:
    """Rows of a JSON-lines file and whether it ends in a torn line (bytes after the last newline: a crash
    during the append). Every line is appended with its newline in one write, so a complete line that is not
    JSON is corruption, not a crash, and raises ValueError naming the file and line."""
    if not path.is_file():
        raise InputError(f"{path} does not exist")
    lines = path.read_bytes().split(b"\n")
    torn = lines[-1] != b""
    rows = []
    for number, line in enumerate(lines[:-1], start=1):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise InputError(f"{path}: line {number} is not valid JSON") from None
    return rows, torn
