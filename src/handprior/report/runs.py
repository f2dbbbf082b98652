"""What the report reads from its runs besides the metrics' arrays: representation rows and episode videos
(``RUN_DIR/videos/<episode_id>.mp4``).

The metrics' arrays and the runs' manifests and episode rows (:class:`~handprior.sources.RunRecords`) come from
:func:`handprior.sources.load_sources`, as for ``handprior metrics``; a LeRobot dataset PATH contributes to those
and has none of what this module reads.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from handprior.evaluation.store import read_reps
from handprior.sources import RunRecords
from handprior.vocabulary import NO_CONDITION

VIDEO_DIR = "videos"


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


def baseline_episodes(runs: list[RunRecords]):
    """``(run, episode)`` for every ok full-observation episode (the ones that may carry representations)."""
    for run in runs:
        for episode in run.episodes:
            if episode["status"] == "ok" and episode["condition"] == NO_CONDITION:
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
