"""``handprior dataset check``: does a dataset hold what lerobot and GR00T need to load it unchanged?

Checked for a v2.1 dataset (lerobot 0.3's loader; Isaac-GR00T N1.5's ``LeRobotSingleDataset``):

* ``meta/info.json``: ``codebase_version``, ``fps``, ``features`` (dtype, shape, names), ``data_path`` /
  ``video_path`` templates, ``chunks_size``, totals that match the episodes;
* ``meta/episodes.jsonl`` (indices 0 … N−1, ``tasks``, ``length``), ``meta/tasks.jsonl``;
* ``meta/episodes_stats.jsonl``: one line per episode with min/max/mean/std/count of every feature (lerobot 0.3
  aggregates them; camera stats shaped (3, 1, 1));
* ``meta/stats.json`` with min/max/mean/std/q01/q99 of ``observation.state`` and ``action`` (without it, or
  without the quantiles, GR00T recomputes the stats and *writes* ``stats.json`` into the dataset);
* ``meta/modality.json`` (GR00T): state/action slices inside the vector, video and annotation keys that exist;
* every episode's parquet rows (the reader's checks: columns, 28-D finite vectors, frame_index 0 … n−1, row count
  = length) and every video's frame count.

For a v3.0 dataset (lerobot 0.4): ``meta/episodes/*.parquet`` with the per-episode ``stats/<feature>/<stat>``
columns including the quantiles (lerobot 0.4 cannot append to a dataset whose episodes files lack them),
``meta/tasks.parquet``, ``meta/stats.json``; and the same frame checks through the reader.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pyarrow.parquet as pq

from handprior.data import v21, v30, video
from handprior.data.lerobot import DatasetError, open_dataset
from handprior.data.stats import QUANTILE_KEYS, STAT_KEYS

GROOT_STATS = ("min", "max", "mean", "std", "q01", "q99")
"""What GR00T N1.5 validates in every ``stats.json`` entry."""


@dataclass(frozen=True)
class Problem:
    """One thing a loader would refuse or rewrite: the file, what is wrong, and which loader needs it."""

    path: str
    message: str
    needed_by: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message} (needed by {self.needed_by})"


def check_dataset(root: str | Path) -> list[Problem]:
    """Every problem found in the dataset at ``root`` (empty: lerobot and GR00T load it as it is)."""
    root = Path(root)
    info_path = root / v21.INFO
    try:
        info = json.loads(info_path.read_text())
    except (OSError, ValueError) as exc:
        return [Problem(str(info_path), f"unreadable ({exc})", "lerobot, GR00T")]
    is_v3 = str(info.get("codebase_version", "")).startswith("v3")
    problems = _check_info(root, info, is_v3)
    try:
        dataset = open_dataset(root)
        dataset.read_frames()
        if not is_v3:  # a v3.0 file holds many episodes; the reader checks its cuts when it decodes them
            for episode in dataset.episodes:
                for key in dataset.video_keys:
                    _count_frames(root, info, episode, key)
    except (DatasetError, ValueError) as exc:
        problems.append(Problem(str(root), str(exc), "lerobot, GR00T"))
        return problems
    episodes = dataset.episodes
    if info.get("total_episodes") != len(episodes) or info.get("total_frames") != sum(e["length"] for e in episodes):
        problems.append(Problem(str(info_path), f"totals {info.get('total_episodes')} episodes / "
                                f"{info.get('total_frames')} frames do not match the episodes", "lerobot"))
    problems += _check_stats_json(root, info)
    if is_v3:
        problems += _check_v3_episode_stats(root, info)
    else:
        problems += _check_v2_episode_stats(root, info, len(episodes))
        problems += _check_modality(root, info)
    return problems


def _count_frames(root: Path, info: dict, episode: dict, key: str) -> None:
    k = episode["episode_index"]
    chunk = k // int(info.get("chunks_size") or v21.CHUNKS_SIZE)
    path = root / info["video_path"].format(episode_chunk=chunk, video_key=key, episode_index=k)
    if not path.is_file():
        raise ValueError(f"{path}: video of episode {k} is missing")
    frames = video.count_frames(path)
    if frames != episode["length"]:
        raise ValueError(f"{path}: {frames} frames, but episode {k} has length {episode['length']}")


def _check_info(root: Path, info: dict, is_v3: bool) -> list[Problem]:
    where = str(root / v21.INFO)
    problems = []
    for key in ("codebase_version", "fps", "features", "data_path", "chunks_size", "total_episodes", "total_frames"):
        if key not in info:
            problems.append(Problem(where, f"lacks {key!r}", "lerobot, GR00T"))
    template = v30.DATA_PATH if is_v3 else v21.DATA_PATH
    if info.get("data_path") not in (None, template):
        problems.append(Problem(where, f"data_path {info['data_path']!r} is not the standard {template!r}", "lerobot"))
    for name, feature in (info.get("features") or {}).items():
        if not {"dtype", "shape"} <= set(feature):
            problems.append(Problem(where, f"feature {name!r} lacks dtype or shape", "lerobot"))
        elif feature["dtype"] == "video":
            if not info.get("video_path"):
                problems.append(Problem(where, f"video feature {name!r} but no video_path", "lerobot, GR00T"))
            if feature.get("names") != ["height", "width", "channel"]:
                problems.append(Problem(where, f"video feature {name!r} names {feature.get('names')} "
                                        "(expected ['height', 'width', 'channel'])", "GR00T"))
    for required in ([v30.EPISODES_DIR, v30.TASKS_PARQUET] if is_v3 else [v21.EPISODES, v21.TASKS]):
        if not (root / required).exists():
            problems.append(Problem(str(root / required), "missing", "lerobot, GR00T"))
    return problems


def _check_stats_json(root: Path, info: dict) -> list[Problem]:
    path = root / v21.STATS
    if not path.is_file():
        return [Problem(str(path), "missing: GR00T recomputes the stats and writes this file into the dataset",
                        "GR00T, lerobot 0.4")]
    try:
        stats = json.loads(path.read_text())
    except ValueError as exc:
        return [Problem(str(path), f"not JSON ({exc})", "GR00T, lerobot 0.4")]
    problems = []
    for feature in ("observation.state", "action"):
        lacking = [s for s in GROOT_STATS if s not in stats.get(feature, {})]
        if lacking:
            problems.append(Problem(str(path), f"{feature} lacks {', '.join(lacking)}", "GR00T"))
    for feature in stats:
        if feature not in (info.get("features") or {}):
            problems.append(Problem(str(path), f"stats of {feature!r}, which is not a feature", "GR00T"))
    return problems


def _check_v2_episode_stats(root: Path, info: dict, n_episodes: int) -> list[Problem]:
    path = root / v21.EPISODES_STATS
    if not path.is_file():
        return [Problem(str(path), "missing", "lerobot 0.3")]
    rows, torn = v21.read_jsonl(path)
    problems = [Problem(str(path), "ends in a torn line", "lerobot 0.3")] if torn else []
    if sorted(r.get("episode_index") for r in rows) != list(range(n_episodes)):
        problems.append(Problem(str(path), f"does not hold exactly one line per episode 0 … {n_episodes - 1}",
                                "lerobot 0.3"))
    features = [k for k, f in (info.get("features") or {}).items() if f.get("dtype") != "string"]
    for row in rows:
        missing = [f for f in features if not {"min", "max", "mean", "std", "count"} <= set(row["stats"].get(f, {}))]
        if missing:
            problems.append(Problem(str(path), f"episode {row.get('episode_index')} lacks stats of {missing}",
                                    "lerobot 0.3"))
            break
    return problems


def _check_v3_episode_stats(root: Path, info: dict) -> list[Problem]:
    problems = []
    columns = set()
    for path in sorted((root / v30.EPISODES_DIR).rglob("*.parquet")):
        columns |= set(pq.read_schema(path).names)
    for feature in (info.get("features") or {}):
        lacking = [s for s in STAT_KEYS if f"stats/{feature}/{s}" not in columns]
        if lacking:
            quantiles_only = set(lacking) <= set(QUANTILE_KEYS)
            problems.append(Problem(str(root / v30.EPISODES_DIR), f"no stats/{feature}/{{{','.join(lacking)}}} "
                                    "columns" + (" (lerobot 0.4 cannot append to it)" if quantiles_only else ""),
                                    "lerobot 0.4"))
    return problems


def _check_modality(root: Path, info: dict) -> list[Problem]:
    path = root / v21.MODALITY
    if not path.is_file():
        return [Problem(str(path), "missing", "GR00T")]
    modality = json.loads(path.read_text())
    features = info.get("features") or {}
    problems = []
    for group, vector in (("state", "observation.state"), ("action", "action")):
        size = (features.get(vector, {}).get("shape") or [0])[0]
        for name, part in (modality.get(group) or {}).items():
            original = part.get("original_key", vector)
            if not 0 <= part.get("start", -1) < part.get("end", -1) <= size or original not in features:
                problems.append(Problem(str(path), f"{group}.{name} {part} does not slice {vector} ({size})", "GR00T"))
    for name, part in (modality.get("video") or {}).items():
        if features.get(part.get("original_key"), {}).get("dtype") != "video":
            problems.append(Problem(str(path), f"video.{name} names {part.get('original_key')!r}, not a video", "GR00T"))
    if not modality.get("state") or not modality.get("action"):
        problems.append(Problem(str(path), "lacks state or action slices", "GR00T"))
    return problems
