"""Throughput of every metric on 1 000 000 steps (8 000 episodes × 125 steps), against a per-episode Python loop.

Prints one JSON object: the best-of-``--repeats`` time of each vectorised metric and their total, the end-to-end
``compute_metrics`` time (everything ``handprior metrics`` computes after reading), the time of a straightforward
loop over episodes / cells / pairs / queries computing the same metrics, and the ratio. Goal: the vectorised
total ≤ 1 s. Representations: one unmasked and three wrist-masked 64-D vectors per policy query, one query
every 8 steps.

    python benchmarks/metrics_throughput.py [--episodes 8000] [--steps 125] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
from scipy.stats import binomtest

from handprior.embodiment import DOF, GROUPS, group_slice
from handprior.metrics import bootstrap, cells, handprior_score as hps, paired, rates, representation
from handprior.metrics.grouping import group_codes
from handprior.vocabulary import APPLE_LOCATIONS, HAND_LABELS, SIDES

POLICIES = [f"P{i}" for i in range(8)]
POSES = [f"pose{i:02d}" for i in range(1, 9)] + ["pose_mean", "zero", "teleop_default", "right_sim", "left_sim",
                                                  "left_real", "right_real", "dataset_mean", "synthetic_unseen"]
LOCATIONS = np.array(APPLE_LOCATIONS)
HANDS = np.array(HAND_LABELS)


def synthetic(n_episodes: int, n_steps: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n_episodes * n_steps, DOF)).astype(np.float32)
    a = q + rng.normal(scale=0.1, size=q.shape).astype(np.float32)
    labels = cells.EpisodeLabels(
        policy=np.array(POLICIES)[rng.integers(0, len(POLICIES), n_episodes)],
        pose=np.array(POSES)[rng.integers(0, len(POSES), n_episodes)],
        condition=np.full(n_episodes, "none"),
        apple_location=LOCATIONS[rng.integers(0, 3, n_episodes)],
        episode_index=np.arange(n_episodes),
        full_observation=np.ones(n_episodes, dtype=bool),
        ok=rng.random(n_episodes) > 0.01,
        success=(rng.random(n_episodes) < 0.6).astype(float),
        hand=HANDS[rng.integers(0, 4, n_episodes)],
        wrong_hand=(rng.random(n_episodes) < 0.2).astype(float),
        bimanual_indecision=(rng.random(n_episodes) < 0.1).astype(float),
    )
    return labels, hps.RaggedSteps(q=q, a=a, lengths=np.full(n_episodes, n_steps))


def best_of(repeats: int, fn):
    best, result = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def vectorised(labels, steps, params: cells.MetricParams, rep, repeats: int) -> tuple[dict[str, float], float]:
    times: dict[str, float] = {}

    def timed(name, fn):
        times[name], value = best_of(repeats, fn)
        return value

    window = hps.DecisionWindow(T=params.window, t0=params.t0)
    pool = labels.full_observation & labels.ok
    sigma = timed("sigma (incl. delta_a = a - q)", lambda: hps.pooled_scale(steps, window, pool))
    scores = timed("M, A_S, H_raw, H (incl. delta_a = a - q)",
                   lambda: hps.score_episodes(steps, sigma, window, params.lam, params.eps))
    h = scores.h
    cell, keys = timed("cells_grouping", lambda: group_codes([labels.policy, labels.pose, labels.condition]))
    mu = timed("mu_x", lambda: hps.target_means(h, labels.apple_location, cell, len(keys)))
    timed("h_prior_h_target", lambda: (hps.h_prior(mu), hps.h_target(mu)))
    timed("bootstrap_mu_h_prior_h_target_ci95", lambda: [
        bootstrap.percentile_interval(f(reps))
        for reps in [bootstrap.target_mean_replicates(h, labels.apple_location, cell, len(keys), params.n_boot)]
        for f in (lambda r: r, hps.h_prior, hps.h_target)
    ])
    n = len(keys)
    timed("rates_with_wilson", lambda: [r.ci95 for r in (
        rates.success_rate(labels.success, cell, n),
        *(rates.hand_attempt_rate(labels.hand, labels.apple_location, hand_side=hand, apple_side=apple, group=cell,
                                  n_groups=n) for hand, apple in (("right", "left"), ("left", "right"))),
        rates.wrong_hand_rate(labels.wrong_hand, labels.apple_location, cell, n),
        rates.bimanual_indecision_rate(labels.bimanual_indecision, cell, n),
    )])
    timed("paired_mcnemar_and_difference", lambda: paired_comparison(labels, h, params.n_boot))
    timed("representation_cosine_distances", lambda: representation.distance_curve(
        *(lambda d: (d.t, d.distance))(representation.masked_distances(*rep))))
    end_to_end, _ = best_of(repeats, lambda: cells.compute_metrics(labels, steps, params))
    return times, end_to_end


def paired_comparison(labels, h, n_boot: int):
    """The first half of the episodes as baseline, the second as intervention, matched by episode k."""
    half = len(labels) // 2
    k = labels.episode_index % half
    ib, it = paired.match_pairs([k[:half]], [k[half:]])
    it = it + half
    return (paired.mcnemar_exact(labels.success[ib] == 1, labels.success[it] == 1),
            paired.paired_difference(h[ib], h[it], n_boot))


def representation_batch(n_episodes: int, queries_per_episode: int, dim: int = 64, seed: int = 1):
    """Per query: one unmasked and three wrist-masked representations (one name, ``dim`` values)."""
    rng = np.random.default_rng(seed)
    n_queries = n_episodes * queries_per_episode
    episode = np.repeat(np.arange(n_episodes), queries_per_episode * 4)
    t = np.tile(np.repeat(np.arange(queries_per_episode) * 8, 4), n_episodes)
    mask = np.tile(np.array(["none", "left", "right", "both"]), n_queries)
    values = rng.normal(size=(n_queries * 4, dim)).astype(np.float32)
    return episode, t, mask, values


def naive_loop(labels, steps, params: cells.MetricParams, rep) -> float:
    """The same metrics as :func:`vectorised` with plain loops over episodes, cells, pairs and queries (numpy only
    inside one episode, cell or query)."""
    start = time.perf_counter()
    T, t0 = params.window, params.t0
    per_episode = [
        steps.a[o + t0 : o + min(n, t0 + T)].astype(np.float64) - steps.q[o + t0 : o + min(n, t0 + T)]
        for o, n in zip(steps.offsets, steps.lengths)
    ]
    sigma = np.concatenate([d for d, keep in zip(per_episode, labels.full_observation & labels.ok) if keep]).std(axis=0)
    h = np.full(len(labels), np.nan)
    for e, delta in enumerate(per_episode):
        activity = []
        for side in SIDES:
            m = [np.sqrt(np.mean((delta[:, group_slice(side, g)] / (sigma[group_slice(side, g)] + params.eps)) ** 2,
                                 axis=1)) for g in GROUPS]
            activity.append(np.mean(m[0] + params.lam * m[1]))
        h[e] = (activity[1] - activity[0]) / (activity[1] + activity[0] + params.eps)

    by_cell: dict[tuple, dict[str, list[float]]] = {}
    counts: dict[tuple, list[int]] = {}
    for e in range(len(labels)):
        if not labels.ok[e]:
            continue
        key = (labels.policy[e], labels.pose[e], labels.condition[e])
        by_cell.setdefault(key, {x: [] for x in APPLE_LOCATIONS})[labels.apple_location[e]].append(h[e])
        c = counts.setdefault(key, [0] * 10)
        location, hand = labels.apple_location[e], labels.hand[e]
        c[0] += labels.success[e] == 1
        c[1] += 1
        if location == "left" and hand != "none":
            c[2] += hand == "right"
            c[3] += 1
        if location == "right" and hand != "none":
            c[4] += hand == "left"
            c[5] += 1
        if location != "center":
            c[6] += labels.wrong_hand[e] == 1
            c[7] += 1
        c[8] += labels.bimanual_indecision[e] == 1
        c[9] += 1
    rng = np.random.default_rng(0)
    for key, by_location in by_cell.items():
        mu = {x: np.mean(v) if v else np.nan for x, v in by_location.items()}
        _ = (mu["left"] + mu["right"]) / 2, (mu["right"] - mu["left"]) / 2
        for k, n in zip(counts[key][0::2], counts[key][1::2]):
            rates.wilson_interval(k, n)
        m = {x: rng.choice(v, (params.n_boot, len(v))).mean(axis=1) if v else np.full(params.n_boot, np.nan)
             for x, v in by_location.items()}
        np.percentile(np.stack([m["left"], m["center"], m["right"], (m["left"] + m["right"]) / 2,
                                (m["right"] - m["left"]) / 2]), [2.5, 97.5], axis=1)

    half = len(labels) // 2
    baseline = {int(labels.episode_index[e]) % half: e for e in range(half)}
    pairs = [(baseline[int(labels.episode_index[e]) % half], e) for e in range(half, len(labels))
             if int(labels.episode_index[e]) % half in baseline]
    b = sum(labels.success[i] == 1 and labels.success[j] != 1 for i, j in pairs)
    c = sum(labels.success[i] != 1 and labels.success[j] == 1 for i, j in pairs)
    binomtest(min(b, c), b + c, 0.5)
    d = np.array([h[j] - h[i] for i, j in pairs])
    np.percentile(rng.choice(d, (params.n_boot, len(d))).mean(axis=1), [2.5, 97.5])

    episode, t, mask, values = rep
    distances: dict[int, list[float]] = {}
    for first in range(0, len(mask), 4):  # one query: its unmasked row, then the three masked rows
        full = values[first].astype(np.float64)
        for row in range(first + 1, first + 4):
            other = values[row].astype(np.float64)
            distance = 1 - full @ other / (np.linalg.norm(full) * np.linalg.norm(other))
            distances.setdefault(int(t[row]), []).append(distance)
    _ = {k: np.mean(v) for k, v in distances.items()}
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=8000)
    parser.add_argument("--steps", type=int, default=125)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    labels, steps = synthetic(args.episodes, args.steps)
    params = cells.MetricParams()
    rep = representation_batch(args.episodes, queries_per_episode=args.steps // 8)
    times, end_to_end = vectorised(labels, steps, params, rep, args.repeats)
    total = sum(times.values())
    loop = naive_loop(labels, steps, params, rep)
    print(json.dumps({
        "benchmark": "metrics_throughput",
        "episodes": args.episodes,
        "steps_per_episode": args.steps,
        "steps": args.episodes * args.steps,
        "params": {"window": params.window, "t0": params.t0, "lam": params.lam, "n_boot": params.n_boot},
        "cells": len(group_codes([labels.policy, labels.pose, labels.condition])[1]),
        "seconds_per_metric": {k: round(v, 4) for k, v in times.items()},
        "representations": {"queries": len(rep[2]) // 4, "masks_per_query": 3, "dim": rep[3].shape[1]},
        "vectorised_total_s": round(total, 4),
        "compute_metrics_end_to_end_s": round(end_to_end, 4),
        "per_episode_loop_s": round(loop, 3),
        "speedup_loop_over_vectorised": round(loop / total, 1),
        "goal_s": 1.0,
        "meets_goal": bool(total <= 1.0),
        "machine": {"python": platform.python_version(), "numpy": np.__version__, "cpus": os.cpu_count(),
                    "load_average_1min_at_end": round(os.getloadavg()[0], 2)},
    }, indent=2))


if __name__ == "__main__":
    main()
