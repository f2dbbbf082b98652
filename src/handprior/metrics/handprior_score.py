"""HandPriorScore (paper §III, "Policy-induced hand prior"): each equation once, over ragged step batches.

Notation (the paper's): side S ∈ {L, R}, group G ∈ {arm, hand}, joint j, step t in the initial decision window
W_T = {t0, …, t0+T−1}, episode e. The steps of many episodes are one :class:`RaggedSteps` batch; every function
here is vectorised over it (no per-episode Python loop). Large batches are processed in blocks of whole episodes
(:data:`BLOCK_ROWS` steps) so that temporaries stay small and cache-resident: a million steps take well under a
second.

Pipeline::

    window = DecisionWindow(T, t0)
    sigma  = pooled_scale(steps, window, in_pool)               # σ_{S,j}^G over R_norm (Δa = a − q in W_T)
    scores = score_episodes(steps, sigma, window, lam, eps)     # M, A_S, H_raw, H per episode
    mu     = target_means(scores.h, location, cell, n_cells)    # μ_ℓ, μ_c, μ_r per cell
    h_prior(mu), h_target(mu)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Iterator

import numpy as np

from handprior.errors import InputError
from handprior.embodiment import DOF, GROUPS, group_slice
from handprior.vocabulary import APPLE_LOCATIONS, SIDES

DEFAULT_T0 = 0
"""t0: the first step of the window."""
DEFAULT_LAM = 1.0
"""λ: weight of the hand magnitude in the side activity."""
DEFAULT_EPS = 1e-8
"""ε: keeps σ + ε and A_R + A_L + ε away from zero."""

BLOCK_ROWS = 65_536
"""Steps per block of whole episodes (a block holds more when one episode is longer)."""


@dataclass(frozen=True)
class RaggedSteps:
    """Control steps of E episodes concatenated along the first axis.

    Episode e owns rows ``offsets[e] : offsets[e] + lengths[e]``; row k of an episode is its step t = k.

    Attributes:
        q: (N, 28) joint states q_t, DESIGN layout.
        a: (N, 28) commanded targets a_t.
        lengths: (E,) steps per episode, summing to N.
    """

    q: np.ndarray
    a: np.ndarray
    lengths: np.ndarray

    def __post_init__(self) -> None:
        lengths = np.asarray(self.lengths, dtype=np.int64)
        object.__setattr__(self, "lengths", lengths)
        if self.q.ndim != 2 or self.q.shape[1] != DOF or self.q.shape != self.a.shape:
            raise ValueError(f"q and a must both be (N, {DOF}); got {self.q.shape} and {self.a.shape}")
        if lengths.ndim != 1 or (lengths < 0).any() or lengths.sum() != self.q.shape[0]:
            raise ValueError(f"lengths must be non-negative and sum to N = {self.q.shape[0]}")

    @classmethod
    def from_episodes(cls, qs: list[np.ndarray], actions: list[np.ndarray]) -> RaggedSteps:
        """Concatenate per-episode (n_e, 28) arrays."""
        empty = np.empty((0, DOF))
        return cls(
            q=np.concatenate(qs) if qs else empty,
            a=np.concatenate(actions) if actions else empty,
            lengths=np.array([len(x) for x in qs], dtype=np.int64),
        )

    @property
    def n_episodes(self) -> int:
        return len(self.lengths)

    @property
    def offsets(self) -> np.ndarray:
        """(E,) first row of each episode."""
        return np.cumsum(self.lengths) - self.lengths

    def episodes(self, start: int, stop: int) -> RaggedSteps:
        """Episodes ``start:stop`` as a batch of their own (views, no copy)."""
        offsets = self.offsets
        first = offsets[start] if start < self.n_episodes else self.q.shape[0]
        last = offsets[stop] if stop < self.n_episodes else self.q.shape[0]
        return RaggedSteps(q=self.q[first:last], a=self.a[first:last], lengths=self.lengths[start:stop])

    def blocks(self, max_rows: int | None = None) -> list[tuple[int, int]]:
        """Episode ranges ``(start, stop)`` covering all episodes; a block's episodes start within ``max_rows``
        (default :data:`BLOCK_ROWS`) steps of each other."""
        block_of_episode = self.offsets // (max_rows or BLOCK_ROWS)
        bounds = np.flatnonzero(np.diff(block_of_episode)) + 1
        edges = [0, *bounds.tolist(), self.n_episodes]
        return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]


@dataclass(frozen=True)
class DecisionWindow:
    """The initial decision window W_T = {t0, …, t0+T−1} (control steps); T's default is
    :class:`handprior.metrics.cells.MetricParams`'s, which converts it with the episodes' control rate."""

    T: int
    t0: int = DEFAULT_T0

    def __post_init__(self) -> None:
        if self.T < 1 or self.t0 < 0:
            raise InputError(f"the window needs T ≥ 1 and t0 ≥ 0 (got T={self.T}, t0={self.t0})")


@dataclass(frozen=True)
class WindowDeltas:
    """Δa on the steps of W_T, still ragged.

    Attributes:
        delta: (n, 28) relative actions of the window steps, episode by episode.
        episode: (n,) the episode of each row.
        counts: (E,) steps each episode has in the window (T, or fewer for a short episode).
        window: the window they were taken from.
    """

    delta: np.ndarray
    episode: np.ndarray
    counts: np.ndarray
    window: DecisionWindow

    @property
    def short(self) -> np.ndarray:
        """(E,) True for episodes with fewer than T steps in the window (flagged, scored on what they have)."""
        return self.counts < self.window.T


def relative_action(q: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Δa_{S,t,j}^G = a_{S,t,j}^G − q_{S,t,j}^G: the policy's target minus the current joint state (float64)."""
    return np.subtract(a, q, dtype=np.float64)


