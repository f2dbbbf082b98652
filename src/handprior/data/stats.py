"""Feature statistics of LeRobot datasets: per episode (``episodes_stats.jsonl``, the v3.0 ``stats/*`` columns)
and over a whole dataset (``meta/stats.json``).

Every feature gets ``min``, ``max``, ``mean``, ``std``, ``count`` and the quantiles ``q01``, ``q10``, ``q50``,
``q90``, ``q99`` (lerobot ≥ 0.4 writes the same keys; GR00T normalises with ``q01``/``q99``). Vector features
(state, action, timestamps, indices) are per dimension, shape ``(d,)``; camera features are per colour channel on
pixel values scaled to [0, 1], shape ``(3, 1, 1)`` as LeRobot keeps them. ``count`` is ``[n]`` as lerobot writes
it, except in a v2.1 dataset's ``meta/stats.json`` (:func:`v21_dataset_stats`), where a vector feature's count is
repeated per dimension: Isaac-GR00T N1.5 slices *every* stat of ``observation.state`` and ``action`` by its
modality slices (``stat[start:end]``), and lerobot 0.3 does not read that file (it aggregates
``episodes_stats.jsonl``). The v3.0 copy keeps ``[n]``: lerobot 0.4 reads it and adds episodes' counts to it.

Quantiles: of a vector feature, ``numpy.quantile`` (linear interpolation) over the episode's frames; of a camera,
the exact quantile of the episode's 8-bit pixel values (the smallest value whose cumulative share reaches q, from a
256-bin histogram per channel). Dataset quantiles are the frame-count-weighted mean of the episode quantiles
(as lerobot aggregates them): an approximation of the pooled quantile, exact for min/max/mean/std.
"""

from __future__ import annotations

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)
"""``q01``, ``q10``, ``q50``, ``q90``, ``q99``."""
STAT_KEYS = ("min", "max", "mean", "std", "count", *QUANTILE_KEYS)
"""Every stat of a feature, in the order they are written."""


def vector_stats(values: np.ndarray) -> dict:
    """Stats of an (n, d) array over its n frames."""
    values = np.asarray(values, dtype=np.float64)
    stats = {
        "min": values.min(axis=0).tolist(),
        "max": values.max(axis=0).tolist(),
        "mean": values.mean(axis=0).tolist(),
        "std": values.std(axis=0).tolist(),
        "count": [len(values)],
    }
    for key, q in zip(QUANTILE_KEYS, np.quantile(values, QUANTILES, axis=0)):
        stats[key] = q.tolist()
    return stats


class ImageStats:
    """Per-channel stats of uint8 RGB frames (pixel values scaled to [0, 1]), accumulated frame by frame.

    Only the per-channel 256-bin histogram is accumulated (one ``bincount`` per frame): min, max, quantiles, mean
    and std all follow from it exactly, since a pixel can take only the 256 values v / 255.
    """

    def __init__(self) -> None:
        self.count = 0
        self.pixels = 0
        self.histogram = np.zeros((3, 256), dtype=np.int64)

    def add(self, frame: np.ndarray) -> None:
        """Add one (H, W, 3) uint8 frame."""
        channels = frame.reshape(-1, 3)
        self.count += 1
        self.pixels += len(channels)
        bins = (channels + _CHANNEL_BINS).ravel()  # channel c's value v counts in bin 256 c + v
        self.histogram += np.bincount(bins, minlength=3 * 256).reshape(3, 256)

    def result(self) -> dict:
        """The stats of the frames added so far (at least one)."""
        mean = self.histogram @ _PIXEL_VALUES / self.pixels
        std = np.sqrt(np.maximum(self.histogram @ _PIXEL_VALUES**2 / self.pixels - mean**2, 0.0))
        present = self.histogram > 0
        low = np.argmax(present, axis=1) / 255.0
        high = (255 - np.argmax(present[:, ::-1], axis=1)) / 255.0
        cumulative = np.cumsum(self.histogram, axis=1) / self.pixels

        def shaped(v: np.ndarray) -> list:  # LeRobot keeps image stats as (3, 1, 1)
            return np.asarray(v, dtype=np.float64).reshape(3, 1, 1).tolist()

        stats = {"min": shaped(low), "max": shaped(high), "mean": shaped(mean), "std": shaped(std),
                 "count": [self.count]}
        for key, q in zip(QUANTILE_KEYS, QUANTILES):
            stats[key] = shaped(np.argmax(cumulative >= q - 1e-12, axis=1) / 255.0)
        return stats


_CHANNEL_BINS = np.array([0, 256, 512], dtype=np.intp)
_PIXEL_VALUES = np.arange(256) / 255.0
"""The value in [0, 1] of each 8-bit level."""


def image_stats(frames) -> dict:
    """:class:`ImageStats` of an iterable of (H, W, 3) uint8 frames."""
    accumulated = ImageStats()
    for frame in frames:
        accumulated.add(np.asarray(frame))
    return accumulated.result()


def has_quantiles(stats: dict) -> bool:
    """Every feature of a stats dict carries every quantile."""
    return all(all(key in feature for key in QUANTILE_KEYS) for feature in stats.values())


def v21_dataset_stats(per_episode: list[dict]) -> dict:
    """A v2.1 dataset's ``meta/stats.json``: :func:`aggregate_stats` with each vector feature's ``count`` one
    value per dimension (shape ``(d,)``, like its mean), so that GR00T N1.5 can slice it; camera stats keep ``[n]``."""
    stats = aggregate_stats(per_episode)
    for feature in stats.values():
        mean = np.asarray(feature["mean"])
        if mean.ndim == 1:
            feature["count"] = [feature["count"][0]] * len(mean)
    return stats


def aggregate_stats(per_episode: list[dict]) -> dict:
    """Dataset stats from per-episode stats (``episodes_stats.jsonl`` rows' ``stats``): min of mins, max of
    maxes, count-weighted mean, the std of the pooled data (parallel-variance formula), and count-weighted means
    of the quantiles (only when every episode has them)."""
    features = dict.fromkeys(k for stats in per_episode for k in stats)
    out = {}
    for feature in features:
        items = [s[feature] for s in per_episode if feature in s]
        counts = np.array([float(np.ravel(s["count"])[0]) for s in items])
        means = np.array([s["mean"] for s in items], dtype=float)
        variances = np.array([s["std"] for s in items], dtype=float) ** 2
        weights = counts.reshape(-1, *([1] * (means.ndim - 1)))
        total = counts.sum()
        mean = (means * weights).sum(axis=0) / total
        variance = ((variances + (means - mean) ** 2) * weights).sum(axis=0) / total
        out[feature] = {
            "min": np.min([s["min"] for s in items], axis=0).tolist(),
            "max": np.max([s["max"] for s in items], axis=0).tolist(),
            "mean": mean.tolist(),
            "std": np.sqrt(variance).tolist(),
            "count": [int(total)],
        }
        if all(key in s for s in items for key in QUANTILE_KEYS):
            for key in QUANTILE_KEYS:
                out[feature][key] = ((np.array([s[key] for s in items], dtype=float) * weights).sum(axis=0)
                                     / total).tolist()
    return out
