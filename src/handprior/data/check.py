"""``handprior dataset check``: does a dataset hold what the real loaders need to load it unchanged?

Each rule names the loader and version it serves (:data:`LEROBOT_V21`, :data:`LEROBOT_V30`, :data:`GROOT`,
:data:`GROOT_G1`). A v2.1 dataset is checked for lerobot 0.3 and Isaac-GR00T N1.5's ``LeRobotSingleDataset``
(tag ``n1.5-release``) with its own ``unitree_g1`` data config; a v3.0 dataset for lerobot 0.4 only, since GR00T
N1.5 reads no v3.0 (it opens ``meta/episodes.jsonl``, which v3.0 does not have).

v2.1 and v3.0:

* ``meta/info.json``: ``codebase_version``, ``fps``, ``features`` (dtype, shape), the standard ``data_path``,
  ``video_path`` when there are videos, ``chunks_size``, totals that match the episodes;
* every episode's parquet rows (the reader's checks: columns, 28-D finite vectors, frame_index 0 … n−1, row count
  = length) and every camera's video present and decodable into ``length`` frames (v3.0: the episode's
  [from, to) cut of the shared file).

v2.1 only (GR00T N1.5 reads these as follows):

* ``meta/stats.json`` exists and every entry, cameras included, has min/max/mean/std/q01/q99 (GR00T validates
  every entry and, if one fails, recomputes the stats and *writes* the file into the dataset);
* every stat of ``observation.state`` and ``action`` (``count`` too) has one value per dimension: GR00T slices
  each of them by the modality slices;
* ``meta/episodes.jsonl``, ``meta/tasks.jsonl`` (and, for lerobot 0.3, ``episodes_stats.jsonl``): every line is
  JSON, none blank (GR00T ``json.loads`` each line; lerobot 0.3's ``jsonlines`` refuses a blank one too);
* video features: ``names`` hold ``height`` and ``width``; ``info.video.fps`` and ``info.video.channels`` are
  positive (GR00T reads the fps and channels there, unless ``names`` hold ``channel`` and ``video_info`` exists);
* ``meta/modality.json``: state/action slices inside their vectors, video entries naming video features, and
  the keys of GR00T's unchanged ``unitree_g1`` config (``video.rs_view``, ``state``/``action.left_arm`` …,
  ``annotation.human.task_description``);
* ``meta/episodes_stats.jsonl`` (lerobot 0.3 aggregates it): one line per episode with every feature's stats.

A ``groot_mixture.json`` (:func:`handprior.data.mixture.export_groot_mixture`) is checked as GR00T N1.5's
``LeRobotMixtureDataset`` takes it (:func:`check_groot_mixture`): one weight exactly 1.0 (its primary dataset),
none negative, and every dataset passing the checks above.

v3.0 only: ``meta/episodes/*.parquet`` with the per-episode ``stats/<feature>/<stat>`` columns including the
quantiles (lerobot 0.4 cannot append to a dataset whose episodes files lack them), ``meta/tasks.parquet``,
``meta/stats.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from handprior.data import v21, v30
from handprior.data.lerobot import DatasetError, open_dataset
from handprior.data.mixture import GROOT_MIXTURE_SCHEMA
from handprior.data.stats import QUANTILE_KEYS, STAT_KEYS

LEROBOT_V21 = "lerobot 0.3"
LEROBOT_V30 = "lerobot 0.4"
GROOT = "Isaac-GR00T N1.5 LeRobotSingleDataset"
GROOT_G1 = "Isaac-GR00T N1.5 unitree_g1 data config"
GROOT_MIXTURE = "Isaac-GR00T N1.5 LeRobotMixtureDataset"
GROOT_READS_NO_V30 = "Isaac-GR00T N1.5 reads no v3.0: give it the v2.1 dataset"
GROOT_STATS = ("min", "max", "mean", "std", "q01", "q99")
"""What GR00T N1.5 validates in every ``stats.json`` entry."""
GROOT_G1_KEYS = {
    "video": (v21.GROOT_HEAD_VIDEO,),
    "state": ("left_arm", "right_arm", "left_hand", "right_hand"),
    "action": ("left_arm", "right_arm", "left_hand", "right_hand"),
    "annotation": ("human.task_description",),
}
"""The modality.json keys GR00T N1.5's ``unitree_g1`` data config loads (its ``video.rs_view``, ``state.left_arm`` …)."""


