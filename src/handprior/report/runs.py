"""What the report reads from its PATHs besides the metrics' arrays: manifests, episode stages and statuses,
representation rows and episode videos (``RUN_DIR/videos/<episode_id>.mp4``).

The metrics' arrays come from :func:`handprior.cli.metrics.load_sources`, like ``handprior metrics``; a LeRobot
dataset PATH contributes to those and has none of what this module reads.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from handprior.evaluation.store import CONDITION_NONE, is_run_dir, read_episodes, read_manifest, read_reps

VIDEO_DIR = "videos"
EPISODE_COLUMNS = ("episode_id", "policy", "pose", "condition", "apple_location", "episode_index", "status", "stage",
                   "error")


@dataclass(frozen=True)
class RunRecords:
    """One PATH: its manifest (``{}`` when it has none) and one dict per committed episode
    (:data:`EPISODE_COLUMNS`); both empty for a dataset."""

    path: Path
    is_run: bool
    manifest: dict
    episodes: list[dict]


@dataclass(frozen=True)
class EpisodeRepresentations:
    """The reps rows of one baseline episode: ``t``, ``mask``, ``name`` (n,) and ``values`` (n flat arrays)."""

    policy: str
    pose: str
    apple_location: str
    t: np.ndarray
    mask: np.ndarray
    name: np.ndarray
    values: list[np.ndarray]


@dataclass(frozen=True)
class EpisodeVideo:
    path: Path
    episode: dict


def read_runs(paths: list[Path]) -> list[RunRecords]:
    """Manifest and episode rows of every PATH (datasets: empty)."""
    records = []
    for path in paths:
        if is_run_dir(path):
            table = read_episodes(path).select(list(EPISODE_COLUMNS)).to_pylist()
            records.append(RunRecords(path, True, read_manifest(path), table))
        else:
            records.append(RunRecords(path, False, {}, []))
    return records


def baseline_episodes(runs: list[RunRecords]):
    """``(run, episode)`` for every ok full-observation episode (the ones that may carry representations)."""
    for run in runs:
        for episode in run.episodes:
            if episode["status"] == "ok" and episode["condition"] == CONDITION_NONE:
                yield run, episode


def read_representations(runs: list[RunRecords]) -> list[EpisodeRepresentations]:
    """The representation rows of every baseline episode that stored some."""
    out = []
    for run, episode in baseline_episodes(runs):
        table = read_reps(run.path, episode["episode_id"])
        if table is None or not table.num_rows:
            continue
        out.append(
            EpisodeRepresentations(
                policy=episode["policy"],
                pose=episode["pose"],
                apple_location=episode["apple_location"],
                t=table.column("t").to_numpy(),
                mask=np.asarray(table.column("mask").to_pylist()),
                name=np.asarray(table.column("name").to_pylist()),
                values=[np.asarray(v, dtype=np.float32) for v in table.column("values").to_pylist()],
            )
        )
    return out


def find_videos(runs: list[RunRecords], per_cell: int, limit: int) -> tuple[list[EpisodeVideo], int]:
    """Up to ``per_cell`` videos per (policy, pose, condition), ``limit`` in all, in episode order; and how many
    videos the runs hold."""
    by_cell: dict[tuple, list[EpisodeVideo]] = defaultdict(list)
    total = 0
    for run in runs:
        for episode in sorted(run.episodes, key=lambda e: (e["policy"], e["pose"], e["condition"], e["episode_index"],
                                                           e["apple_location"])):
            path = run.path / VIDEO_DIR / f"{episode['episode_id']}.mp4"
            if path.is_file():
                total += 1
                by_cell[(episode["policy"], episode["pose"], episode["condition"])].append(EpisodeVideo(path, episode))
    chosen = [video for cell in sorted(by_cell) for video in by_cell[cell][:per_cell]]
    return chosen[:limit], total
