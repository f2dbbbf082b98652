"""The v2.1 dataset writer behind ``handprior collect``: commits episodes in order, repairs after a crash.

Crash safety. An episode is *committed* by appending its line to ``meta/episodes.jsonl``; that is the last of
its writes. Before it, the parquet and the videos are written under temporary names and renamed into place
(:mod:`handprior.fileio`), and the stats line is appended. After it, ``info.json`` and ``stats.json`` are rewritten
atomically (so after a ``kill -9`` their totals may lag ``episodes.jsonl`` by one episode). Opening a
:class:`DatasetWriter` on an existing directory repairs it: a torn last line is cut, files of uncommitted
episodes and temporary files are deleted, stats lines of uncommitted episodes are dropped and ``info.json`` /
``stats.json`` are recomputed. Writing then continues after the last committed episode.

Parallel collection. Workers stage episodes (:func:`handprior.data.staging.stage_episode`) and hand the small
:class:`~handprior.data.staging.StagedEpisode` to the one process that owns the :class:`DatasetWriter`, which
commits episodes strictly in ``episode_index`` order, holding back those that arrive early.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from handprior import IMAGE_SIZE, fileio
from handprior.errors import InputError
from handprior.data.staging import FRAMES_FILE, StagedEpisode, stage_episode
from handprior.data.stats import v21_dataset_stats, vector_stats
from handprior.data.v21 import (
    ALL_CAMERAS,
    STATE,
    DEFAULT_TASK,
    EPISODES,
    EPISODES_STATS,
    INFO,
    META,
    MODALITY,
    STAGING,
    STATS,
    TASK_INDEX,
    TASKS,
    DatasetSpec,
    data_file,
    modality_json,
    parse_cameras,
    read_jsonl,
    video_file,
)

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
        cameras: str | tuple[str, ...] = ALL_CAMERAS,
        image_size: tuple[int, int] = IMAGE_SIZE,
        task: str = DEFAULT_TASK,
    ) -> None:
        self.root = Path(root)
        cameras = parse_cameras(cameras) if isinstance(cameras, str) else tuple(cameras)
        self.spec = DatasetSpec(float(fps), cameras, (int(image_size[0]), int(image_size[1])), task)
        self._episodes: list[dict] = []
        self._pending: dict[int, StagedEpisode] = {}
        self._episode_stats: list[dict] = []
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
        table = pq.read_table(staged.staging_dir / FRAMES_FILE)
        if table.num_rows != n:
            raise ValueError(f"{staged.staging_dir}/{FRAMES_FILE} has {table.num_rows} rows, expected {n}")
        global_index = np.arange(first_index, first_index + n, dtype=np.int64)
        table = table.add_column(table.schema.get_field_index("episode_index") + 1, "index", pa.array(global_index))
        fileio.atomic_write(data_file(self.root, k), lambda f: pq.write_table(table, f))
        for key in self.spec.video_keys:
            target = video_file(self.root, k, key)
            target.parent.mkdir(parents=True, exist_ok=True)
            fileio.move_into_place(staged.staging_dir / f"{key}.mp4", target)
        stats = dict(staged.stats)
        stats["index"] = vector_stats(global_index[:, None])
        fileio.append_line(self.root / EPISODES_STATS, json.dumps({"episode_index": k, "stats": stats}))
        row = {"episode_index": k, "tasks": [self.spec.task], "length": n, **staged.metadata}
        fileio.append_line(self.root / EPISODES, json.dumps(row))  # the commit point
        self._episodes.append(row)
        self._episode_stats.append(stats)
        self._total_frames += n
        self._write_info()
        shutil.rmtree(staged.staging_dir, ignore_errors=True)

    def _write_info(self) -> None:
        """``info.json`` with the totals, then ``stats.json`` over the committed episodes (none: no file)."""
        fileio.write_json(self.root / INFO, self.spec.info(self.num_episodes, self._total_frames), indent=4)
        if self._episode_stats:
            fileio.write_json(self.root / STATS, v21_dataset_stats(self._episode_stats), indent=4)
        else:
            (self.root / STATS).unlink(missing_ok=True)

    # -- creating, checking and repairing ---------------------------------------------------------------------------

    def _create(self) -> None:
        expected = ("meta", "data", "videos", STAGING, fileio.LOCK_FILE)
        unexpected = sorted(p.name for p in self.root.iterdir() if p.name not in expected)
        if unexpected:
            raise InputError(
                f"{self.root} is neither empty nor a dataset (it holds {unexpected[:5]}); choose a new directory"
            )
        if (self.root / EPISODES).exists():
            raise InputError(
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
            raise InputError(f"{info_path} is not valid JSON ({exc})") from exc
        expected = self.spec.info(0, 0)
        for key in ("codebase_version", "robot_type", "fps"):
            if info.get(key) != expected[key]:
                raise InputError(
                    f"{info_path}: field {key!r} is {info.get(key)!r}; the writer was asked for {expected[key]!r}"
                )
        if info.get("features") != expected["features"]:
            raise InputError(
                f"{info_path}: field 'features' describes {_describe_features(info.get('features') or {})}; "
                f"the writer was asked for {_describe_features(expected['features'])}"
            )
        tasks = [row.get("task") for row in read_jsonl(self.root / TASKS)[0]]
        if tasks != [self.spec.task]:
            raise InputError(
                f"{self.root / TASKS} holds the tasks {tasks}; the writer was asked for [{self.spec.task!r}]"
            )

    def _recover(self) -> None:
        episodes_path = self.root / EPISODES
        rows, torn = read_jsonl(episodes_path)
        if torn:
            _truncate_to_last_line(episodes_path)
        indices = [r.get("episode_index") for r in rows]
        if indices != list(range(len(rows))):
            raise InputError(
                f"{episodes_path}: episode_index values must be 0, 1, 2, … in order to continue writing; got "
                f"{indices[:10]}{' …' if len(indices) > 10 else ''}"
            )
        self._episodes = rows
        self._total_frames = sum(int(r["length"]) for r in rows)
        committed = set(indices)

        stats_path = self.root / EPISODES_STATS
        stats_rows, stats_torn = read_jsonl(stats_path) if stats_path.exists() else ([], False)
        kept = [r for r in stats_rows if r.get("episode_index") in committed]
        if stats_torn or len(kept) != len(stats_rows) or not stats_path.exists():
            fileio.write_text(stats_path, "".join(json.dumps(r) + "\n" for r in kept))
        self._episode_stats = [r["stats"] for r in kept]

        self._remove_uncommitted_files(committed)
        for k in indices:
            for path in [data_file(self.root, k), *(video_file(self.root, k, key) for key in self.spec.video_keys)]:
                if not path.is_file():
                    raise InputError(f"{self.root}: committed episode {k} lacks {path.relative_to(self.root)}")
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
            raise InputError(f"{self.root}: another process is writing this dataset ({exc})") from None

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
    state = features.get(STATE, {})
    return (
        f"cameras {cameras} of shape {shapes or 'none'}, "
        f"{STATE} {state.get('shape')} {'with' if state.get('names') else 'without'} names"
    )


def _truncate_to_last_line(path: Path) -> None:
    """Cut the bytes after the last newline (a torn final line) off ``path``."""
    data = path.read_bytes()
    with open(path, "rb+") as f:
        f.truncate(data.rfind(b"\n") + 1)
        os.fsync(f.fileno())
