"""The rollout store's episode record: one typed declaration from which the store's episodes schema and the fields
a commit must carry derive, and the record :mod:`handprior.sources` hands the report per committed episode
(docs/rollout_store.md, "episodes table").

A field's metadata says its Arrow type, whether :meth:`~handprior.evaluation.store.RolloutStore.commit_episode`
requires it, and whether it was added after the schema's first version. Adding a column means adding one field
here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import pyarrow as pa

from handprior.embodiment import DOF


def _column(arrow: pa.DataType, required: bool = False, added: bool = False):
    """A record field: its Arrow type, whether a commit needs it, and whether it was added after the schema's first
    version (an older store lacks it and reads it as null)."""
    return field(metadata={"arrow": arrow, "required": required, "added": added})


@dataclass(frozen=True)
class EpisodeRecord:
    """One committed episode (a row of ``RUN_DIR/episodes/``); ``None`` where a field was not recorded."""

    episode_id: str = _column(pa.string())
    policy: str = _column(pa.string(), required=True)
    pose: str = _column(pa.string(), required=True)
    pose_values: list[float] = _column(pa.list_(pa.float64(), DOF), required=True)
    apple_location: str = _column(pa.string(), required=True)
    condition: str = _column(pa.string(), required=True)
    full_observation: bool = _column(pa.bool_(), required=True)
    episode_index: int = _column(pa.int64(), required=True)
    seed: int = _column(pa.int64(), required=True)
    apple_position: list[float] | None = _column(pa.list_(pa.float64(), 3))
    success: bool | None = _column(pa.bool_())
    stage: str | None = _column(pa.string())
    hand: str | None = _column(pa.string())
    wrong_hand: bool | None = _column(pa.bool_())
    bimanual_indecision: bool | None = _column(pa.bool_())
    status: str = _column(pa.string(), required=True)
    error: str | None = _column(pa.string())
    n_steps: int | None = _column(pa.int64())
    control_hz: float | None = _column(pa.float64())
    wall_time_s: float | None = _column(pa.float64())
    policy_time_s: float | None = _column(pa.float64())
    attempt: int | None = _column(pa.int64(), added=True)  # null: 1
    hand_mode: str | None = _column(pa.string(), added=True)  # null: unknown (run before the early hand mode)
    early_end: str | None = _column(pa.string(), added=True)  # null: ran to its end (or run before early ends)
    steps_saved: int | None = _column(pa.int64(), added=True)  # null: run before early ends


EPISODES_SCHEMA = pa.schema([(f.name, f.metadata["arrow"]) for f in fields(EpisodeRecord)])
"""One row per committed episode, in the record's field order."""
REQUIRED_EPISODE_FIELDS = tuple(f.name for f in fields(EpisodeRecord) if f.metadata["required"])
"""Fields a commit needs; the others may be omitted (stored as null, ``error`` as "")."""
ADDED_EPISODE_FIELDS = tuple(f.name for f in fields(EpisodeRecord) if f.metadata["added"])
"""Columns added after the first version of the schema, in the order they were added: an older store lacks them
and reads them as null (``attempt`` null means 1; ``hand_mode`` null means unknown: the episode was run before the
early hand mode was recorded; ``early_end`` null means the episode was not ended early, and ``steps_saved`` null
that it was run before episodes could be)."""