@dataclass(frozen=True)
class Problem:
    """One thing a loader would refuse or rewrite: the file, what is wrong, and which loader needs it."""

    path: str
    message: str
    needed_by: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message} (needed by {self.needed_by})"


def loaders(root: str | Path) -> str:
    """The loaders :func:`check_dataset` checks the dataset at ``root`` for (v3.0: lerobot 0.4 only)."""
    return LEROBOT_V30 if _is_v3(_read_info(Path(root)) or {}) else f"{LEROBOT_V21} and {GROOT} (unitree_g1 config)"


def check_dataset(root: str | Path) -> list[Problem]:
    """Every problem found in the dataset at ``root`` (empty: the loaders of :func:`loaders` load it as it is)."""
    root = Path(root)
    info_path = root / v21.INFO
    info = _read_info(root)
    if info is None:
        return [Problem(str(info_path), "unreadable or not a JSON object", f"{LEROBOT_V21}, {LEROBOT_V30}, {GROOT}")]
    is_v3 = _is_v3(info)
    every = LEROBOT_V30 if is_v3 else f"{LEROBOT_V21}, {GROOT}"
    problems = _check_info(root, info, is_v3, every)
    if not is_v3:
        problems += _check_jsonl(root)
    try:
        dataset = open_dataset(root)
        dataset.read_frames()
        for episode in dataset.episodes:
            for key in dataset.video_keys:
                dataset.video_frames(episode["episode_index"], key)  # present, decodable, `length` frames
    except (DatasetError, ValueError, OSError) as exc:
        problems.append(Problem(str(root), str(exc), every))
        return problems
    episodes = dataset.episodes
    if info.get("total_episodes") != len(episodes) or info.get("total_frames") != sum(e["length"] for e in episodes):
        problems.append(Problem(str(info_path), f"totals {info.get('total_episodes')} episodes / "
                                f"{info.get('total_frames')} frames do not match the episodes", every))
    if is_v3:
        problems += _check_v3_stats(root, info)
    else:
        problems += _check_stats_json(root, info)
        problems += _check_v2_episode_stats(root, info, len(episodes))
        problems += _check_modality(root, info)
    return problems


def check_groot_mixture(path: str | Path) -> list[Problem]:
    """Every problem GR00T N1.5's ``LeRobotMixtureDataset`` would have with the mixture file at ``path``: it needs
    a primary dataset, one whose weight is exactly 1.0 (it normalises the weights itself), and each dataset must
    load (:func:`check_dataset`)."""
    path = Path(path)
    try:
        mixture = json.loads(path.read_text())
        datasets = mixture["datasets"]
        weights = [float(d["weight"]) for d in datasets]
        roots = [Path(d["path"]) for d in datasets]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return [Problem(str(path), f"not a mixture file with datasets[].weight and .path ({exc!r})", GROOT_MIXTURE)]
    if mixture.get("schema") != GROOT_MIXTURE_SCHEMA:
        return [Problem(str(path), f"schema {mixture.get('schema')!r}, not {GROOT_MIXTURE_SCHEMA!r}", GROOT_MIXTURE)]
    problems = []
    if 1.0 not in weights:
        problems.append(Problem(str(path), f"weights {weights}: none is exactly 1.0, so GR00T finds no primary "
                                "dataset (write the mixture with export_groot_mixture)", GROOT_MIXTURE))
    if any(w < 0 for w in weights):
        problems.append(Problem(str(path), f"weights {weights}: a negative weight", GROOT_MIXTURE))
    for root in roots:
        problems += check_dataset(root)
    return problems


def _read_info(root: Path) -> dict | None:
    try:
        info = json.loads((root / v21.INFO).read_text())
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) else None


