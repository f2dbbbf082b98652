"""The rollout store (``RUN_DIR``) that ``handprior eval`` writes and ``metrics``/``report`` read.

The schema is documented in ``docs/rollout_store.md``; this module is its single implementation::

    RUN_DIR/
      manifest.json                 run parameters, policies + provenance, pose-set hash, version, git commit
      episodes/<episode_id>.parquet one row: the committed episode (its presence is the commit marker)
      steps/<episode_id>.parquet    one row per control step
      reps/<episode_id>.parquet     optional: representations per policy query
      .lock                         holder's pid + host

Writing (one process holds the lock)::

    with RolloutStore(run_dir) as store:
        store.write_manifest({...})
        done = store.committed_ids()
        eid = episode_id(policy, pose, location, condition, k)
        if eid not in done:
            store.commit_episode({"policy": ..., ...}, {"q": q, "a": a}, reps=None)

Reading needs no lock: :func:`read_episodes` and :func:`read_steps` see committed episodes only.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as pads
import pyarrow.parquet as pq

from handprior.errors import HandpriorError
from handprior import fileio
from handprior.embodiment import DOF
from handprior.evaluation.episode_record import ADDED_EPISODE_FIELDS, EPISODES_SCHEMA, REQUIRED_EPISODE_FIELDS
from handprior.numerics import Numerics
from handprior.fileio import DirectoryLock, LockHeldError
from handprior.vocabulary import (
    APPLE_LOCATIONS, EARLY_END_REASONS, HAND_LABELS, HAND_MODES, REPRESENTATION_MASKS, REPRESENTATION_NAMES, STATUSES,
)


STEPS_SCHEMA = pa.schema(
    [("t", pa.int32()), ("q", pa.list_(pa.float32(), DOF)), ("a", pa.list_(pa.float32(), DOF))]
)
"""One row per control step (docs/rollout_store.md, "steps table")."""

REPS_SCHEMA = pa.schema(
    [("t", pa.int32()), ("mask", pa.string()), ("name", pa.string()), ("values", pa.list_(pa.float32()))]
)
"""One row per (policy query, wrist mask, representation) (docs/rollout_store.md, "reps table")."""

MANIFEST = "manifest.json"
VIDEO_DIR = "videos"
"""``RUN_DIR/videos/<episode_id>.mp4``: optional rollout videos (:mod:`handprior.evaluation.videos`)."""


def video_path(run_dir: str | Path, episode_id: str) -> Path:
    return Path(run_dir) / VIDEO_DIR / f"{episode_id}.mp4"



class StoreError(HandpriorError, ValueError):
    """A malformed or unreadable store, or a field that violates the schema; the message names file or field."""


class StoreLockedError(HandpriorError, RuntimeError):
    """Another live process holds the store's lock."""


def episode_id(policy: str, pose: str, apple_location: str, condition: str, episode_index: int) -> str:
    """Deterministic, filesystem-safe id of episode ``episode_index`` of a cell.

    A readable prefix (characters outside ``[A-Za-z0-9_.-]`` become ``-``) plus 12 hex digits of the SHA-256
    of the exact tuple, so two distinct tuples never share an id even when their prefixes do.
    """
    key = json.dumps([policy, pose, apple_location, condition, int(episode_index)])
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    readable = "_".join(re.sub(r"[^A-Za-z0-9_.-]", "-", str(p))[:40] for p in (policy, pose, apple_location, condition))
    return f"{readable}_{int(episode_index):05d}_{digest}"


