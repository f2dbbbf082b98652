"""Seeded episode-resampling bootstrap: 95 % intervals for μ_x, H_prior and H_target.

Episodes are resampled with replacement *within* each stratum (a cell × apple location), so every replicate
keeps each n_x fixed — the stratified bootstrap, as rliable does per task. All strata are resampled in one
vectorised draw; replicates are processed in blocks to bound memory.
"""

from __future__ import annotations

import numpy as np

from handprior.metrics.handprior_score import location_codes
from handprior.vocabulary import APPLE_LOCATIONS

DEFAULT_N_BOOT = 2000
DEFAULT_SEED = 0
_BLOCK_ELEMENTS = 4_000_000
"""Replicates are drawn in blocks of at most this many resampled values."""


def resample_stratum_means(
    values: np.ndarray, stratum: np.ndarray, n_strata: int, n_boot: int, rng: np.random.Generator
) -> np.ndarray:
    """Bootstrap replicates of the mean of ``values`` within each stratum.

    Returns (n_boot, n_strata); NaN for an empty stratum.
    """
    values = np.asarray(values, dtype=np.float64)
    order = np.argsort(stratum, kind="stable")
    sorted_values = values[order]
    sizes = np.bincount(np.asarray(stratum)[order], minlength=n_strata)
    starts = np.cumsum(sizes) - sizes
    element_start = np.repeat(starts, sizes)
    element_size = np.repeat(sizes, sizes).astype(np.float64)
    present = sizes > 0
    out = np.full((n_boot, n_strata), np.nan)
    if len(values) == 0:
        return out
    block = max(1, _BLOCK_ELEMENTS // len(values))
    for first in range(0, n_boot, block):
        b = min(block, n_boot - first)
        draws = element_start + (rng.random((b, len(values))) * element_size).astype(np.int64)
        sums = np.add.reduceat(sorted_values[draws], starts[present], axis=1)
        out[first : first + b, present] = sums / sizes[present]
    return out


def equal_strata_draws(n_boot: int, n_strata: int, per_stratum: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (1 + n_boot, n_strata, per_stratum) into strata of equal size: row 0 the identity (the estimate),
    then draws with replacement within each stratum. Indexing several series with the same draws resamples them
    together (paired), as the open-loop sensitivity's probes share their seeds."""
    draws = rng.integers(0, per_stratum, size=(n_boot, n_strata, per_stratum))
    identity = np.broadcast_to(np.arange(per_stratum), (1, n_strata, per_stratum))
    return np.concatenate([identity, draws])


def percentile_interval(replicates: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Percentile interval over the first axis; NaN where any replicate is NaN."""
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(replicates, [tail, 100 - tail], axis=0)
    return lo, hi


def target_mean_replicates(
    h: np.ndarray,
    location: np.ndarray,
    cell: np.ndarray,
    n_cells: int,
    n_boot: int = DEFAULT_N_BOOT,
    seed: int = DEFAULT_SEED,
) -> np.ndarray:
    """Bootstrap replicates of μ_x^(T) per cell and location, (n_boot, n_cells, 3); NaN H are left out.

    The 95 % intervals of μ_x, H_prior and H_target are the :func:`percentile_interval` of these replicates,
    of ``h_prior(replicates)`` and of ``h_target(replicates)``.
    """
    h = np.asarray(h, dtype=np.float64)
    keep = np.isfinite(h)
    stratum = (np.asarray(cell) * len(APPLE_LOCATIONS) + location_codes(location))[keep]
    means = resample_stratum_means(
        h[keep], stratum, n_cells * len(APPLE_LOCATIONS), n_boot, np.random.default_rng(seed)
    )
    return means.reshape(n_boot, n_cells, len(APPLE_LOCATIONS))
