"""The report's drill-down: click a heatmap cell (policy, pose) and its episodes open, with their videos.

Every cell of the success, H_prior/H_target and behaviour heatmaps links to a panel (``#cell-…``,
:func:`handprior.report.html.cell_anchor`) that lists the cell's episodes of every condition: apple location,
episode index, seed, status, furthest stage, hand, wrong hand, success, the episode's H (the report's pooled σ),
a small plot of the left and right side activity over the decision window, and the rollout video where the
run recorded one (``eval --record-video K``).

One file or a folder. Videos are embedded as base64 while all of them together are at most
:data:`EMBED_LIMIT_BYTES`: the report then stays one self-contained file. Above that, they are copied into a
folder ``<report name>_videos/`` beside the page and referenced relatively (move the two together), because
base64 adds a third and a browser parses and holds the whole page: a page of hundreds of megabytes opens
slowly or not at all, while separate files load only when their cell is opened.
"""

from __future__ import annotations

import shutil
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import quote

import numpy as np

from handprior.evaluation.episode_record import EpisodeRecord
from handprior.evaluation.store import read_steps, video_path
from handprior.metrics.handprior_score import relative_action, rms_magnitude
from handprior.report import html
from handprior.vocabulary import OK

if TYPE_CHECKING:
    from handprior.report.context import Context

EMBED_LIMIT_BYTES = 25_000_000
"""Videos up to this total size (bytes) are embedded; larger sets go to a folder beside the page."""
PLOT_WIDTH, PLOT_HEIGHT, PLOT_POINTS = 120, 28, 60
"""The activity plot: SVG size in CSS pixels and at most this many points per side."""
SIDE_COLOURS = ("#1f77b4", "#d62728")
"""Left, right."""
NO_VIDEOS = ("No episode videos were recorded (no RUN_DIR has videos/<episode_id>.mp4; record them with "
             "`handprior eval --record-video K`).")
COLUMNS = ("condition", "apple", "#", "seed", "status", "stage", "hand", "wrong hand", "success", "H",
           "activity L / R", "video")


@dataclass(frozen=True)
class DrillEpisode:
    """One episode of a panel: its episode record, H, per-step side activity and video file."""

    record: EpisodeRecord
    h: float
    activity: np.ndarray | None
    video: Path | None


def section(c: Context) -> html.Section:
    """The ``videos`` section: one hidden panel per heatmap cell, opened by a click on the cell."""
    title = "Episodes per cell and their videos"
    cells = _episodes(c)
    videos = [e.video for episodes in cells.values() for e in episodes if e.video is not None]
    total = sum(v.stat().st_size for v in videos)
    embed = total <= EMBED_LIMIT_BYTES
    folder = None if embed or c.out is None else c.out.with_name(c.out.stem + "_videos")
    body = html.paragraph("Click a cell of the success, H_prior / H_target or behaviour heatmaps to open its "
                          "episodes here (every condition). H: the episode's HandPriorScore with the report's "
                          "pooled σ; activity: A_L (blue) and A_R (red) per step of the decision window, on one "
                          "scale per cell.", "note")
    if videos:
        where = "embedded in this file" if embed else f"in the folder {folder.name}/ beside this file"
        body += html.paragraph(f"{len(videos)} recorded videos, {total / 1e6:.1f} MB, {where} (embedded up to "
                               f"{EMBED_LIMIT_BYTES / 1e6:.0f} MB in all).", "note")
    else:
        body += html.missing(NO_VIDEOS)
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
    for (policy, pose), episodes in cells.items():
        body += _panel(policy, pose, episodes, folder)
    data = {
        **({} if videos else {"note": NO_VIDEOS}),
        "videos": {"count": len(videos), "bytes": total, "embedded": embed,
                   "folder": None if folder is None else str(folder)},
        "cells": [{"policy": policy, "pose": pose, "anchor": html.cell_anchor(policy, pose),
                   "episodes": [{**{k: getattr(e.record, k) for k in ("episode_id", "condition", "apple_location",
                                                          "episode_index", "seed", "status", "stage", "hand",
                                                          "wrong_hand", "success")},
                                 "h": e.h, "video": None if e.video is None else e.video.name} for e in episodes]}
                  for (policy, pose), episodes in cells.items()],
    }
    return html.Section("videos", title, body, data, available=bool(videos))


