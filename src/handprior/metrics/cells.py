"""Assemble per-(policy, pose, condition) cells and the pose-group summaries from arrays.

:func:`compute_metrics` is the whole ``handprior metrics`` computation without I/O: one σ pool chosen by the
parameters' :class:`SigmaPool` rule (or a caller's σ), HandPriorScore per episode, μ_x / H_prior / H_target per
cell with bootstrap intervals, behaviour rates with Wilson intervals, and per (policy, condition) the pose groups
"all", "diversified" (``pose01``..``pose08``) and "diagnostic" (the others). :func:`metrics_document` turns the
result into the ``handprior.metrics/1`` JSON document of DESIGN.md "Formats".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from handprior.errors import InputError
from handprior import CONTROL_HZ
from handprior.embodiment import DOF
from handprior.metrics.bootstrap import DEFAULT_N_BOOT, DEFAULT_SEED, percentile_interval, target_mean_replicates
from handprior.metrics.grouping import group_codes
from handprior.metrics.handprior_score import (
    DEFAULT_EPS,
    DEFAULT_LAM,
    DEFAULT_T0,
    DecisionWindow,
    EpisodeScores,
    RaggedSteps,
    h_prior,
    h_target,
    location_codes,
    pooled_scale,
    score_episodes,
    target_means,
)
from handprior.metrics.window import WindowLength, parse_window
from handprior.vocabulary import NO_CONDITION
from handprior.metrics.rates import (
    Rate,
    bimanual_indecision_rate,
    hand_attempt_rate,
    success_rate,
    wrong_hand_rate,
)

SCHEMA = "handprior.metrics/1"
DIVERSIFIED_POSES = tuple(f"pose{i:02d}" for i in range(1, 9))
"""The eight diversified poses of the paper; every other pose is a diagnostic pose."""
POSE_GROUPS = ("all", "diversified", "diagnostic")


@dataclass(frozen=True)
class EpisodeLabels:
    """Per-episode metadata, one entry per episode (aligned with the :class:`RaggedSteps` of the same call).

    Attributes:
        policy, pose, condition, apple_location: names (``condition`` is ``none`` for full observation).
        episode_index: k, shared by matched episodes of every cell (orders episodes canonically).
        full_observation: the episode enters the σ pool (when also ok).
        ok: status is ok; other episodes are excluded from every score and counted.
        success, wrong_hand, bimanual_indecision: 1.0 / 0.0, NaN where the source lacks the label.
        hand: ``left``, ``right``, ``bimanual``, ``none``, or ``""`` when unknown.
    """

    policy: np.ndarray
    pose: np.ndarray
    condition: np.ndarray
    apple_location: np.ndarray
    episode_index: np.ndarray
    full_observation: np.ndarray
    ok: np.ndarray
    success: np.ndarray
    hand: np.ndarray
    wrong_hand: np.ndarray
    bimanual_indecision: np.ndarray

    def __post_init__(self) -> None:
        dtypes = {"episode_index": np.int64, "full_observation": bool, "ok": bool, "success": np.float64,
                  "wrong_hand": np.float64, "bimanual_indecision": np.float64}
        lengths = set()
        for f in fields(self):
            value = np.asarray(getattr(self, f.name), dtype=dtypes.get(f.name, str))
            object.__setattr__(self, f.name, value)
            lengths.add(len(value))
        if len(lengths) > 1:
            raise ValueError("every EpisodeLabels column needs one entry per episode")
        location_codes(self.apple_location)

    def __len__(self) -> int:
        return len(self.policy)

    def take(self, index: np.ndarray) -> EpisodeLabels:
        return EpisodeLabels(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    @classmethod
    def concatenate(cls, parts: list[EpisodeLabels]) -> EpisodeLabels:
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)})


@dataclass(frozen=True)
class SigmaPool:
    """The σ reference pool R_norm: which episodes normalise H (docs/metrics.md, "The σ pool").

    The ok, full-observation, no-intervention episodes of every policy not in ``outside`` (the study's reference
    and composition policies: the scripted expert is not a trained policy), within ``episodes`` (the study's main
    episodes; ``None``: all). A study fixes it once, so one episode's H is the same whatever else the sources hold
    (the expert, swaps, masks, probes' extra episodes) and in every command that scores it. When no episode
    matches (a run of the scripted expert alone), every ok full-observation episode is the pool instead.
    """

    outside: frozenset[str] = frozenset()
    episodes: tuple[int, int] | None = None
    """Half-open ``[lo, hi)`` range of episode indices."""

    def mask(self, labels: EpisodeLabels) -> np.ndarray:
        """The pool's episodes (bool per episode of ``labels``)."""
        scored = labels.ok & labels.full_observation
        pool = scored & (labels.condition == NO_CONDITION) & ~np.isin(labels.policy, sorted(self.outside))
        if self.episodes is not None:
            pool &= (labels.episode_index >= self.episodes[0]) & (labels.episode_index < self.episodes[1])
        return pool if pool.any() else scored

    def json(self) -> dict:
        return {"outside": sorted(self.outside), "episodes": None if self.episodes is None else list(self.episodes)}


@dataclass(frozen=True)
class MetricParams:
    """Window W_T, λ, ε, and the bootstrap's size and seed: the one home of their defaults.

    ``window`` is T in control steps. The window is given (``--window``) in steps or seconds
    (:mod:`handprior.metrics.window`) and turned into steps with the episodes' control rate by :meth:`at_rate`;
    every consumer of the window (metrics, report, sweep, risk, the rollout video's H overlay) builds its
    parameters here, so they score the same steps. ``MetricParams()`` is the default window at the built-in
    simulator's rate (:data:`handprior.CONTROL_HZ`).
    """

    DEFAULT_WINDOW: ClassVar[str] = "1.5s"
    """The default window as given: 1.5 s (30 steps at 20 Hz) ends before the scripted expert's median first
    contact with the apple (docs/metrics.md, "The decision window")."""

    window: int = parse_window(DEFAULT_WINDOW).in_steps(CONTROL_HZ)
    t0: int = DEFAULT_T0
    lam: float = DEFAULT_LAM
    eps: float = DEFAULT_EPS
    n_boot: int = DEFAULT_N_BOOT
    seed: int = DEFAULT_SEED
    sigma_pool: SigmaPool = SigmaPool()
    """Which episodes σ is pooled over (a study's; the default keeps every policy in)."""

    def __post_init__(self) -> None:
        DecisionWindow(T=self.window, t0=self.t0)  # raises naming T and t0
        if not (math.isfinite(self.lam) and self.lam >= 0):
            raise InputError(f"λ (lam) must be a finite number ≥ 0, got {self.lam:g}")
        if not self.eps > 0 or self.n_boot < 1:
            raise InputError(f"ε must be > 0 and the bootstrap needs ≥ 1 replicate (got {self.eps:g}, {self.n_boot})")

    @classmethod
    def at_rate(cls, control_hz: float | None, window: str | int | WindowLength = DEFAULT_WINDOW,
                **others) -> MetricParams:
        """The parameters for episodes recorded at ``control_hz`` with the window given in steps or seconds
        (``"30"``, ``"1.5s"``); the other fields as given or their defaults. ``WindowError`` for a bad window."""
        length = window if isinstance(window, WindowLength) else parse_window(window)
        return cls(window=length.in_steps(control_hz), **others)


@dataclass(frozen=True)
class CellStats:
    """The statistics of a cell or a pose group.

    μ, H_prior and H_target of a pose group are means over its cells (each pose weighs the same), with the
    interval of that mean over the same bootstrap replicates; rates and counts of a group pool the episode indices
    that all of its cells have (below the smallest cell's episode count), so that a cell with more episodes —
    a probe's confirmation episodes added to a pose — does not weigh more than the other poses.
    """

    n_episodes: int
    n_excluded: int
    n_short: int
    success: Rate
    mu: np.ndarray
    mu_ci95: tuple[np.ndarray, np.ndarray]
    h_prior: float
    h_prior_ci95: tuple[float, float]
    h_target: float
    h_target_ci95: tuple[float, float]
    right_hand_left_target: Rate
    left_hand_right_target: Rate
    wrong_hand: Rate
    bimanual_indecision: Rate


@dataclass(frozen=True)
class Cell:
    policy: str
    pose: str
    condition: str
    stats: CellStats


@dataclass(frozen=True)
class GroupSummary:
    policy: str
    condition: str
    group: str
    poses: tuple[str, ...]
    stats: CellStats


@dataclass(frozen=True)
class MetricsResult:
    """Everything ``handprior metrics`` reports.

    Attributes:
        params: the parameters used.
        sigma: (28,) the shared σ.
        cells: one per (policy, pose, condition), sorted.
        groups: per (policy, condition) and pose group that has cells.
        labels, scores, cell_of_episode: per-episode inputs and results in canonical order (for reports).
        source_order: episode k of the canonical order is episode ``source_order[k]`` of the inputs, whose steps
            are in the inputs' order (so recomputing with other parameters needs :meth:`labels_in_source_order`).
    """

    params: MetricParams
    sigma: np.ndarray
    cells: list[Cell]
    groups: list[GroupSummary]
    labels: EpisodeLabels
    scores: EpisodeScores
    cell_of_episode: np.ndarray
    source_order: np.ndarray

    def labels_in_source_order(self) -> EpisodeLabels:
        """The labels in the order of the steps they were computed from."""
        return self.labels.take(np.argsort(self.source_order, kind="stable"))


def compute_metrics(
    labels: EpisodeLabels, steps: RaggedSteps, params: MetricParams | None = None, sigma: np.ndarray | None = None
) -> MetricsResult:
    """Score every episode and assemble cells and pose-group summaries.

    σ is pooled over the window steps of the episodes of ``params.sigma_pool``, unless ``sigma`` is supplied.
    Scored episodes are put in a canonical order (policy, pose, condition, apple location, episode_index) before
    anything is aggregated or resampled, so the result does not depend on the order in which sources list them.
    """
    if len(labels) != steps.n_episodes:
        raise ValueError(f"{len(labels)} episode labels for {steps.n_episodes} episodes of steps")
    params = params or MetricParams()
    window = DecisionWindow(T=params.window, t0=params.t0)
    sigma = pooled_sigma(labels, steps, params) if sigma is None else np.asarray(sigma, dtype=np.float64)
    if sigma.shape != (DOF,):
        raise ValueError(f"sigma must have {DOF} entries, got shape {sigma.shape}")
    order = np.lexsort((labels.episode_index, labels.apple_location, labels.condition, labels.pose, labels.policy))
    labels = labels.take(order)
    scores = score_episodes(steps, sigma, window, params.lam, params.eps).take(order)

    cell, keys = group_codes([labels.policy, labels.pose, labels.condition])
    n_cells = len(keys)
    h = np.where(labels.ok, scores.h, np.nan)
    mu = target_means(h, labels.apple_location, cell, n_cells)
    mu_replicates = target_mean_replicates(h, labels.apple_location, cell, n_cells, params.n_boot, params.seed)

    group_keys, membership = _units(keys)
    # H_prior and H_target of a group: mean over its cells that have both left and right targets.
    lr_membership = membership * (np.isfinite(mu[:, 0]) & np.isfinite(mu[:, 2]))
    unit_mu = _mean_over_members(membership, mu)
    unit_mu_ci = percentile_interval(_mean_over_members(membership, mu_replicates, axis=1))
    unit_prior = _mean_over_members(lr_membership, h_prior(mu))
    unit_prior_ci = percentile_interval(_mean_over_members(lr_membership, h_prior(mu_replicates), axis=1))
    unit_target = _mean_over_members(lr_membership, h_target(mu))
    unit_target_ci = percentile_interval(_mean_over_members(lr_membership, h_target(mu_replicates), axis=1))

    unit_rates, unit_counts = _unit_rates_and_counts(labels, scores.short, cell, n_cells, membership)

    def unit_stats(u: int) -> CellStats:
        return CellStats(
            **{name: int(c[u]) for name, c in unit_counts.items()},
            success=unit_rates["success"][u],
            mu=unit_mu[u],
            mu_ci95=(unit_mu_ci[0][u], unit_mu_ci[1][u]),
            h_prior=float(unit_prior[u]),
            h_prior_ci95=(float(unit_prior_ci[0][u]), float(unit_prior_ci[1][u])),
            h_target=float(unit_target[u]),
            h_target_ci95=(float(unit_target_ci[0][u]), float(unit_target_ci[1][u])),
            right_hand_left_target=unit_rates["right_hand_left_target"][u],
            left_hand_right_target=unit_rates["left_hand_right_target"][u],
            wrong_hand=unit_rates["wrong_hand"][u],
            bimanual_indecision=unit_rates["bimanual_indecision"][u],
        )

    cells = [Cell(policy=p, pose=s, condition=c, stats=unit_stats(i)) for i, (p, s, c) in enumerate(keys)]
    groups = [
        GroupSummary(
            policy=policy,
            condition=condition,
            group=group,
            poses=tuple(keys[i][1] for i in np.flatnonzero(membership[n_cells + g])),
            stats=unit_stats(n_cells + g),
        )
        for g, (policy, condition, group) in enumerate(group_keys)
    ]
    return MetricsResult(
        params=params, sigma=sigma, cells=cells, groups=groups, labels=labels, scores=scores, cell_of_episode=cell,
        source_order=order,
    )


def pooled_sigma(labels: EpisodeLabels, steps: RaggedSteps, params: MetricParams | None = None) -> np.ndarray:
    """σ over the normalization pool R_norm: the window steps of the episodes of ``params.sigma_pool``."""
    params = params or MetricParams()
    window = DecisionWindow(T=params.window, t0=params.t0)
    return pooled_scale(steps, window, params.sigma_pool.mask(labels))


def _units(keys: list[tuple]) -> tuple[list[tuple[str, str, str]], np.ndarray]:
    """The reporting units: every cell on its own, then every (policy, condition, pose group) that has cells.

    Returns the group keys and the (n_cells + n_groups, n_cells) 0/1 membership matrix, cells first.
    """
    group_keys = [
        (policy, condition, group)
        for policy, condition in sorted({(p, c) for p, _, c in keys})
        for group in POSE_GROUPS
        if any((p, c) == (policy, condition) and _in_group(s, group) for p, s, c in keys)
    ]
    groups = [
        [float((p, c) == (policy, condition) and _in_group(s, group)) for p, s, c in keys]
        for policy, condition, group in group_keys
    ]
    return group_keys, np.vstack([np.eye(len(keys)), np.array(groups).reshape(len(groups), len(keys))])


def _unit_rates_and_counts(labels: EpisodeLabels, short: np.ndarray, cell: np.ndarray, n_cells: int,
                           membership: np.ndarray) -> tuple[dict[str, Rate], dict[str, np.ndarray]]:
    """Every unit's behaviour rates and episode counts, over the episode indices it pools (:func:`_episode_limits`)."""
    limits = _episode_limits(membership, cell, labels.episode_index, n_cells)
    units = len(limits)
    rates: dict[str, Rate] = {}
    counts = {name: np.zeros(units, np.int64) for name in ("n_episodes", "n_excluded", "n_short")}
    for limit in np.unique(limits):
        these, kept = limits == limit, labels.episode_index < limit
        members = membership[these]
        per_cell = {
            "n_episodes": np.bincount(cell[labels.ok & kept], minlength=n_cells),
            "n_excluded": np.bincount(cell[~labels.ok & kept], minlength=n_cells),
            "n_short": np.bincount(cell[labels.ok & short & kept], minlength=n_cells),
        }
        for name, c in per_cell.items():
            counts[name][these] = _count_over_members(members, c)
        for name, r in _cell_rates(labels, cell, n_cells, kept).items():
            pooled = rates.setdefault(name, Rate(k=np.zeros(units, np.int64), n=np.zeros(units, np.int64)))
            pooled.k[these] = _count_over_members(members, r.k)
            pooled.n[these] = _count_over_members(members, r.n)
    return rates, counts


def common_indices(labels: EpisodeLabels, chosen: np.ndarray) -> np.ndarray:
    """``chosen`` restricted to the episode indices that every (policy, pose, condition) cell among them has:
    the pose groups' rule (:func:`_episode_limits`) for any selection, e.g. the episodes of two policies compared
    over several poses."""
    cell, keys = group_codes([labels.policy[chosen], labels.pose[chosen], labels.condition[chosen]])
    ends = _cell_ends(cell, labels.episode_index[chosen], len(keys))
    limit = ends.min() if len(ends) else 0
    return chosen & (labels.episode_index < limit)


def _cell_ends(cell: np.ndarray, episode_index: np.ndarray, n_cells: int) -> np.ndarray:
    """Per cell, its largest episode index + 1."""
    ends = np.zeros(n_cells, np.int64)
    np.maximum.at(ends, cell, np.asarray(episode_index, np.int64) + 1)
    return ends


def _episode_limits(membership: np.ndarray, cell: np.ndarray, episode_index: np.ndarray, n_cells: int) -> np.ndarray:
    """Per unit, the episode indices its rates pool (``index < limit``): a cell pools all of its episodes, a
    group the indices below its smallest member cell's end (largest index + 1)."""
    ends = _cell_ends(cell, episode_index, n_cells)
    everything = np.iinfo(np.int64).max
    member = membership > 0
    shortest = np.where(member, ends, everything).min(axis=1)
    longest = np.where(member, ends, 0).max(axis=1)
    # Units whose cells all end alike (every cell, most groups) keep everything: one pass of the rates for them.
    return np.where(shortest < longest, shortest, everything)


def _cell_rates(labels: EpisodeLabels, cell: np.ndarray, n_cells: int, kept: np.ndarray) -> dict[str, Rate]:
    """Every behaviour rate per cell, over the ok episodes that are ``kept``."""
    scored = np.where(labels.ok & kept, cell, n_cells)  # the others go to an extra group, dropped at the end
    n_groups = n_cells + 1
    location = labels.apple_location
    rates = {
        "success": success_rate(labels.success, scored, n_groups),
        "right_hand_left_target": hand_attempt_rate(
            labels.hand, location, hand_side="right", apple_side="left", group=scored, n_groups=n_groups
        ),
        "left_hand_right_target": hand_attempt_rate(
            labels.hand, location, hand_side="left", apple_side="right", group=scored, n_groups=n_groups
        ),
        "wrong_hand": wrong_hand_rate(labels.wrong_hand, location, scored, n_groups),
        "bimanual_indecision": bimanual_indecision_rate(labels.bimanual_indecision, scored, n_groups),
    }
    return {name: rate[:n_cells] for name, rate in rates.items()}


def _in_group(pose: str, group: str) -> bool:
    return group == "all" or (pose in DIVERSIFIED_POSES) == (group == "diversified")


def _mean_over_members(membership: np.ndarray, per_cell: np.ndarray, axis: int = 0) -> np.ndarray:
    """Mean of ``per_cell`` over each unit's member cells, NaN cells left out (NaN if none is left).

    ``membership`` is (U, C) 0/1 and ``axis`` the cell axis of ``per_cell``; that axis becomes the unit axis.
    """
    moved = np.moveaxis(np.asarray(per_cell, dtype=np.float64), axis, -1)
    finite = np.isfinite(moved)
    totals = np.where(finite, moved, 0.0) @ membership.T
    count = finite.astype(np.float64) @ membership.T
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.moveaxis(totals / np.where(count > 0, count, np.nan), -1, axis)


def _count_over_members(membership: np.ndarray, per_cell: np.ndarray) -> np.ndarray:
    return np.rint(membership @ np.asarray(per_cell, dtype=np.float64)).astype(np.int64)


# --- the handprior.metrics/1 document --------------------------------------------------------------------------


def metrics_document(result: MetricsResult, control_hz: float | None) -> dict:
    """The ``handprior.metrics/1`` JSON document (DESIGN.md "Formats"); NaN becomes null."""
    params = result.params
    return {
        "schema": SCHEMA,
        "params": {"window": params.window, "t0": params.t0, "lam": params.lam, "eps": params.eps,
                   "control_hz": control_hz},
        "sigma": [_number(s) for s in result.sigma],
        "sigma_pool": {**params.sigma_pool.json(), "n_episodes": int(params.sigma_pool.mask(result.labels).sum())},
        "cells": [{"policy": c.policy, "pose": c.pose, "condition": c.condition, **_stats_fields(c.stats)}
                  for c in result.cells],
        "summary": {
            "pose_groups": {
                "diversified": list(DIVERSIFIED_POSES),
                "diagnostic": "every pose not in diversified",
                "aggregation": "mu, h_prior, h_target: mean over the group's poses (bootstrap over the same "
                "replicates); rates: pooled over the episode indices every pose of the group has",
            },
            "groups": [
                {"policy": g.policy, "condition": g.condition, "group": g.group, "poses": list(g.poses),
                 **_stats_fields(g.stats)}
                for g in result.groups
            ],
            "short_episodes": [
                {"policy": c.policy, "pose": c.pose, "condition": c.condition, "n": c.stats.n_short}
                for c in result.cells
                if c.stats.n_short
            ],
            "bootstrap": {"n": params.n_boot, "seed": params.seed, "resampling": "episodes within cell x location"},
        },
    }


def _stats_fields(s: CellStats) -> dict:
    return {
        "n_episodes": s.n_episodes,
        "n_excluded": s.n_excluded,
        "success_rate": _number(s.success.value),
        "success_ci95": _pair(s.success.ci95),
        "mu_left": _number(s.mu[0]),
        "mu_center": _number(s.mu[1]),
        "mu_right": _number(s.mu[2]),
        "h_prior": _number(s.h_prior),
        "h_prior_ci95": _pair(s.h_prior_ci95),
        "h_target": _number(s.h_target),
        "h_target_ci95": _pair(s.h_target_ci95),
        "right_hand_rate_left_target": _number(s.right_hand_left_target.value),
        "left_hand_rate_right_target": _number(s.left_hand_right_target.value),
        "wrong_hand_rate": _number(s.wrong_hand.value),
        "bimanual_indecision_rate": _number(s.bimanual_indecision.value),
    }


def _number(x) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


def _pair(pair) -> list[float | None] | None:
    lo, hi = _number(pair[0]), _number(pair[1])
    return None if lo is None or hi is None else [lo, hi]