def window_deltas(steps: RaggedSteps, window: DecisionWindow) -> WindowDeltas:
    """Δa for every step t ∈ W_T of every episode; an episode shorter than t0+T contributes what it has."""
    counts = np.clip(steps.lengths - window.t0, 0, window.T)
    starts = steps.offsets + window.t0
    first_of_run = np.cumsum(counts) - counts
    rows = np.repeat(starts - first_of_run, counts) + np.arange(counts.sum())
    episode = np.repeat(np.arange(steps.n_episodes), counts)
    return WindowDeltas(
        delta=relative_action(steps.q[rows], steps.a[rows]), episode=episode, counts=counts, window=window
    )


def normalization_scale(pool_delta: np.ndarray | Iterable[np.ndarray]) -> np.ndarray:
    """σ_{S,j}^G = Std_{e ∈ R_norm, t ∈ W_T}[Δa_{e,S,t,j}^G], joint-wise (population std, ddof = 0).

    ``pool_delta`` holds the window rows of the normalization pool R_norm: one (n, 28) array, or an iterable of
    blocks that are combined exactly (pairwise mean / sum-of-squares update of Chan, Golub & LeVeque).
    Returns (28,).
    """
    blocks = [pool_delta] if isinstance(pool_delta, np.ndarray) else pool_delta
    count, mean, sum_sq = 0, np.zeros(DOF), np.zeros(DOF)
    for block in blocks:
        n = len(block)
        if n == 0:
            continue
        block_mean = block.mean(axis=0)
        block_sum_sq = np.square(block - block_mean).sum(axis=0)
        shift = block_mean - mean
        total = count + n
        mean = mean + shift * (n / total)
        sum_sq = sum_sq + block_sum_sq + np.square(shift) * (count * n / total)
        count = total
    if count == 0:
        raise InputError("the normalization pool is empty: no full-observation steps in the window")
    return np.sqrt(sum_sq / count)


def pooled_scale(steps: RaggedSteps, window: DecisionWindow, in_pool: np.ndarray | None = None) -> np.ndarray:
    """σ over the window steps of the episodes marked ``in_pool`` (bool per episode, default all)."""
    in_pool = np.ones(steps.n_episodes, dtype=bool) if in_pool is None else np.asarray(in_pool, dtype=bool)

    def pool_blocks() -> Iterator[np.ndarray]:
        for start, stop in steps.blocks():
            deltas = window_deltas(steps.episodes(start, stop), window)
            rows = in_pool[start:stop][deltas.episode]
            yield deltas.delta if rows.all() else deltas.delta[rows]

    return normalization_scale(pool_blocks())


_GROUP_BLOCKS = sorted(
    ((group_slice(side, group), i, k) for i, side in enumerate(SIDES) for k, group in enumerate(GROUPS)),
    key=lambda block: block[0].start,
)
"""The (side, group) slices in memory order; they tile 0:28, so one ``np.add.reduceat`` sums every group."""
assert [b[0].start for b in _GROUP_BLOCKS] == [0] + [b[0].stop for b in _GROUP_BLOCKS[:-1]]
assert _GROUP_BLOCKS[-1][0].stop == DOF


def rms_magnitude(delta: np.ndarray, sigma: np.ndarray, eps: float = DEFAULT_EPS) -> np.ndarray:
    """M_{S,t}^G = sqrt( (1/d_S^G) Σ_j (Δa_{S,t,j}^G / (σ_{S,j}^G + ε))² ).

    Returns (n, 2, 2) indexed [row, side (L, R), group (arm, hand)].
    """
    normalized_sq = np.square(delta / (np.asarray(sigma, dtype=np.float64) + eps))
    group_sums = np.add.reduceat(normalized_sq, [block.start for block, _, _ in _GROUP_BLOCKS], axis=1)
    out = np.empty((len(delta), len(SIDES), len(GROUPS)))
    for column, (block, i, k) in enumerate(_GROUP_BLOCKS):
        out[:, i, k] = group_sums[:, column] / (block.stop - block.start)
    return np.sqrt(out, out=out)


