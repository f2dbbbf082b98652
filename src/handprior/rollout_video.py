"""The rollout video of one episode: the cameras the policy saw, tiled, under a banner with the time, the
furthest stage reached and the running HandPriorScore (``eval --record-video K``).

Capture. Whether an episode is worth a video (a failure, a wrong hand) is known only when it ends, so every
episode of a recording run is captured: :class:`EpisodeRecorder` buffers, in the worker, the camera frames the
policy received at its queries (no extra rendering: the video shows exactly the policy's input, at
``CONTROL_HZ / steps_per_query`` frames per second) and the stage after every step. When the episode ends,
:meth:`EpisodeRecorder.finish` encodes it only if it is a candidate
(:func:`handprior.evaluation.videos.is_candidate`) and drops the buffer otherwise (≈ 38 frames × 3 cameras ×
128² × 3 B ≈ 5.6 MB per 15 s episode at most).

Frame. The cameras side by side (in the run's camera order) under a banner with the time, the furthest stage
reached so far and the running HandPriorScore H(t), on the *joint-range scale*: σ_j = upper_j − lower_j, a
fixed per-joint scale the worker knows before any pool exists (H is invariant to scaling σ as a whole, not
per joint, so H(t) differs from the report's pooled-σ H; the report's drill-down shows the pooled-σ H).
H(t) averages the window steps up to t and stays at H^(T) after the window ends; the window, t0 and λ are the
report's defaults (:class:`~handprior.metrics.cells.MetricParams` at the simulator's rate).

Selection and storage: :mod:`handprior.evaluation.videos`.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from handprior import CONTROL_HZ
from handprior.data.video import encode_video
from handprior.evaluation.videos import is_candidate
from handprior.metrics.cells import MetricParams
from handprior.metrics.handprior_score import hand_prior_score, relative_action, rms_magnitude

BANNER_PX = 20
"""Height of the text banner above the tiled cameras, pixels."""
CRF = 26
"""x264 quality of rollout videos: watchable, ~3× smaller than the datasets' near-lossless setting."""


@dataclass(frozen=True)
class RolloutVideo:
    """``eval --record-video K``: the :class:`handprior.evaluation.videos.Recording` the runner is given."""

    per_cell: int
    params: MetricParams = MetricParams()

    def recorder(self, env, settings) -> EpisodeRecorder:
        embodiment = env.embodiment
        return EpisodeRecorder(settings.cameras, embodiment.upper - embodiment.lower, settings.steps_per_query,
                               self.params)


@dataclass
class EpisodeRecorder:
    """Buffers one episode's policy frames and stages (one recorder per worker, reused across episodes).

    Attributes:
        cameras: the cameras to tile, left to right.
        joint_range: (28,) upper − lower joint limits, radians: the running H's σ.
        steps_per_query: control steps between two frames.
        params: the running H's window, t0 and λ.
    """

    cameras: tuple[str, ...]
    joint_range: np.ndarray
    steps_per_query: int
    params: MetricParams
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
        h = running_h(q, a, self.joint_range, self.params)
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


def running_h(q: np.ndarray, a: np.ndarray, joint_range: np.ndarray, params: MetricParams) -> np.ndarray:
    """H(t) for every step t (σ = ``joint_range``): H over the window steps t0 … min(t, t0+T−1); NaN before t0."""
    if not len(q):
        return np.empty(0)
    magnitude = rms_magnitude(relative_action(q, a), joint_range, params.eps)
    per_step = magnitude[:, :, 0] + params.lam * magnitude[:, :, 1]  # (n, side)
    t = np.arange(len(q))
    in_window = (t >= params.t0) & (t < params.t0 + params.window)
    totals = np.cumsum(per_step * in_window[:, None], axis=0)
    counts = np.cumsum(in_window)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        return hand_prior_score(totals / counts, params.eps)


def _banner(tiles: np.ndarray, text: str, font) -> np.ndarray:
    height, width = tiles.shape[:2]
    canvas = Image.new("RGB", (width + width % 2, height + BANNER_PX + height % 2), (20, 24, 32))
    canvas.paste(Image.fromarray(tiles), (0, BANNER_PX))
    ImageDraw.Draw(canvas).text((4, 4), text, fill=(240, 240, 240), font=font)
    return np.asarray(canvas)