def _is_v3(info: dict) -> bool:
    return str(info.get("codebase_version", "")).startswith("v3")


def _check_info(root: Path, info: dict, is_v3: bool, every: str) -> list[Problem]:
    where = str(root / v21.INFO)
    problems = [Problem(where, f"lacks {key!r}", every)
                for key in ("codebase_version", "fps", "features", "data_path", "chunks_size", "total_episodes",
                            "total_frames") if key not in info]
    template = v30.DATA_PATH if is_v3 else v21.DATA_PATH
    if info.get("data_path") not in (None, template):
        problems.append(Problem(where, f"data_path {info['data_path']!r} is not the standard {template!r}", every))
    for name, feature in (info.get("features") or {}).items():
        if not {"dtype", "shape"} <= set(feature):
            problems.append(Problem(where, f"feature {name!r} lacks dtype or shape", every))
        elif feature["dtype"] == "video":
            if not info.get("video_path"):
                problems.append(Problem(where, f"video feature {name!r} but no video_path", every))
            if not is_v3:
                problems += [Problem(where, message, GROOT) for message in _groot_video_problems(name, feature)]
    for required in ([v30.EPISODES_DIR, v30.TASKS_PARQUET] if is_v3 else [v21.EPISODES, v21.TASKS]):
        if not (root / required).exists():
            problems.append(Problem(str(root / required), "missing", every))
    return problems


def _groot_video_problems(name: str, feature: dict) -> list[str]:
    """What GR00T N1.5 reads of a video feature: height and width by ``names``; channels and fps from
    ``video_info`` when ``names`` hold ``channel`` and ``video_info`` exists, else from ``info``."""
    names = feature.get("names") or []
    problems = [f"video feature {name!r} names {names} lack {part!r}" for part in ("height", "width")
                if part not in names]
    source = "video_info" if "channel" in names and isinstance(feature.get("video_info"), dict) else "info"
    meta = feature.get(source) or {}
    channels = meta.get("video.channels") if source == "info" else 1  # with video_info, channels come from shape
    for key, value in (("video.fps", meta.get("video.fps")), ("video.channels", channels)):
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
            problems.append(f"video feature {name!r}: {source}.{key} is {value!r}, not a positive number")
    return problems


def _check_jsonl(root: Path) -> list[Problem]:
    """GR00T reads ``episodes.jsonl`` and ``tasks.jsonl`` as ``[json.loads(line) for line in f]``; lerobot 0.3 reads
    them and ``episodes_stats.jsonl`` with ``jsonlines``, which refuses a blank line too (``InvalidLineError``)."""
    problems = []
    for name, needed_by in ((v21.EPISODES, f"{LEROBOT_V21}, {GROOT}"), (v21.TASKS, f"{LEROBOT_V21}, {GROOT}"),
                            (v21.EPISODES_STATS, LEROBOT_V21)):
        path = root / name
        if not path.is_file():
            continue
        lines = path.read_bytes().split(b"\n")
        for number, line in enumerate(lines if lines[-1] else lines[:-1], start=1):
            try:
                json.loads(line)
            except ValueError:
                what = "is blank" if not line.strip() else "is not JSON"
                problems.append(Problem(str(path), f"line {number} {what}: the loader fails on it", needed_by))
                break
    return problems


def _check_stats_json(root: Path, info: dict) -> list[Problem]:
    path = root / v21.STATS
    if not path.is_file():
        return [Problem(str(path), "missing: GR00T recomputes the stats and writes this file into the dataset", GROOT)]
    try:
        stats = json.loads(path.read_text())
    except ValueError as exc:
        return [Problem(str(path), f"not JSON ({exc})", GROOT)]
    problems = []
    for feature, by_stat in stats.items():
        lacking = [s for s in GROOT_STATS if s not in by_stat]
        if lacking:
            problems.append(Problem(str(path), f"{feature} lacks {', '.join(lacking)}: GR00T recomputes the stats "
                                    "and writes this file into the dataset", GROOT))
    features = info.get("features") or {}
    for vector in (v21.STATE, v21.ACTION):
        size = (features.get(vector, {}).get("shape") or [0])[0]
        for stat, values in stats.get(vector, {}).items():
            if np.shape(values) != (size,):
                problems.append(Problem(str(path), f"{vector} {stat} has shape {np.shape(values)}, not ({size},): "
                                        "GR00T slices every stat by the modality slices", GROOT))
    return problems