class RolloutStore:
    """Writer of one ``RUN_DIR``. Holds the ``.lock`` while open (use as a context manager, or
    :meth:`acquire` / :meth:`release`): a :class:`~handprior.fileio.DirectoryLock`, so a live holder raises
    :class:`StoreLockedError` and a lock file left by a dead process is taken over.
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self._lock = DirectoryLock(self.root)

    # --- lock -------------------------------------------------------------------------------------------------

    def acquire(self) -> None:
        """Create the directories and take the lock (``StoreLockedError`` if another live process holds it)."""
        try:
            for sub in ("episodes", "steps", "reps"):
                (self.root / sub).mkdir(parents=True, exist_ok=True)
            probe = self.root / f".tmp-probe-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            raise StoreError(f"{self.root}: cannot write a rollout store here ({exc.strerror or exc})") from None
        try:
            self._lock.acquire()
        except LockHeldError as exc:
            raise StoreLockedError(f"{exc}; a second writer must wait for it to finish") from None

    def release(self) -> None:
        """Drop the lock if this process holds it."""
        self._lock.release()

    def __enter__(self) -> RolloutStore:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def _require_lock(self) -> None:
        if not self._lock.held:
            raise RuntimeError(f"write to {self.root} without holding its lock: use `with RolloutStore(...)`")

    # --- manifest ---------------------------------------------------------------------------------------------

    def write_manifest(self, manifest: Mapping[str, Any]) -> None:
        """Write ``manifest.json`` atomically (run parameters, policies and provenance, pose-set hash, ...)."""
        self._require_lock()
        fileio.write_json(self.root / MANIFEST, manifest)

    def read_manifest(self) -> dict:
        """The manifest, or ``{}`` when none was written yet."""
        return read_manifest(self.root)

    # --- episodes ---------------------------------------------------------------------------------------------

    def committed_ids(self) -> set[str]:
        """Ids of the committed episodes (those with an ``episodes/<id>.parquet``)."""
        return committed_ids(self.root)

    def commit_episode(
        self,
        episode: Mapping[str, Any],
        steps: Mapping[str, np.ndarray],
        reps: Mapping[str, Sequence] | None = None,
    ) -> str:
        """Commit one finished episode atomically; returns its id.

        Args:
            episode: the episodes-table fields (:data:`EPISODES_SCHEMA`). :data:`REQUIRED_EPISODE_FIELDS` must be
                present; ``episode_id`` is computed (a given one must match); ``n_steps`` defaults to the number
                of steps; other missing fields are null (``error``: empty).
            steps: ``q`` and ``a``, each (n, 28); optional ``t`` (default 0..n−1).
            reps: optional columns ``t`` (k,), ``mask`` (k,), ``name`` (k,), ``values`` (k sequences of floats).

        ``reps`` and ``steps`` are written first, then the episode row; each goes to a temporary file, is
        fsynced and renamed into place, so a reader never sees a half-written file and a killed run leaves at
        most step files that a rerun overwrites.
        """
        self._require_lock()
        step_table = _steps_table(steps)
        row = _episode_row(episode, n_steps=step_table.num_rows)
        eid = row["episode_id"]
        reps_path = self.root / "reps" / f"{eid}.parquet"
        if reps is not None:
            _write_parquet(reps_path, _reps_table(reps))
        else:  # a re-run episode must not keep the representations of the attempt it replaces
            reps_path.unlink(missing_ok=True)
        _write_parquet(self.root / "steps" / f"{eid}.parquet", step_table)
        _write_parquet(self.root / "episodes" / f"{eid}.parquet", pa.Table.from_pylist([row], schema=EPISODES_SCHEMA))
        return eid


# --- reading (no lock needed) ----------------------------------------------------------------------------------


def is_run_dir(path: str | Path) -> bool:
    """Whether ``path`` looks like a RUN_DIR (a manifest or an ``episodes/`` directory)."""
    path = Path(path)
    return (path / MANIFEST).is_file() or (path / "episodes").is_dir()


def manifest_numerics(previous: Mapping[str, Any], now: Numerics) -> dict:
    """The manifest's ``numerics`` (:class:`~handprior.numerics.Numerics` of the process that began the run) and
    ``numerics_resumed`` (the other records of processes that resumed it, empty when all had the same): a run
    resumed on another CPU says so. ``previous``: the manifest so far (``{}`` for a new run)."""
    first = previous.get("numerics") or now.to_json()
    resumed = list(previous.get("numerics_resumed", []))
    if now.to_json() not in (first, *resumed):
        resumed.append(now.to_json())
    return {"numerics": first, "numerics_resumed": resumed}


def read_manifest(root: str | Path) -> dict:
    """``manifest.json`` of ``root``, or ``{}`` when absent; ``StoreError`` naming the file if unreadable."""
    path = Path(root) / MANIFEST
    if not path.exists():
        return {}
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise StoreError(f"{path}: unreadable manifest ({exc})") from None
    if not isinstance(manifest, dict):
        raise StoreError(f"{path}: the manifest must be a JSON object, got {type(manifest).__name__}")
    return manifest


def committed_ids(root: str | Path) -> set[str]:
    """Ids of the committed episodes of ``root``."""
    directory = Path(root) / "episodes"
    if not directory.is_dir():
        return set()
    return {p.stem for p in directory.iterdir() if p.suffix == ".parquet" and not p.name.startswith(".")}


def read_episodes(root: str | Path) -> pa.Table:
    """The episodes table of every committed episode, sorted by ``episode_id`` (:data:`EPISODES_SCHEMA`)."""
    root = Path(root)
    ids = sorted(committed_ids(root))
    if not ids:
        return EPISODES_SCHEMA.empty_table()
    files = [str(root / "episodes" / f"{eid}.parquet") for eid in ids]
    table = _read_files(files, EPISODES_SCHEMA)
    if table.column("episode_id").to_pylist() != ids:
        bad = next(i for i, e in zip(ids, table.column("episode_id").to_pylist()) if i != e)
        raise StoreError(f"{root / 'episodes' / (bad + '.parquet')}: episode_id does not match its file name")
    return table


def read_steps(root: str | Path, episode_ids: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps of ``episode_ids`` as ragged arrays ``(q, a, lengths)``: q, a (N, 28) float32 in that episode
    order, each episode's steps sorted by t, which must run 0..n−1. ``StoreError`` names a missing or
    malformed step file."""
    root = Path(root)
    if not len(episode_ids):
        return np.empty((0, DOF), np.float32), np.empty((0, DOF), np.float32), np.zeros(0, np.int64)
    files = [root / "steps" / f"{eid}.parquet" for eid in episode_ids]
    for path in files:
        if not path.is_file():
            raise StoreError(f"{path}: step file of a committed episode is missing")
    table = _read_files([str(p) for p in files], STEPS_SCHEMA, with_filename=True)
    names = pc.dictionary_encode(table.column("__filename")).combine_chunks()
    file_index = {os.path.abspath(p): i for i, p in enumerate(files)}
    index_of_name = np.array([file_index[os.path.abspath(f)] for f in names.dictionary.to_pylist()], dtype=np.int64)
    episode = index_of_name[names.indices.to_numpy()]
    t = table.column("t").to_numpy()
    order = np.lexsort((t, episode))
    lengths = np.bincount(episode, minlength=len(files))
    expected_t = np.arange(len(t)) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    if not np.array_equal(t[order], expected_t):
        bad = episode[order][t[order] != expected_t][0]
        raise StoreError(f"{files[bad]}: steps must have t = 0..n-1 without gaps or repeats")
    q = _fixed_list_to_numpy(table.column("q"), DOF)[order]
    a = _fixed_list_to_numpy(table.column("a"), DOF)[order]
    return q, a, lengths