def side_activity(
    magnitude: np.ndarray, episode: np.ndarray, counts: np.ndarray, lam: float = DEFAULT_LAM
) -> np.ndarray:
    """A_S^(T) = (1/T) Σ_{t ∈ W_T} (M_{S,t}^arm + λ M_{S,t}^hand).

    ``magnitude`` is (n, 2, 2) from :func:`rms_magnitude`, ``episode`` the episode of each row and ``counts``
    the rows per episode; T is ``counts`` (an episode shorter than the window averages over the steps it has).
    Returns (E, 2): A_L, A_R; NaN for an episode with no step in the window.
    """
    per_step = magnitude[:, :, 0] + lam * magnitude[:, :, 1]
    n_episodes = len(counts)
    totals = np.stack(
        [np.bincount(episode, weights=per_step[:, i], minlength=n_episodes) for i in range(len(SIDES))], axis=1
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        return totals / counts[:, None]


def raw_hand_prior_score(activity: np.ndarray) -> np.ndarray:
    """H_raw^(T) = A_R^(T) − A_L^(T)."""
    return activity[..., 1] - activity[..., 0]


def hand_prior_score(activity: np.ndarray, eps: float = DEFAULT_EPS) -> np.ndarray:
    """H^(T) = (A_R^(T) − A_L^(T)) / (A_R^(T) + A_L^(T) + ε): > 0 right-hand preference, < 0 left."""
    return raw_hand_prior_score(activity) / (activity[..., 1] + activity[..., 0] + eps)


@dataclass(frozen=True)
class EpisodeScores:
    """Per-episode HandPriorScore terms.

    Attributes:
        activity: (E, 2) A_L^(T), A_R^(T).
        h_raw: (E,) H_raw^(T).
        h: (E,) H^(T); NaN for an episode with no step in the window.
        window_steps: (E,) steps each episode has in W_T.
        short: (E,) fewer than T steps in W_T (flagged; scored on the steps it has).
    """

    activity: np.ndarray
    h_raw: np.ndarray
    h: np.ndarray
    window_steps: np.ndarray
    short: np.ndarray

    def take(self, index: np.ndarray) -> EpisodeScores:
        """The scores of the episodes ``index``, in that order."""
        return EpisodeScores(**{name: value[index] for name, value in vars(self).items()})


def score_episodes(
    steps: RaggedSteps,
    sigma: np.ndarray,
    window: DecisionWindow,
    lam: float = DEFAULT_LAM,
    eps: float = DEFAULT_EPS,
) -> EpisodeScores:
    """M, A_S, H_raw and H of every episode under the shared scale ``sigma``, block by block."""
    parts = []
    for start, stop in steps.blocks():
        deltas = window_deltas(steps.episodes(start, stop), window)
        activity = side_activity(rms_magnitude(deltas.delta, sigma, eps), deltas.episode, deltas.counts, lam)
        parts.append((activity, deltas.counts, deltas.short))
    if not parts:
        parts = [(np.empty((0, len(SIDES))), np.empty(0, dtype=np.int64), np.empty(0, dtype=bool))]
    activity, counts, short = (np.concatenate(column) for column in zip(*parts))
    return EpisodeScores(
        activity=activity,
        h_raw=raw_hand_prior_score(activity),
        h=hand_prior_score(activity, eps),
        window_steps=counts,
        short=short,
    )


def target_means(h: np.ndarray, location: np.ndarray, cell: np.ndarray, n_cells: int) -> np.ndarray:
    """μ_x^(T) = (1/n_x) Σ_{e: x_e = x} H_e^(T), per cell and target location.

    ``location`` holds apple-location names, ``cell`` an integer cell per episode. Episodes whose H is NaN
    (no step in the window) are left out. Returns (n_cells, 3) in :data:`APPLE_LOCATIONS` order, NaN where a
    cell has no episode at that location.
    """
    h = np.asarray(h, dtype=np.float64)
    keep = np.isfinite(h)
    stratum = np.asarray(cell) * len(APPLE_LOCATIONS) + location_codes(location)
    n_strata = n_cells * len(APPLE_LOCATIONS)
    totals = np.bincount(stratum[keep], weights=h[keep], minlength=n_strata)
    counts = np.bincount(stratum[keep], minlength=n_strata)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (totals / counts).reshape(n_cells, len(APPLE_LOCATIONS))


def h_prior(mu: np.ndarray) -> np.ndarray:
    """H_prior^(T) = (μ_ℓ^(T) + μ_r^(T)) / 2: the residual directional bias (> 0 right). ``mu``: (..., 3)."""
    return (mu[..., 0] + mu[..., 2]) / 2


def h_target(mu: np.ndarray) -> np.ndarray:
    """H_target^(T) = (μ_r^(T) − μ_ℓ^(T)) / 2: responsiveness to the target location. ``mu``: (..., 3)."""
    return (mu[..., 2] - mu[..., 0]) / 2


def location_codes(location: np.ndarray) -> np.ndarray:
    """Index of each apple-location name in :data:`APPLE_LOCATIONS`; ``ValueError`` naming an unknown one."""
    location = np.asarray(location)
    codes = np.full(location.shape, -1, dtype=np.int64)
    for i, name in enumerate(APPLE_LOCATIONS):
        codes[location == name] = i
    if (codes < 0).any():
        bad = location[codes < 0][0]
        raise InputError(f"unknown apple location {bad!r}: expected one of {', '.join(APPLE_LOCATIONS)}")
    return codes
