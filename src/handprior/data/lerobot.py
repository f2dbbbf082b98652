"""Reader for LeRobot datasets, v2.x (v2.1) and v3.0, as laid out in DESIGN.md "LeRobot dataset".

v2.1::

    meta/info.json            codebase_version, fps, features, data_path / video_path templates, chunks_size
    meta/episodes.jsonl       episode_index, tasks, length (+ episode metadata)
    meta/tasks.jsonl          task_index, task
    data/chunk-000/episode_000000.parquet            one episode per file
    videos/chunk-000/<video_key>/episode_000000.mp4

v3.0::

    meta/info.json, meta/stats.json, meta/tasks.parquet
    meta/episodes/chunk-000/file-000.parquet         episode_index, tasks, length, data/chunk_index,
                                                     data/file_index, videos/<key>/{chunk_index, file_index,
                                                     from_timestamp, to_timestamp} (+ episode metadata)
    data/chunk-000/file-000.parquet                  several episodes per file
    videos/<video_key>/chunk-000/file-000.mp4        several episodes per file, cut by from/to timestamps

Minimal datasets are accepted: no videos, stats, tasks or modality.json; feature ``names`` nested, flat or absent.
``field_map`` renames fields, columns and camera keys (``--map old=new``); ``episodes_meta`` (CSV or JSONL keyed
by ``episode_index``) supplies episode fields a dataset lacks. Problems raise :class:`DatasetError` naming the
file and the column or episode.

Usage::

    ds = open_dataset(root, field_map=parse_field_map("observation.images.cam_left_high=observation.images.cam_high"))
    ds.episodes            # [{"episode_index": 0, "length": 125, "tasks": [...], "apple_location": "left", ...}]
    frames = ds.read_frames()            # {"observation.state": (N, 28), "action": (N, 28), ...}
    images = ds.video_frames(0, "observation.images.cam_high")   # uint8 (n, H, W, 3)
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from handprior.errors import HandpriorError
from handprior.data import v21, v30
from handprior.data.v21 import ACTION, STATE
from handprior.embodiment import DOF
from handprior.vocabulary import APPLE_LOCATIONS, HAND_LABELS

VECTOR_COLUMNS = (STATE, ACTION)
"""28-D columns every dataset must carry."""
INDEX_COLUMNS = ("timestamp", "frame_index", "episode_index", "task_index")



class DatasetError(HandpriorError, ValueError):
    """A dataset that cannot be read as specified; the message names the file and the column or episode."""


def is_dataset_dir(path: str | Path) -> bool:
    """Whether ``path`` is a LeRobot dataset root (has ``meta/info.json``)."""
    return (Path(path) / v21.INFO).is_file()


def parse_field_map(specs: str | Iterable[str] | None) -> dict[str, str]:
    """``"old=new,old2=new2"`` (or several such strings) → ``{"old": "new", ...}``."""
    if specs is None:
        return {}
    if isinstance(specs, str):
        specs = [specs]
    mapping: dict[str, str] = {}
    for spec in specs:
        if not spec.strip(",").strip():
            raise DatasetError(f"--map {spec!r} names nothing; give old=new[,old2=new2]")
        for item in filter(None, (part.strip() for part in spec.split(","))):
            old, sep, new = item.partition("=")
            if not sep or not old.strip() or not new.strip():
                raise DatasetError(f"--map entry {item!r} is not of the form old=new")
            mapping[old.strip()] = new.strip()
    return mapping


def read_episodes_meta(path: str | Path) -> dict[int, dict[str, Any]]:
    """Episode fields from a CSV (header row) or JSONL file keyed by ``episode_index``.

    CSV cells are parsed as JSON where they can be (numbers, ``true``/``false``, lists such as ``pose_values``),
    ``True``/``False`` as booleans, and kept as strings otherwise; empty cells are left out.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read episode metadata ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise DatasetError(f"{path}: not a text file; episode metadata is CSV or JSONL") from None
    rows: list[dict[str, Any]] = []
    if path.suffix.lower() == ".csv":
        for record in csv.DictReader(text.splitlines()):
            rows.append({k.strip(): _parse_cell(v) for k, v in record.items() if k and v not in (None, "")})
    else:
        for number, line in enumerate(text.splitlines(), 1):
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except ValueError:
                    raise DatasetError(f"{path}: line {number} is not JSON") from None
    if not rows:
        raise DatasetError(f"{path}: no episode rows; episode metadata is CSV (header row) or JSONL keyed by "
                           "episode_index")
    meta: dict[int, dict[str, Any]] = {}
    for number, row in enumerate(rows, 1):
        if not isinstance(row, dict) or "episode_index" not in row:
            raise DatasetError(f"{path}: row {number} has no episode_index")
        try:
            meta[int(row["episode_index"])] = row
        except (TypeError, ValueError):
            raise DatasetError(f"{path}: row {number} has episode_index {row['episode_index']!r}") from None
    return meta