def read_reps(root: str | Path, episode_id_: str) -> pa.Table | None:
    """The representations of one episode (:data:`REPS_SCHEMA`), or ``None`` if it recorded none."""
    path = Path(root) / "reps" / f"{episode_id_}.parquet"
    return _read_files([str(path)], REPS_SCHEMA) if path.is_file() else None


# --- internals -------------------------------------------------------------------------------------------------


def _write_parquet(path: Path, table: pa.Table) -> None:
    fileio.atomic_write(path, lambda f: pq.write_table(table, f))


def _episode_row(episode: Mapping[str, Any], n_steps: int) -> dict:
    names = set(EPISODES_SCHEMA.names)
    unknown = sorted(set(episode) - names)
    if unknown:
        raise StoreError(
            f"unknown episode field(s) {', '.join(unknown)}; the schema has {', '.join(EPISODES_SCHEMA.names)}"
        )
    missing = [f for f in REQUIRED_EPISODE_FIELDS if episode.get(f) is None]
    if missing:
        raise StoreError(f"episode row lacks {', '.join(missing)}")
    row = {name: episode.get(name) for name in EPISODES_SCHEMA.names}
    row["error"] = row["error"] or ""
    row["n_steps"] = n_steps if row["n_steps"] is None else int(row["n_steps"])
    row["attempt"] = 1 if row["attempt"] is None else int(row["attempt"])
    eid = episode_id(row["policy"], row["pose"], row["apple_location"], row["condition"], row["episode_index"])
    if row["episode_id"] not in (None, eid):
        raise StoreError(f"episode_id {row['episode_id']!r} differs from the deterministic id {eid!r}")
    row["episode_id"] = eid
    _check_choice(row, "apple_location", APPLE_LOCATIONS)
    _check_choice(row, "status", STATUSES)
    _check_choice(row, "hand", HAND_LABELS)
    _check_choice(row, "hand_mode", HAND_MODES)
    _check_choice(row, "early_end", EARLY_END_REASONS)
    for name, length in (("pose_values", DOF), ("apple_position", 3)):
        if row[name] is not None:
            row[name] = [float(x) for x in np.asarray(row[name], dtype=np.float64).reshape(-1)]
            if len(row[name]) != length:
                raise StoreError(f"episode {eid}: {name} has {len(row[name])} values, expected {length}")
    return row


