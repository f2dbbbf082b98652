"""Rollout videos (``eval --record-video K``): capture what the policy saw, keep the episodes worth watching.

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

import os
import tempfile
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from handprior import CONTROL_HZ
from handprior.data.video import encode_video
from handprior.evaluation.grid import EpisodeTask
from handprior.evaluation.rollout import EpisodeResult, RolloutSettings, run_episode
from handprior.evaluation.store import _atomic_write
from handprior.metrics.handprior_score import (
    DEFAULT_LAM,
    DEFAULT_T0,
    DEFAULT_WINDOW,
    hand_prior_score,
    relative_action,
    rms_magnitude,
)

VIDEO_DIR = "videos"
"""``RUN_DIR/videos/<episode_id>.mp4``."""
BANNER_PX = 20
"""Height of the text banner above the tiled cameras, pixels."""
CRF = 26
"""x264 quality of rollout videos: watchable, ~3× smaller than the datasets' near-lossless setting."""
NO_FRAMES_STATUSES = ("infeasible_pose",)
"""Statuses whose episodes never rendered a frame."""


def video_path(run_dir: str | Path, episode_id: str) -> Path:
    return Path(run_dir) / VIDEO_DIR / f"{episode_id}.mp4"


def is_candidate(row: Mapping[str, Any], per_cell: int) -> bool:
    """Whether the episode of ``row`` (an episodes-table row) may be selected: see the module docstring."""
    if row["status"] in NO_FRAMES_STATUSES:
        return False
    return row["episode_index"] < per_cell or bool(row.get("wrong_hand")) or failure_kind(row) is not None


def failure_kind(row: Mapping[str, Any]) -> str | None:
    """The failure an episode shows: its fault status, its furthest stage when it failed, or ``None``."""
    if row["status"] != "ok":
        return row["status"]
    return None if row.get("success") else row.get("stage")


@dataclass
class EpisodeRecorder:
    """Buffers one episode's policy frames and stages (one recorder per worker, reused across episodes).

    Attributes:
        cameras: the cameras to tile, left to right.
        joint_range: (28,) upper − lower joint limits, radians: the running H's σ.
        steps_per_query: control steps between two frames.
    """

    cameras: tuple[str, ...]
    joint_range: np.ndarray
    steps_per_query: int
    frames: list[tuple[int, np.ndarray]] = field(default_factory=list)
    stages: list[str] = field(default_factory=list)

    def start(self) -> None:
        self.frames.clear()
        self.stages.clear()

    def observe(self, t: int, observation: Mapping[str, Any]) -> None:
        """The observation of a policy query at control step ``t``."""
        pixels = observation.get("pixels") or {}
        shown = [pixels[c] for c in self.cameras if c in pixels]
        if shown:
            self.frames.append((t, np.concatenate(shown, axis=1)))

    def step(self, info: Mapping[str, Any]) -> None:
        """The env's ``info`` after a control step."""
        self.stages.append(str(info.get("stage", "")))

    def finish(self, row: Mapping[str, Any], steps: Mapping[str, np.ndarray], per_cell: int) -> bytes | None:
        """The episode's MP4 if it is a candidate, else ``None``; the buffer is dropped either way."""
        try:
            if not self.frames or not is_candidate(row, per_cell):
                return None
            return self._encode(np.asarray(steps["q"]), np.asarray(steps["a"]))
        finally:
            self.start()

    def _encode(self, q: np.ndarray, a: np.ndarray) -> bytes:
        h = running_h(q, a, self.joint_range)
        font = ImageFont.load_default()
        frames = []
        for t, tiles in self.frames:
            stage = self.stages[t - 1] if 0 < t <= len(self.stages) else (self.stages[0] if self.stages else "")
            value = h[min(t, len(h) - 1)] if len(h) else np.nan
            text = f"t {t / CONTROL_HZ:5.2f} s   stage {stage or '-'}   H(t) {value:+.2f}" if np.isfinite(value) \
                else f"t {t / CONTROL_HZ:5.2f} s   stage {stage or '-'}   H(t) -"
            frames.append(_banner(tiles, text, font))
        # The bytes go back to the store's process (a Ray worker may run on another machine than the store).
        tmp = Path(tempfile.gettempdir()) / f"handprior-video-{os.getpid()}.mp4"
        try:
            encode_video(tmp, frames, CONTROL_HZ / self.steps_per_query, crf=CRF)
            return tmp.read_bytes()
        finally:
            tmp.unlink(missing_ok=True)


def run_recorded_episode(task: EpisodeTask, policy, env, settings: RolloutSettings, per_cell: int) -> EpisodeResult:
    """:func:`~handprior.evaluation.rollout.run_episode` with a recorder: the result carries the episode's MP4
    in ``extra["video"]`` when it is a candidate."""
    embodiment = env.embodiment
    recorder = EpisodeRecorder(settings.cameras, embodiment.upper - embodiment.lower, settings.steps_per_query)
    result = run_episode(task, policy, env, settings, recorder)
    video = recorder.finish(result.row, result.steps, per_cell)
    if video is not None:
        result.extra["video"] = video
    return result


def running_h(q: np.ndarray, a: np.ndarray, joint_range: np.ndarray) -> np.ndarray:
    """H(t) for every step t (σ = ``joint_range``): H over the window steps t0 … min(t, t0+T−1); NaN before t0."""
    if not len(q):
        return np.empty(0)
    magnitude = rms_magnitude(relative_action(q, a), joint_range)
    per_step = magnitude[:, :, 0] + DEFAULT_LAM * magnitude[:, :, 1]  # (n, side)
    in_window = (np.arange(len(q)) >= DEFAULT_T0) & (np.arange(len(q)) < DEFAULT_T0 + DEFAULT_WINDOW)
    totals = np.cumsum(per_step * in_window[:, None], axis=0)
    counts = np.cumsum(in_window)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        return hand_prior_score(totals / counts)


def _banner(tiles: np.ndarray, text: str, font) -> np.ndarray:
    height, width = tiles.shape[:2]
    canvas = Image.new("RGB", (width + width % 2, height + BANNER_PX + height % 2), (20, 24, 32))
    canvas.paste(Image.fromarray(tiles), (0, BANNER_PX))
    ImageDraw.Draw(canvas).text((4, 4), text, fill=(240, 240, 240), font=font)
    return np.asarray(canvas)


def commit_video(run_dir: str | Path, episode_id: str, extra: Mapping[str, Any]) -> None:
    """Write the episode's video (``extra["video"]``, from :meth:`EpisodeRecorder.finish`), if any, atomically;
    call it before the store commits the episode row."""
    if extra.get("video"):
        path = video_path(run_dir, episode_id)
        path.parent.mkdir(parents=True, exist_ok=True)
        _atomic_write(path, lambda f: f.write(extra["video"]))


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