@dataclass
class LeRobotDataset:
    """An opened dataset: metadata in memory, frames and video read on demand.

    Attributes:
        root: the dataset directory.
        version: ``codebase_version`` from ``meta/info.json`` (``v2.x`` or ``v3.x``).
        info: ``meta/info.json`` with feature keys renamed by the field map.
        fps: frames per second (the control rate of a rollout dataset).
        episodes: one dict per episode, sorted by ``episode_index``: ``episode_index``, ``length``, ``tasks`` and
            whatever episode fields the dataset and the episodes-meta file provide (renamed by the field map).
        tasks: ``task_index`` → task text (empty when the dataset has no tasks file).
        field_map: the renames applied (original name → name used here).
    """

    root: Path
    version: str
    info: dict
    fps: float
    episodes: list[dict[str, Any]]
    tasks: dict[int, str]
    field_map: dict[str, str] = field(default_factory=dict)
    _sources: dict[tuple[int, str], str] = field(default_factory=dict, repr=False)

    @property
    def is_v3(self) -> bool:
        return self.version.startswith("v3")

    @property
    def video_keys(self) -> list[str]:
        """Camera feature keys (dtype ``video``), renamed by the field map."""
        features = self.info.get("features", {})
        return [k for k, f in features.items() if isinstance(f, dict) and f.get("dtype") == "video"]

    def field_source(self, episode_index: int, name: str) -> str:
        """The file an episode field came from (for messages)."""
        return self._sources.get((episode_index, name), self._episodes_file())

    def read_frames(self, episode_indices: Sequence[int] | None = None) -> dict[str, np.ndarray]:
        """Frames of the given episodes (default all), episode by episode in ``episodes`` order.

        Returns ``observation.state`` and ``action`` as float32 (N, 28), and ``timestamp`` (float64),
        ``frame_index``, ``episode_index``, ``task_index`` (int64; −1 when the dataset has no task column;
        ``timestamp`` defaults to frame_index / fps). Each episode's frame count must equal its ``length``,
        its frame_index must run 0..n−1, and state and action must be finite.
        """
        wanted = [e["episode_index"] for e in self.episodes] if episode_indices is None else list(episode_indices)
        by_index = {e["episode_index"]: e for e in self.episodes}
        unknown = [k for k in wanted if k not in by_index]
        if unknown:
            raise DatasetError(f"{self.root}: no episode {unknown[0]}")
        parts = [self._episode_frames(by_index[k], frames) for k, frames in self._frames_by_episode(wanted)]
        if not parts:
            return {
                **{c: np.empty((0, DOF), np.float32) for c in VECTOR_COLUMNS},
                "timestamp": np.empty(0),
                **{c: np.empty(0, np.int64) for c in INDEX_COLUMNS[1:]},
            }
        return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}

    def video_frames(self, episode_index: int, key: str) -> np.ndarray:
        """Decoded frames uint8 (n, H, W, 3) of camera ``key`` (a renamed key is accepted) for one episode;
        n must equal the episode's ``length``."""
        from handprior.data.video import decode_frames

        if key not in self.video_keys:
            raise DatasetError(f"{self.root}: no camera {key!r}; cameras: {', '.join(self.video_keys) or 'none'}")
        episode = next((e for e in self.episodes if e["episode_index"] == episode_index), None)
        if episode is None:
            raise DatasetError(f"{self.root}: no episode {episode_index}")
        original = self._original(key)
        if self.is_v3:
            parts = ("chunk_index", "file_index", "from_timestamp", "to_timestamp")
            columns = {part: f"videos/{original}/{part}" for part in parts}
            missing = [c for c in columns.values() if episode.get(c) is None]
            if missing:
                raise DatasetError(f"{self._episodes_file()}: episode {episode_index} lacks {missing[0]}")
            template = self.info.get("video_path") or v30.VIDEO_PATH
            path = self.root / template.format(
                video_key=original,
                chunk_index=int(episode[columns["chunk_index"]]),
                file_index=int(episode[columns["file_index"]]),
            )
            start, end = float(episode[columns["from_timestamp"]]), float(episode[columns["to_timestamp"]])
        else:
            template = self.info.get("video_path") or v21.VIDEO_PATH
            path = self.root / template.format(
                video_key=original, episode_chunk=self._chunk(episode_index), episode_index=episode_index
            )
            start = end = None
        if not path.is_file():
            raise DatasetError(f"{path}: video of episode {episode_index}, camera {key}, is missing")
        frames = decode_frames(path, start, end)
        if len(frames) != episode["length"]:
            raise DatasetError(
                f"{path}: {len(frames)} frames of episode {episode_index}, camera {key}, but "
                f"{self._episodes_file()} says length {episode['length']}"
            )
        return frames

    # --- internals --------------------------------------------------------------------------------------------

    def _original(self, name: str) -> str:
        reverse = {new: old for old, new in self.field_map.items()}
        return reverse.get(name, name)

    def _episodes_file(self) -> str:
        return str(self.root / (v30.EPISODES_DIR if self.is_v3 else v21.EPISODES))

    def _chunk(self, episode_index: int) -> int:
        return episode_index // int(self.info.get("chunks_size") or v21.CHUNKS_SIZE)

    def _frames_by_episode(self, wanted: list[int]) -> Iterator[tuple[int, tuple[str, dict[str, np.ndarray]]]]:
        """Yield ``(episode_index, (file, columns))`` for each wanted episode, reading each data file once."""
        if not self.is_v3:
            template = self.info.get("data_path") or v21.DATA_PATH
            for k in wanted:
                path = self.root / template.format(episode_chunk=self._chunk(k), episode_index=k)
                yield k, (str(path), self._read_data_file(path))
            return
        template = self.info.get("data_path") or v30.DATA_PATH
        by_index = {e["episode_index"]: e for e in self.episodes}
        current: tuple[Path | None, dict[int, dict[str, np.ndarray]]] = (None, {})
        for k in wanted:
            episode = by_index[k]
            if episode.get("data/chunk_index") is None or episode.get("data/file_index") is None:
                raise DatasetError(f"{self._episodes_file()}: episode {k} lacks data/chunk_index or data/file_index")
            path = self.root / template.format(
                chunk_index=int(episode["data/chunk_index"]), file_index=int(episode["data/file_index"])
            )
            if path != current[0]:  # episodes are normally grouped by file: each file is read once
                current = (path, _split_by_episode(self._read_data_file(path), path))
            if k not in current[1]:
                raise DatasetError(
                    f"{path}: has no frames of episode {k}, but {self._episodes_file()} says length {episode['length']}"
                )
            yield k, (str(path), current[1][k])

    def _read_data_file(self, path: Path) -> dict[str, np.ndarray]:
        """The frame columns of one data parquet file, renamed; vectors as (n, 28) float32."""
        if not path.is_file():
            raise DatasetError(f"{path}: data file is missing")
        try:
            schema = pq.read_schema(path)
            present = {name: self.field_map.get(name, name) for name in schema.names}
            wanted = [old for old, new in present.items() if new in VECTOR_COLUMNS + INDEX_COLUMNS]
            table = pq.read_table(path, columns=wanted)
        except (pa.ArrowException, OSError) as exc:
            raise DatasetError(f"{path}: unreadable parquet file ({exc})") from None
        table = table.rename_columns([present[name] for name in table.column_names])
        for column in VECTOR_COLUMNS:
            if column not in table.column_names:
                raise DatasetError(f"{path}: no column '{column}' (use --map old={column} if it has another name)")
        out = {column: _vectors(table.column(column), path, column) for column in VECTOR_COLUMNS}
        for column in INDEX_COLUMNS:
            if column in table.column_names:
                out[column] = table.column(column).to_numpy(zero_copy_only=False)
        return out

    def _episode_frames(self, episode: dict, located: tuple[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        """Validate and complete one episode's frames."""
        path, columns = located
        k = episode["episode_index"]
        n = len(columns[STATE])
        if n != episode["length"]:
            raise DatasetError(
                f"{path}: episode {k} has {n} frames but {self._episodes_file()} says length {episode['length']}"
            )
        frame_index = columns.get("frame_index")
        if frame_index is None:
            frame_index = np.arange(n)
        order = np.argsort(frame_index, kind="stable")
        if not np.array_equal(frame_index[order], np.arange(n)):
            raise DatasetError(f"{path}: episode {k}: frame_index does not run 0..{n - 1}")
        for column in VECTOR_COLUMNS:
            bad = ~np.isfinite(columns[column][order]).all(axis=1)
            if bad.any():
                frame = int(np.argmax(bad))
                raise DatasetError(f"{path}: column '{column}' has a NaN or infinite value in episode {k} at frame {frame}")
        timestamp = columns.get("timestamp")
        if timestamp is not None:
            _check_rate(self.fps, timestamp[order].astype(np.float64), self.root / "meta" / "info.json", path, k)
        task_index = columns.get("task_index")
        return {
            STATE: columns[STATE][order],
            ACTION: columns[ACTION][order],
            "timestamp": (np.arange(n) / self.fps) if timestamp is None else timestamp[order].astype(np.float64),
            "frame_index": np.arange(n, dtype=np.int64),
            "episode_index": np.full(n, k, dtype=np.int64),
            "task_index": np.full(n, -1, dtype=np.int64) if task_index is None else task_index[order].astype(np.int64),
        }


FPS_TOLERANCE = 0.05
"""Largest relative difference between ``info.json``'s fps and the rate the timestamps show."""


def _check_rate(dataset_fps: float, timestamp: np.ndarray, info_path: Path, path: str, k: int) -> None:
    """``DatasetError`` when episode ``k``'s timestamps show another rate than ``info.json``'s fps."""
    if len(timestamp) < 2:
        return
    step = float(np.median(np.diff(timestamp)))
    if not step > 0 or abs(step * dataset_fps - 1) > FPS_TOLERANCE:
        shown = f"{1 / step:g} Hz" if step > 0 else "no increasing timestamps"
        raise DatasetError(
            f"{info_path}: fps is {dataset_fps:g} but the timestamps of episode {k} in {path} step by {step:g} s "
            f"({shown}); fix 'fps' or the timestamps, since the control rate sets the window T in seconds"
        )


def open_dataset(
    root: str | Path,
    field_map: Mapping[str, str] | None = None,
    episodes_meta: str | Path | Mapping[int, Mapping[str, Any]] | None = None,
) -> LeRobotDataset:
    """Open a LeRobot v2.x or v3.0 dataset and validate its metadata.

    Args:
        root: the dataset directory (``meta/info.json`` inside).
        field_map: renames, original name → new name, of features, data columns, camera keys and episode fields.
        episodes_meta: a CSV/JSONL file (or an already-read ``{episode_index: fields}``) whose fields are added to
            the dataset's episodes, overriding fields of the same name.
    """
    root = Path(root)
    field_map = dict(field_map or {})
    info_path = root / v21.INFO
    info = _read_json(info_path)
    version = str(info.get("codebase_version", ""))
    if not (version.startswith("v2") or version.startswith("v3")):
        raise DatasetError(f"{info_path}: codebase_version {version!r} is not a LeRobot v2.x or v3.x dataset")
    try:
        fps = float(info["fps"])
    except (KeyError, TypeError, ValueError):
        raise DatasetError(f"{info_path}: no numeric 'fps'") from None
    if not (math.isfinite(fps) and fps > 0):
        raise DatasetError(f"{info_path}: 'fps' must be a positive number, got {info['fps']!r}")
    features = _renamed(info.get("features") or {}, field_map, info_path, "feature")
    for column in VECTOR_COLUMNS:
        shape = (features.get(column) or {}).get("shape")
        if shape is not None and list(shape) != [DOF]:
            raise DatasetError(f"{info_path}: feature '{column}' has shape {list(shape)}, expected [{DOF}]")
    info = {**info, "features": features}

    is_v3 = version.startswith("v3")
    episodes_file = root / (v30.EPISODES_DIR if is_v3 else v21.EPISODES)
    raw = _read_v3_episodes(episodes_file) if is_v3 else _read_jsonl(episodes_file)
    episodes, sources = [], {}
    for number, row in enumerate(raw, 1):
        try:
            k, length = int(row["episode_index"]), int(row["length"])
        except (KeyError, TypeError, ValueError):
            raise DatasetError(
                f"{episodes_file}: episode row {number} lacks an integer episode_index or length"
            ) from None
        episode = _renamed(row, field_map, episodes_file, "episode field")
        episode.update(episode_index=k, length=length)
        episodes.append(episode)
    if isinstance(episodes_meta, (str, Path)):
        meta_file, extra = str(episodes_meta), read_episodes_meta(episodes_meta)
    else:
        meta_file, extra = "episodes-meta", dict(episodes_meta or {})
    for episode in episodes:
        supplied = _renamed(dict(extra.get(episode["episode_index"], {})), field_map, Path(meta_file), "field")
        supplied.pop("episode_index", None)
        episode.update(supplied)
        sources.update({(episode["episode_index"], name): meta_file for name in supplied})
    episodes.sort(key=lambda e: e["episode_index"])
    indices = [e["episode_index"] for e in episodes]
    duplicates = [a for a, b in zip(indices, indices[1:]) if a == b]
    if duplicates:
        raise DatasetError(f"{episodes_file}: episode {duplicates[0]} is listed twice")
    known = set(features) | {name for row in raw for name in row} | {name for row in extra.values() for name in row}
    _check_unmapped(field_map, known, root)

    dataset = LeRobotDataset(
        root=root, version=version, info=info, fps=fps, episodes=episodes, tasks=_read_tasks(root, is_v3),
        field_map=field_map, _sources=sources,
    )
    for episode in episodes:
        _validate_episode_fields(episode, dataset)
    return dataset


# --- metadata helpers ------------------------------------------------------------------------------------------


def _validate_episode_fields(episode: dict, dataset: LeRobotDataset) -> None:
    """Check the DESIGN "Formats" episode fields that are present; normalise their types."""
    k = episode["episode_index"]

    def fail(name: str, problem: str) -> DatasetError:
        return DatasetError(f"{dataset.field_source(k, name)}: episode {k}: {name} {problem}")

    for name, choices in (("apple_location", APPLE_LOCATIONS), ("hand", HAND_LABELS)):
        value = episode.get(name)
        if value is not None and value not in choices:
            raise fail(name, f"{value!r} is not one of {', '.join(choices)}")
    for name in ("policy", "pose", "condition"):
        if episode.get(name) is not None and not isinstance(episode[name], str):
            raise fail(name, f"{episode[name]!r} is not a string")
    if episode.get("success") is not None:
        value = episode["success"]
        if value not in (True, False, 0, 1):
            raise fail("success", f"{value!r} is not a boolean")
        episode["success"] = bool(value)
    if episode.get("seed") is not None:
        try:
            episode["seed"] = int(episode["seed"])
        except (TypeError, ValueError):
            raise fail("seed", f"{episode['seed']!r} is not an integer") from None
    if episode.get("pose_values") is not None:
        try:
            values = np.asarray(episode["pose_values"], dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise fail("pose_values", "is not a list of numbers") from None
        if len(values) != DOF or not np.isfinite(values).all():
            raise fail("pose_values", f"must be {DOF} finite numbers (got {len(values)})")
        episode["pose_values"] = values.tolist()


def _renamed(mapping: Mapping[str, Any], field_map: Mapping[str, str], path: Path, what: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, value in mapping.items():
        new = field_map.get(name, name)
        if new in out:
            raise DatasetError(f"{path}: --map renames {what} {name!r} to {new!r}, which already exists")
        out[new] = value
    return out


def _check_unmapped(field_map: Mapping[str, str], known: set[str], root: Path) -> None:
    """A --map source that names nothing in the dataset is most likely a typo."""
    for old, new in field_map.items():
        if old not in known and new not in known:
            raise DatasetError(f"{root}: --map {old}={new}: the dataset has no feature or episode field {old!r}")


def _read_json(path: Path) -> dict:
    try:
        value = json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing") from None
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(value, dict):
        raise DatasetError(f"{path}: expected a JSON object")
    return value


def _read_jsonl(path: Path) -> list[dict]:
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing") from None
    except OSError as exc:
        raise DatasetError(f"{path}: unreadable ({exc.strerror})") from None
    rows = []
    for number, line in enumerate(lines, 1):
        if line.strip():
            try:
                row = json.loads(line)
            except ValueError:
                raise DatasetError(f"{path}: line {number} is not JSON") from None
            if not isinstance(row, dict):
                raise DatasetError(f"{path}: line {number} is not a JSON object")
            rows.append(row)
    return rows


def _read_v3_episodes(directory: Path) -> list[dict]:
    files = sorted(directory.glob("chunk-*/file-*.parquet"))
    if not files:
        raise DatasetError(f"{directory}: no chunk-*/file-*.parquet episode files")
    rows: list[dict] = []
    for path in files:
        try:
            names = [n for n in pq.read_schema(path).names if not n.startswith("stats/")]
            rows.extend(pq.read_table(path, columns=names).to_pylist())
        except (pa.ArrowException, OSError) as exc:
            raise DatasetError(f"{path}: unreadable parquet file ({exc})") from None
    return rows


def _read_tasks(root: Path, is_v3: bool) -> dict[int, str]:
    if not is_v3:
        path = root / v21.TASKS
        rows = _read_jsonl(path) if path.is_file() else []
        try:
            return {int(r["task_index"]): str(r["task"]) for r in rows}
        except (KeyError, TypeError, ValueError):
            raise DatasetError(f"{path}: rows need task_index and task") from None
    path = root / v30.TASKS_PARQUET
    if not path.is_file():
        return {}
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise DatasetError(f"{path}: unreadable parquet file ({exc})") from None
    # Written by pandas with the task text as the index; pyarrow exposes it as a column.
    text_column = next((c for c in ("task", "__index_level_0__") if c in table.column_names), None)
    if text_column is None or "task_index" not in table.column_names:
        raise DatasetError(f"{path}: needs task_index and task columns")
    indices, texts = table.column("task_index").to_pylist(), table.column(text_column).to_pylist()
    return {int(i): str(t) for i, t in zip(indices, texts)}


def _split_by_episode(columns: dict[str, np.ndarray], path: Path) -> dict[int, dict[str, np.ndarray]]:
    """The columns of a v3.0 data file (several episodes) split by ``episode_index``."""
    if "episode_index" not in columns:
        raise DatasetError(f"{path}: no column 'episode_index' (needed to split a v3.0 data file)")
    order = np.argsort(columns["episode_index"], kind="stable")
    indices, starts = np.unique(columns["episode_index"][order], return_index=True)
    bounds = list(starts[1:]) + [len(order)]
    return {
        int(k): {name: values[order[start:end]] for name, values in columns.items()}
        for k, start, end in zip(indices, starts, bounds)
    }


def _vectors(column: pa.ChunkedArray, path: Path, name: str) -> np.ndarray:
    """A list / fixed-size-list column of 28 floats per row as float32 (n, 28)."""
    array = column.combine_chunks()
    if isinstance(array, pa.FixedSizeListArray):
        width = array.type.list_size
        values = array.flatten()
    elif isinstance(array, (pa.ListArray, pa.LargeListArray)):
        sizes = np.diff(array.offsets.to_numpy())
        width = int(sizes[0]) if len(sizes) else DOF
        if (sizes != width).any():
            row = int(np.argmax(sizes != width))
            raise DatasetError(f"{path}: column '{name}' has {sizes[row]} values at row {row}, expected {DOF}")
        values = array.flatten()
    else:
        raise DatasetError(f"{path}: column '{name}' is {array.type}, expected a list of {DOF} floats")
    if array.null_count:
        raise DatasetError(f"{path}: column '{name}' has a null row")
    if width != DOF:
        raise DatasetError(f"{path}: column '{name}' has {width} values per frame, expected {DOF}")
    return values.to_numpy(zero_copy_only=False).astype(np.float32).reshape(-1, DOF)


def _parse_cell(text: str) -> Any:
    text = text.strip()
    if text in ("True", "False"):
        return text == "True"
    try:
        return json.loads(text)
    except ValueError:
        return text
