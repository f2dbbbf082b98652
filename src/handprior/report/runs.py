"""What the report reads from its runs besides the metrics' arrays: representation rows (videos:
:mod:`handprior.report.drilldown`).

The metrics' arrays and the runs' manifests and episode rows (:class:`~handprior.sources.RunRecords`) come from
:func:`handprior.sources.load_sources`, as for ``handprior metrics``; a LeRobot dataset PATH contributes to those
and has none of what this module reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handprior.evaluation.store import read_reps
from handprior.sources import RunRecords
from handprior.vocabulary import NO_CONDITION, OK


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




def baseline_episodes(runs: list[RunRecords]):
    """``(run, episode)`` for every ok full-observation episode (the ones that may carry representations)."""
    for run in runs:
        for episode in run.episodes:
            if episode.status == OK and episode.condition == NO_CONDITION:
                yield run, episode


def read_representations(runs: list[RunRecords]) -> list[EpisodeRepresentations]:
    """The representation rows of every baseline episode that stored some."""
    out = []
    for run, episode in baseline_episodes(runs):
        table = read_reps(run.path, episode.episode_id)
        if table is None or not table.num_rows:
            continue
        out.append(
            EpisodeRepresentations(
                policy=episode.policy,
                pose=episode.pose,
                apple_location=episode.apple_location,
                t=table.column("t").to_numpy(),
                mask=np.asarray(table.column("mask").to_pylist()),
                name=np.asarray(table.column("name").to_pylist()),
                values=[np.asarray(v, dtype=np.float32) for v in table.column("values").to_pylist()],
            )
        )
    return out