def _episodes(c: Context) -> dict[tuple[str, str], list[DrillEpisode]]:
    """Every run episode by (policy, pose), in condition, apple location and episode order."""
    labels, scores = c.result.labels, c.result.scores
    h_of = {key: float(h) for key, h in zip(zip(labels.policy, labels.pose, labels.condition, labels.apple_location,
                                                 labels.episode_index.tolist()), scores.h)}
    cells: dict[tuple[str, str], list[DrillEpisode]] = defaultdict(list)
    for run in c.runs:
        activity = _window_activity(c, run.path, [e.episode_id for e in run.episodes if e.status == OK])
        for e in sorted(run.episodes, key=lambda e: (e.condition, e.apple_location, e.episode_index)):
            key = (e.policy, e.pose, e.condition, e.apple_location, e.episode_index)
            path = video_path(run.path, e.episode_id)
            cells[(e.policy, e.pose)].append(DrillEpisode(
                e, h_of.get(key, float("nan")), activity.get(e.episode_id), path if path.is_file() else None))
    return dict(sorted(cells.items()))


def _window_activity(c: Context, run_path: Path, episode_ids: list[str]) -> dict[str, np.ndarray]:
    """Per episode, (n, 2) side activity M^arm + λ M^hand of its decision-window steps under the report's σ."""
    if not episode_ids:
        return {}
    p = c.result.params
    q, a, lengths = read_steps(run_path, episode_ids)
    magnitude = rms_magnitude(relative_action(q, a), c.result.sigma, p.eps)
    per_step = magnitude[:, :, 0] + p.lam * magnitude[:, :, 1]
    starts = np.cumsum(lengths) - lengths
    return {eid: per_step[start + p.t0: start + min(n, p.t0 + p.window)]
            for eid, start, n in zip(episode_ids, starts, lengths)}


def _panel(policy: str, pose: str, episodes: list[DrillEpisode], folder: Path | None) -> str:
    scale = max((float(e.activity.max()) for e in episodes if e.activity is not None and len(e.activity)),
                default=1.0)
    rows = []
    for e in episodes:
        r = e.record
        cells = [r.condition, r.apple_location, str(r.episode_index), str(r.seed), r.status,
                 r.stage or "—", r.hand or "—", _yes_no(r.wrong_hand), _yes_no(r.success),
                 "—" if not np.isfinite(e.h) else f"{e.h:+.2f}"]
        row = "".join(f"<td>{html.escape(text)}</td>" for text in cells)
        row += f"<td>{_activity_svg(e.activity, scale)}</td><td>{_video(e, folder)}</td>"
        rows.append(f"<tr>{row}</tr>")
    head = "".join(f"<th>{html.escape(name)}</th>" for name in COLUMNS)
    return (f'<div class="drill" id="{html.cell_anchor(policy, pose)}">{html.heading(f"{policy} · {pose}")}'
            f'<div class="scroll"><table><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table>'
            f"</div></div>")


def _yes_no(value) -> str:
    return "—" if value is None else "yes" if value else "no"


def _activity_svg(activity: np.ndarray | None, scale: float) -> str:
    """A_L and A_R over the window as two polylines (time left to right, 0 at the bottom)."""
    if activity is None or len(activity) < 2:
        return "—"
    index = np.unique(np.linspace(0, len(activity) - 1, min(PLOT_POINTS, len(activity))).round().astype(int))
    x = index / (len(activity) - 1) * PLOT_WIDTH
    lines = []
    for side, colour in enumerate(SIDE_COLOURS):
        y = PLOT_HEIGHT - 1 - activity[index, side] / (scale or 1.0) * (PLOT_HEIGHT - 2)
        points = " ".join(f"{xi:.1f},{yi:.1f}" for xi, yi in zip(x, y))
        lines.append(f'<polyline fill="none" stroke="{colour}" stroke-width="1.2" points="{points}"/>')
    return (f'<svg class="activity" width="{PLOT_WIDTH}" height="{PLOT_HEIGHT}" role="img" '
            f'aria-label="left and right activity">{"".join(lines)}</svg>')


def _video(e: DrillEpisode, folder: Path | None) -> str:
    if e.video is None:
        return "—"
    caption = f"apple {e.record.apple_location} · #{e.record.episode_index} · {e.record.stage or e.record.status}"
    if folder is None:
        return html.video(e.video.read_bytes(), caption, preload="none")
    shutil.copy2(e.video, folder / e.video.name)
    return html.video(f"{quote(folder.name)}/{quote(e.video.name)}", caption, preload="none")
