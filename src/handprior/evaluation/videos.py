"""Rollout videos (``eval --record-video K``): which episodes keep a video, and where it is stored.

The recorder that captures and draws the frames is passed in (:class:`Recording`; the one ``eval`` uses is
:class:`handprior.rollout_video.RolloutVideo`, which needs the video codec and the HandPriorScore, parts that
evaluation does not import).

Capture. Whether an episode is worth a video (a failure, a wrong hand) is known only when it ends, so every
episode of a recording run is captured: :class:`EpisodeRecorder` buffers, in the worker, the camera frames the
policy received at its queries (no extra rendering: the video shows exactly the policy's input, at
``CONTROL_HZ / steps_per_query`` frames per second) and the stage after every step. When the episode ends,
:func:`finish` encodes it only if it is a candidate (:func:`is_candidate`) and drops the buffer otherwise
(≈ 38 frames × 3 cameras × 128² × 3 B ≈ 5.6 MB per 15 s episode at most).

Frame. The cameras side by side (in the run's camera order) under a banner with the time, the furthest stage
reached so far and the running HandPriorScore H(t), on the *joint-range scale*: σ_j = upper_j − lower_j, a
fixed per-joint scale the worker knows before any pool exists (H is invariant to scaling σ as a whole, not
per joint, so H(t) differs from the report's pooled-σ H; the report's drill-down shows the pooled-σ H).
H(t) averages the window steps up to t and stays at H^(T) after the window ends.

Selection, deterministic for a run's grid cell (policy, pose, apple location, condition): the episodes with
``episode_index < K``, every wrong-hand episode, and the first episode (lowest index) of every failure stage
and every fault status. The worker encodes every candidate; after the run, :func:`prune_videos` deletes the
failure examples that a lower-index episode of the same kind already shows. Both steps depend only on the
committed episodes, so a resumed or extended run ends with the videos a single run would have.

Storage (docs/rollout_store.md, "videos"): ``RUN_DIR/videos/<episode_id>.mp4``, committed by the store's
parent process atomically *before* the episode row, which stays the commit marker.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any, Mapping, Protocol

from handprior import fileio
from handprior.evaluation.rollout import RolloutSettings
from handprior.vocabulary import INFEASIBLE_POSE, OK

NO_FRAMES_STATUSES = (INFEASIBLE_POSE,)
"""Statuses whose episodes never rendered a frame."""


class EpisodeObserver(Protocol):
    """Sees every policy query's observation and every step's info of one episode (an :class:`~handprior.evaluation.rollout.Episode`'s observer)."""

    def observe(self, t: int, observation: Mapping[str, Any]) -> None: ...

    def step(self, info: Mapping[str, Any]) -> None: ...

    def finish(self, row: Mapping[str, Any], steps: Mapping[str, Any], per_cell: int) -> bytes | None: ...


class Recording(Protocol):
    """What ``eval --record-video K`` passes to the runner (picklable: it travels to the workers)."""

    per_cell: int
    """K: episodes per cell kept besides the failure and wrong-hand examples."""

    def recorder(self, env, settings: RolloutSettings) -> EpisodeObserver: ...


def is_candidate(row: Mapping[str, Any], per_cell: int) -> bool:
    """Whether the episode of ``row`` (an episodes-table row) may be selected: see the module docstring."""
    if row["status"] in NO_FRAMES_STATUSES:
        return False
    return row["episode_index"] < per_cell or bool(row.get("wrong_hand")) or failure_kind(row) is not None


def failure_kind(row: Mapping[str, Any]) -> str | None:
    """The failure an episode shows: its fault status, its furthest stage when it failed, or ``None``."""
    if row["status"] != OK:
        return row["status"]
    return None if row.get("success") else row.get("stage")


def commit_video(run_dir: str | Path, episode_id: str, extra: Mapping[str, Any]) -> None:
    """Write the episode's video (``extra["video"]``, from :meth:`EpisodeRecorder.finish`), if any, atomically;
    call it before the store commits the episode row."""
    from handprior.evaluation.store import video_path  # the driver's: workers import this module without pyarrow

    if extra.get("video"):
        path = video_path(run_dir, episode_id)
        path.parent.mkdir(parents=True, exist_ok=True)
        fileio.write_bytes(path, extra["video"])


def selected(rows: list[Mapping[str, Any]], per_cell: int) -> set[str]:
    """Episode ids whose videos a run keeps (module docstring), from its committed episode rows."""
    keep: set[str] = set()
    first: dict[tuple, tuple[int, str]] = {}
    for row in rows:
        if not is_candidate(row, per_cell):
            continue
        if row["episode_index"] < per_cell or row.get("wrong_hand"):
            keep.add(row["episode_id"])
        kind = failure_kind(row)
        if kind is not None:
            key = (row["policy"], row["pose"], row["apple_location"], row["condition"], kind)
            candidate = (row["episode_index"], row["episode_id"])
            first[key] = min(first.get(key, candidate), candidate)
    keep.update(episode_id for _, episode_id in first.values())
    return keep


def prune_videos(run_dir: str | Path, rows: list[Mapping[str, Any]], per_cell: int) -> dict[str, int]:
    """Delete the recorded videos that :func:`selected` does not keep; returns counts ``kept`` and ``deleted``."""
    from handprior.evaluation.store import VIDEO_DIR  # the driver's: workers import this module without pyarrow

    directory = Path(run_dir) / VIDEO_DIR
    keep = selected(rows, per_cell)
    counts: dict[str, int] = defaultdict(int)
    for path in sorted(directory.glob("*.mp4")) if directory.is_dir() else []:
        if path.stem in keep:
            counts["kept"] += 1
        else:
            path.unlink()
            counts["deleted"] += 1
    return dict(counts)