def _check_v2_episode_stats(root: Path, info: dict, n_episodes: int) -> list[Problem]:
    path = root / v21.EPISODES_STATS
    if not path.is_file():
        return [Problem(str(path), "missing", LEROBOT_V21)]
    rows, _ = v21.read_jsonl(path)  # a torn or blank line is _check_jsonl's
    problems = []
    if sorted(r.get("episode_index") for r in rows) != list(range(n_episodes)):
        problems.append(Problem(str(path), f"does not hold exactly one line per episode 0 … {n_episodes - 1}",
                                LEROBOT_V21))
    features = [k for k, f in (info.get("features") or {}).items() if f.get("dtype") != "string"]
    for row in rows:
        missing = [f for f in features if not {"min", "max", "mean", "std", "count"} <= set(row["stats"].get(f, {}))]
        if missing:
            problems.append(Problem(str(path), f"episode {row.get('episode_index')} lacks stats of {missing}",
                                    LEROBOT_V21))
            break
    return problems


def _check_v3_stats(root: Path, info: dict) -> list[Problem]:
    problems = []
    if not (root / v21.STATS).is_file():
        problems.append(Problem(str(root / v21.STATS), "missing", LEROBOT_V30))
    columns = set()
    for path in sorted((root / v30.EPISODES_DIR).rglob("*.parquet")):
        columns |= set(pq.read_schema(path).names)
    for feature in (info.get("features") or {}):
        lacking = [s for s in STAT_KEYS if f"stats/{feature}/{s}" not in columns]
        if lacking:
            quantiles_only = set(lacking) <= set(QUANTILE_KEYS)
            problems.append(Problem(str(root / v30.EPISODES_DIR), f"no stats/{feature}/{{{','.join(lacking)}}} "
                                    "columns" + (" (lerobot 0.4 cannot append to it)" if quantiles_only else ""),
                                    LEROBOT_V30))
    return problems


def _check_modality(root: Path, info: dict) -> list[Problem]:
    path = root / v21.MODALITY
    if not path.is_file():
        return [Problem(str(path), "missing", GROOT)]
    try:
        modality = json.loads(path.read_text())
    except ValueError as exc:
        return [Problem(str(path), f"not JSON ({exc})", GROOT)]
    features = info.get("features") or {}
    problems = []
    for group, vector in (("state", v21.STATE), ("action", v21.ACTION)):
        size = (features.get(vector, {}).get("shape") or [0])[0]
        for name, part in (modality.get(group) or {}).items():
            original = part.get("original_key", vector)
            if not 0 <= part.get("start", -1) < part.get("end", -1) <= size or original not in features:
                problems.append(Problem(str(path), f"{group}.{name} {part} does not slice {vector} ({size})", GROOT))
    for name, part in (modality.get("video") or {}).items():
        if features.get(part.get("original_key"), {}).get("dtype") != "video":
            problems.append(Problem(str(path), f"video.{name} names {part.get('original_key')!r}, not a video", GROOT))
    if not modality.get("state") or not modality.get("action"):
        problems.append(Problem(str(path), "lacks state or action slices", GROOT))
    has_video = any(f.get("dtype") == "video" for f in features.values())
    for group, keys in GROOT_G1_KEYS.items():
        if group == "video" and not has_video:
            continue  # a state/action-only dataset is loaded without the video modality
        absent = [k for k in keys if k not in (modality.get(group) or {})]
        if absent:
            problems.append(Problem(str(path), f"lacks {', '.join(f'{group}.{k}' for k in absent)}", GROOT_G1))
    return problems