def _check_choice(row: dict, name: str, choices: Sequence[str]) -> None:
    if row[name] is not None and row[name] not in choices:
        raise StoreError(f"episode field {name} = {row[name]!r} is not one of {', '.join(choices)}")


def _steps_table(steps: Mapping[str, np.ndarray]) -> pa.Table:
    q = np.asarray(steps["q"], dtype=np.float32)
    a = np.asarray(steps["a"], dtype=np.float32)
    if q.ndim != 2 or q.shape[1] != DOF or q.shape != a.shape:
        raise StoreError(f"steps q and a must both be (n, {DOF}); got {q.shape} and {a.shape}")
    t = np.asarray(steps.get("t", np.arange(len(q))), dtype=np.int32)
    if t.shape != (len(q),):
        raise StoreError(f"steps t must have one entry per step ({len(q)}), got shape {t.shape}")
    return pa.table(
        [pa.array(t), _fixed_list(q), _fixed_list(a)],
        schema=STEPS_SCHEMA,
    )


def _reps_table(reps: Mapping[str, Sequence]) -> pa.Table:
    values = [np.asarray(v, dtype=np.float32).reshape(-1) for v in reps["values"]]
    table = pa.table(
        {
            "t": pa.array(np.asarray(reps["t"], dtype=np.int32)),
            "mask": pa.array([str(m) for m in reps["mask"]], pa.string()),
            "name": pa.array([str(n) for n in reps["name"]], pa.string()),
            "values": pa.array(values, type=pa.list_(pa.float32())),
        },
        schema=REPS_SCHEMA,
    )
    for column, choices in (("mask", REPRESENTATION_MASKS), ("name", REPRESENTATION_NAMES)):
        bad = set(table.column(column).to_pylist()) - set(choices)
        if bad:
            raise StoreError(f"reps {column} {sorted(bad)[0]!r} is not one of {', '.join(choices)}")
    return table


def _fixed_list(x: np.ndarray) -> pa.FixedSizeListArray:
    return pa.FixedSizeListArray.from_arrays(pa.array(x.reshape(-1)), x.shape[1])


def _fixed_list_to_numpy(column: pa.ChunkedArray, width: int) -> np.ndarray:
    """A fixed-size list column as an (n, width) array."""
    array = column.combine_chunks()
    return array.flatten().to_numpy(zero_copy_only=False).reshape(-1, width)


def _read_files(files: list[str], schema: pa.Schema, with_filename: bool = False) -> pa.Table:
    """Read parquet files with one schema; ``StoreError`` names a file that cannot be read or does not match."""
    columns = list(schema.names) + (["__filename"] if with_filename else [])
    try:
        return pads.dataset(files, schema=schema, format="parquet").to_table(columns=columns)
    except (pa.ArrowException, OSError) as exc:
        bad = next((f for f in files if not _has_schema(f, schema)), files[0])
        raise StoreError(f"{bad}: unreadable or not the rollout-store schema ({exc})") from None


def _has_schema(path: str, schema: pa.Schema) -> bool:
    try:
        return schema_matches(pq.read_schema(path), schema)
    except (pa.ArrowException, OSError):
        return False


def schema_matches(found: pa.Schema, schema: pa.Schema) -> bool:
    """Whether a file's schema is ``schema``, or an older version of it lacking only :data:`ADDED_EPISODE_FIELDS`."""
    if found.equals(schema):
        return True
    missing = set(schema.names) - set(found.names)
    return missing <= set(ADDED_EPISODE_FIELDS) and found.equals(
        pa.schema([f for f in schema if f.name not in missing])
    )
