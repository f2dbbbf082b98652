"""Cosine distances between full-observation and wrist-masked representations over time.

At every policy query of a baseline rollout the policy also runs on the same observation with wrist images
zero-filled (DESIGN "Wrist-camera masking, two ways"). The rollout store keeps one row per (query t, mask,
representation name); here each masked row is paired with the ``mask == "none"`` row of the same episode and t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handprior.vocabulary import NO_MASK

_BLOCK_ROWS = 16_384


def cosine_distance(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """d(u, v) = 1 − ⟨u, v⟩ / (‖u‖ ‖v‖), row-wise over the last axis (accumulated in float64); NaN if either
    vector is zero."""
    def inner(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.einsum("...i,...i->...", x, y, dtype=np.float64)

    dot, norms = inner(u, v), np.sqrt(inner(u, u) * inner(v, v))
    with np.errstate(invalid="ignore", divide="ignore"):
        return 1.0 - dot / np.where(norms > 0, norms, np.nan)


@dataclass(frozen=True)
class MaskedDistances:
    """One row per masked representation row that has its full-observation twin.

    Attributes:
        episode, t, mask: identify the masked query.
        distance: cosine distance to the unmasked representation of the same episode and t.
    """

    episode: np.ndarray
    t: np.ndarray
    mask: np.ndarray
    distance: np.ndarray


def masked_distances(episode: np.ndarray, t: np.ndarray, mask: np.ndarray, values: np.ndarray) -> MaskedDistances:
    """Pair every masked row with the ``mask == "none"`` row of the same (episode, t), for one representation.

    ``episode`` and ``t`` are non-negative integers; ``values`` is (n, d): the flattened representation of each
    row (one name, so one d). Masked rows without an unmasked twin are dropped.
    """
    episode, t, mask = np.asarray(episode, dtype=np.int64), np.asarray(t, dtype=np.int64), np.asarray(mask)
    key = episode * (int(t.max(initial=0)) + 1) + t
    full_rows = np.flatnonzero(mask == NO_MASK)
    order = np.argsort(key[full_rows], kind="stable")
    sorted_keys = key[full_rows][order]
    masked_rows = np.flatnonzero(mask != NO_MASK)
    position = np.minimum(np.searchsorted(sorted_keys, key[masked_rows]), max(len(sorted_keys) - 1, 0))
    found = sorted_keys[position] == key[masked_rows] if len(sorted_keys) else np.zeros(len(masked_rows), bool)
    rows, twins = masked_rows[found], full_rows[order[position[found]]]
    values = np.asarray(values)
    distance = np.empty(len(rows))
    for start in range(0, len(rows), _BLOCK_ROWS):  # gather in blocks: small, cache-resident temporaries
        block = slice(start, start + _BLOCK_ROWS)
        distance[block] = cosine_distance(values[rows[block]], values[twins[block]])
    return MaskedDistances(episode=episode[rows], t=t[rows], mask=mask[rows], distance=distance)


def distance_curve(t: np.ndarray, distance: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean distance at each query time over episodes: ``(t_values, mean, n)``, NaN distances left out."""
    t = np.asarray(t)
    distance = np.asarray(distance, dtype=np.float64)
    keep = np.isfinite(distance)
    t_values, index = np.unique(t[keep], return_inverse=True)
    n = np.bincount(index, minlength=len(t_values))
    return t_values, np.bincount(index, weights=distance[keep], minlength=len(t_values)) / n, n
