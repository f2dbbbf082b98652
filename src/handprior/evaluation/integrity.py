"""Check a rollout store's files and repair it: what a resume trusts, and ``handprior runs check``.

An episode counts as committed only when its files read back with the schema: ``episodes/<id>.parquet`` holds
exactly one row whose ``episode_id`` is its file name, ``steps/<id>.parquet`` exists with ``n_steps`` rows of
the steps schema, and a ``reps/<id>.parquet``, if any, has the reps schema. Step and reps files are checked by
their parquet footer (schema and row count), which a truncated or overwritten file does not survive; commits are
atomic renames, so damage in the middle of a well-formed file is not a failure this program can cause. A resume
reads back only the episodes of its own plan; ``handprior runs check`` reads back all of them.

Repair never deletes: a damaged episode's files, and step or reps files without an episode row (left by a
killed run), are moved to ``RUN_DIR/damaged/<UTC time>/{episodes,steps,reps}/``; the episodes then count as
not run, and the next ``eval`` runs them again.
"""

from __future__ import annotations

import datetime
import os
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from handprior.evaluation.store import (
    EPISODES_SCHEMA,
    REPS_SCHEMA,
    STEPS_SCHEMA,
    schema_matches,
)

DAMAGED = "damaged"
"""Sub-directory of RUN_DIR that damaged and orphaned files are moved into."""
_TABLES = ("episodes", "steps", "reps")


@dataclass
class StoreCheck:
    """What :func:`check_store` found.

    Attributes:
        valid: id → status of every episode whose files read back with the schema.
        attempts: id → attempt number of the valid episodes (1 for stores written before attempts were kept).
        damaged: id → what is wrong with that committed episode's files.
        orphaned: files (paths) of step or reps tables without an episode row.
        moved_to: where damaged and orphaned files were moved, or ``None`` when nothing was moved.
    """

    valid: dict[str, str] = field(default_factory=dict)
    attempts: dict[str, int] = field(default_factory=dict)
    damaged: dict[str, str] = field(default_factory=dict)
    orphaned: list[Path] = field(default_factory=list)
    moved_to: Path | None = None

    @property
    def healthy(self) -> bool:
        return not self.damaged and not self.orphaned


def check_store(root: str | Path, repair: bool = False, episodes: Collection[str] | None = None) -> StoreCheck:
    """Check every file of ``root``; with ``repair``, move damaged and orphaned files aside (the caller must
    hold the store's lock).

    ``episodes``: read back only these committed episodes (a resume needs only its plan's: reading a file costs
    about 1.7 ms, and the demo's study store holds 5,400 episodes when its last probes start); orphans are still
    found in the whole store, by file name."""
    root = Path(root)
    check = StoreCheck()
    names = {table: _parquet_stems(root / table) for table in _TABLES}
    checked = names["episodes"] if episodes is None else names["episodes"] & set(episodes)
    for eid in sorted(checked):
        problem, status, attempt = _check_episode(root, eid, eid in names["reps"])
        if problem:
            check.damaged[eid] = problem
        else:
            check.valid[eid] = status
            check.attempts[eid] = attempt
    for table in ("steps", "reps"):
        check.orphaned += [root / table / f"{eid}.parquet" for eid in sorted(names[table] - names["episodes"])]
    if repair and not check.healthy:
        check.moved_to = _move_aside(root, check)
    return check


def _parquet_stems(directory: Path) -> set[str]:
    if not directory.is_dir():
        return set()
    return {p.stem for p in directory.iterdir() if p.suffix == ".parquet" and not p.name.startswith(".")}


_ROW_FIELDS = ("episode_id", "status", "n_steps", "attempt")
"""The episode-row fields a check needs (read alone: a resume checks thousands of files)."""


def _check_episode(root: Path, eid: str, has_reps: bool) -> tuple[str, str, int]:
    """``(problem, status, attempt)``; ``problem`` is empty when the episode's files are sound."""
    path = root / "episodes" / f"{eid}.parquet"
    try:
        file = pq.ParquetFile(path)
        if not schema_matches(file.schema_arrow, EPISODES_SCHEMA):
            return f"{path}: not the episodes schema", "", 0
        if file.metadata.num_rows != 1:
            return f"{path}: {file.metadata.num_rows} rows, expected 1", "", 0
        row = file.read(columns=[f for f in _ROW_FIELDS if f in file.schema_arrow.names]).to_pylist()[0]
    except (pa.ArrowException, OSError) as exc:
        return f"{path}: unreadable ({exc})", "", 0
    if row["episode_id"] != eid:
        return f"{path}: episode_id {row['episode_id']!r} does not match the file name", "", 0
    problem = _check_footer(root / "steps" / f"{eid}.parquet", STEPS_SCHEMA, row["n_steps"])
    if not problem and has_reps:
        problem = _check_footer(root / "reps" / f"{eid}.parquet", REPS_SCHEMA, None)
    return problem, row["status"], row.get("attempt") or 1


def _check_footer(path: Path, schema: pa.Schema, rows: int | None) -> str:
    if not path.is_file():
        return f"{path}: missing"
    try:
        metadata = pq.read_metadata(path)
        found = metadata.schema.to_arrow_schema()
    except (pa.ArrowException, OSError) as exc:
        return f"{path}: unreadable ({exc})"
    if not found.equals(schema):
        return f"{path}: not the {path.parent.name} schema"
    if rows is not None and metadata.num_rows != rows:
        return f"{path}: {metadata.num_rows} rows, the episode row says n_steps = {rows}"
    return ""


def _move_aside(root: Path, check: StoreCheck) -> Path:
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")
    target = root / DAMAGED / stamp
    files = [root / table / f"{eid}.parquet" for eid in check.damaged for table in _TABLES] + check.orphaned
    for path in files:
        if path.exists():
            destination = target / path.parent.name / path.name
            destination.parent.mkdir(parents=True, exist_ok=True)
            os.replace(path, destination)
    return target
