"""Cells, pose groups and the handprior.metrics/1 document, from arrays."""

from __future__ import annotations

import json

import numpy as np
import pytest

from handprior.embodiment import DOF, group_slice
from handprior.metrics.cells import (
    DIVERSIFIED_POSES,
    EpisodeLabels,
    MetricParams,
    compute_metrics,
    metrics_document,
    SigmaPool,
    pooled_sigma,
)
from handprior.metrics.handprior_score import RaggedSteps

CELL_KEYS = {
    "policy", "pose", "condition", "n_episodes", "n_excluded", "success_rate", "success_ci95", "mu_left",
    "mu_center", "mu_right", "h_prior", "h_prior_ci95", "h_target", "h_target_ci95",
    "right_hand_rate_left_target", "left_hand_rate_right_target", "wrong_hand_rate", "bimanual_indecision_rate",
}
PARAMS = MetricParams(window=20, n_boot=200)
RIGHT = np.r_[group_slice("right", "arm"), group_slice("right", "hand")]
LEFT = np.r_[group_slice("left", "arm"), group_slice("left", "hand")]


def make_batch(rng, rows: list[dict], length: int = 25):
    """Episodes from rows of label overrides; the apple's side moves twice as much (a target-following policy)."""
    qs, actions = [], []
    for row in rows:
        q = rng.normal(size=(length, DOF))
        delta = rng.normal(size=(length, DOF))
        delta[:, RIGHT if row.get("apple_location", "left") == "right" else LEFT] *= 2.0
        qs.append(q)
        actions.append(q + delta)
    defaults = dict(policy="A", pose="pose01", condition="none", apple_location="left", full_observation=True,
                    ok=True, success=1.0, hand="left", wrong_hand=0.0, bimanual_indecision=0.0)
    columns = {name: [row.get(name, default) for row in rows] for name, default in defaults.items()}
    labels = EpisodeLabels(episode_index=[row.get("episode_index", i) for i, row in enumerate(rows)], **columns)
    return labels, RaggedSteps.from_episodes(qs, actions)


def grid(policies=("A",), poses=("pose01", "teleop_default"), locations=("left", "center", "right"), n=6):
    return [
        dict(policy=p, pose=s, apple_location=x, episode_index=k, hand=x if x != "center" else "right",
             success=float(k % 2))
        for p in policies for s in poses for x in locations for k in range(n)
    ]


def test_one_cell_per_policy_pose_condition_and_groups():
    rng = np.random.default_rng(0)
    rows = grid(policies=("A", "B"))
    rows += [dict(r, condition="wrist_mask_right", full_observation=False) for r in grid(policies=("A",))]
    labels, steps = make_batch(rng, rows)
    result = compute_metrics(labels, steps, PARAMS)
    keys = [(c.policy, c.pose, c.condition) for c in result.cells]
    assert keys == sorted(set(keys)) and len(keys) == 6
    cell = result.cells[0]
    assert cell.stats.n_episodes == 18 and cell.stats.n_excluded == 0
    assert cell.stats.h_target > 0.2  # the apple's side moves more
    assert cell.stats.h_prior_ci95[0] <= cell.stats.h_prior <= cell.stats.h_prior_ci95[1]
    assert float(cell.stats.success.value) == pytest.approx(0.5)
    groups = {(g.policy, g.condition, g.group): g for g in result.groups}
    assert set(groups) == {(p, c, g) for p, c in [("A", "none"), ("B", "none"), ("A", "wrist_mask_right")]
                           for g in ("all", "diversified", "diagnostic")}
    assert groups[("A", "none", "diversified")].poses == ("pose01",)
    assert groups[("A", "none", "diagnostic")].poses == ("teleop_default",)
    everything = groups[("A", "none", "all")].stats
    per_pose = [c.stats for c in result.cells if (c.policy, c.condition) == ("A", "none")]
    assert everything.n_episodes == 36
    assert everything.h_prior == pytest.approx(np.mean([s.h_prior for s in per_pose]))
    assert int(everything.success.k) == sum(int(s.success.k) for s in per_pose)


def test_excluded_episodes_are_counted_and_leave_the_sigma_pool():
    rng = np.random.default_rng(1)
    rows = grid(n=4)
    labels, steps = make_batch(rng, rows)
    sigma = pooled_sigma(labels, steps, PARAMS)
    # Add a failed episode with wild actions, and masked episodes: neither may change σ.
    extra_rows = [dict(rows[0], episode_index=99, ok=False)] + [
        dict(r, condition="wrist_mask_both", full_observation=False) for r in rows[:3]
    ]
    extra_labels, extra_steps = make_batch(rng, extra_rows)
    extra_steps.a[:25] *= 1e6
    extra_steps.a[:3] = np.nan
    both = EpisodeLabels.concatenate([labels, extra_labels])
    both_steps = RaggedSteps(
        np.concatenate([steps.q, extra_steps.q]), np.concatenate([steps.a, extra_steps.a]),
        np.concatenate([steps.lengths, extra_steps.lengths]),
    )
    result = compute_metrics(both, both_steps, PARAMS)
    np.testing.assert_allclose(result.sigma, sigma, rtol=1e-12)
    none_cell = next(c for c in result.cells if (c.pose, c.condition) == ("pose01", "none"))
    assert none_cell.stats.n_excluded == 1 and none_cell.stats.n_episodes == 12
    assert np.isfinite(none_cell.stats.h_prior)
    masked = next(c for c in result.cells if c.condition == "wrist_mask_both")
    assert masked.stats.n_episodes == 3


def _joined(*batches):
    labels = EpisodeLabels.concatenate([b[0] for b in batches])
    steps = RaggedSteps(*(np.concatenate([getattr(b[1], f) for b in batches]) for f in ("q", "a", "lengths")))
    return labels, steps


def _episode_keys(result) -> list[tuple]:
    labels = result.labels
    return list(zip(labels.policy, labels.pose, labels.condition, labels.apple_location, labels.episode_index))


def test_the_sigma_pool_keeps_its_episodes_whatever_else_is_scored():
    """The issue's complaint: adding the expert's, an intervention's, a composition run's or later episodes to
    the sources changed every episode's H. With the study's pool they stay out of σ, so H is unchanged."""
    rng = np.random.default_rng(5)
    learned = make_batch(rng, grid(policies=("A", "B"), n=4))
    pool = SigmaPool(outside=frozenset({"expert", "C"}), episodes=(0, 4))
    params = MetricParams(window=20, n_boot=20, sigma_pool=pool)
    alone = compute_metrics(*learned, params)
    extra = make_batch(rng, grid(policies=("expert", "C"), n=4)
                       + [dict(r, condition="pose01+swap") for r in grid(policies=("A",), poses=("pose01",))]
                       + [dict(r, episode_index=10 + r["episode_index"]) for r in grid(policies=("B",))])
    extra[1].a[:] *= 50.0  # far larger movements: any of them in the pool would move σ
    both = compute_metrics(*_joined(learned, extra), params)
    np.testing.assert_allclose(both.sigma, alone.sigma, rtol=1e-12)
    h_both = dict(zip(_episode_keys(both), both.scores.h))
    for k, h in zip(_episode_keys(alone), alone.scores.h):
        assert h_both[k] == pytest.approx(h, rel=1e-12, abs=1e-15)
    # Without the rule every full-observation episode enters, and the same episodes' H moves.
    everything = compute_metrics(*_joined(learned, extra), MetricParams(window=20, n_boot=20))
    assert not np.allclose(everything.sigma, alone.sigma, rtol=1e-3)


def test_the_sigma_pool_rule_and_its_fallback():
    rng = np.random.default_rng(6)
    rows = grid(policies=("A", "expert"), n=3) + [dict(r, condition="wrist_mask_left", full_observation=False)
                                                  for r in grid(policies=("A",), n=3)]
    rows[0]["ok"] = False
    labels, _ = make_batch(rng, rows)
    mask = SigmaPool(outside=frozenset({"expert"}), episodes=(1, 3)).mask(labels)
    chosen = set(zip(labels.policy[mask], labels.condition[mask], labels.episode_index[mask]))
    assert chosen == {("A", "none", k) for k in (1, 2)} and not mask[0]
    # Only the expert: its ok full-observation episodes are the pool rather than none.
    only_expert = SigmaPool(outside=frozenset({"A", "expert"})).mask(labels)
    assert only_expert.tolist() == (labels.ok & labels.full_observation).tolist()


def test_supplied_sigma_is_used():
    rng = np.random.default_rng(2)
    labels, steps = make_batch(rng, grid(n=3))
    sigma = np.full(DOF, 0.5)
    assert compute_metrics(labels, steps, PARAMS, sigma=sigma).sigma.tolist() == sigma.tolist()
    with pytest.raises(ValueError, match="28"):
        compute_metrics(labels, steps, PARAMS, sigma=np.ones(27))


def test_document_schema_nulls_and_order_independence():
    rng = np.random.default_rng(3)
    rows = grid(poses=DIVERSIFIED_POSES[:2] + ("zero",), n=3)
    rows += [dict(policy="A", pose="left_only", apple_location="left", episode_index=k, success=1.0) for k in range(3)]
    labels, steps = make_batch(rng, rows)
    labels = EpisodeLabels(**{**vars(labels), "bimanual_indecision": np.full(len(labels), np.nan)})
    doc = metrics_document(compute_metrics(labels, steps, PARAMS), control_hz=20.0)
    text = json.dumps(doc, allow_nan=False)
    assert set(doc) == {"schema", "params", "sigma", "sigma_pool", "cells", "summary"}
    assert doc["schema"] == "handprior.metrics/1"
    assert doc["params"] == {"window": 20, "t0": 0, "lam": 1.0, "eps": 1e-8, "control_hz": 20.0}
    assert len(doc["sigma"]) == DOF
    for cell in doc["cells"]:
        assert set(cell) == CELL_KEYS
        assert cell["bimanual_indecision_rate"] is None
    left_only = next(c for c in doc["cells"] if c["pose"] == "left_only")
    assert left_only["mu_right"] is None and left_only["h_prior"] is None and left_only["h_prior_ci95"] is None
    assert left_only["left_hand_rate_right_target"] is None and left_only["success_rate"] == 1.0
    group_names = {g["group"]: g for g in doc["summary"]["groups"]}
    assert group_names["diversified"]["poses"] == ["pose01", "pose02"]
    assert sorted(group_names["diagnostic"]["poses"]) == ["left_only", "zero"]
    # left_only has no right target: it does not enter the diagnostic H_prior, which equals zero's.
    zero = next(c for c in doc["cells"] if c["pose"] == "zero")
    assert group_names["diagnostic"]["h_prior"] == pytest.approx(zero["h_prior"])

    shuffled = rng.permutation(len(labels))
    offsets = steps.offsets
    q = np.concatenate([steps.q[offsets[i] : offsets[i] + steps.lengths[i]] for i in shuffled])
    a = np.concatenate([steps.a[offsets[i] : offsets[i] + steps.lengths[i]] for i in shuffled])
    reordered = compute_metrics(labels.take(shuffled), RaggedSteps(q, a, steps.lengths[shuffled]), PARAMS)
    again = json.loads(json.dumps(metrics_document(reordered, control_hz=20.0)))
    assert_same_document(json.loads(text), again)


def assert_same_document(mine, theirs) -> None:
    """Equal structure and values, floats up to rounding (σ sums the pool in another order)."""
    if isinstance(mine, dict):
        assert mine.keys() == theirs.keys()
        for key in mine:
            assert_same_document(mine[key], theirs[key])
    elif isinstance(mine, list):
        assert len(mine) == len(theirs)
        for a, b in zip(mine, theirs):
            assert_same_document(a, b)
    elif isinstance(mine, float):
        assert theirs == pytest.approx(mine, rel=1e-9, abs=1e-12)
    else:
        assert theirs == mine


def test_short_episodes_are_scored_and_listed():
    rng = np.random.default_rng(4)
    labels, steps = make_batch(rng, grid(n=2), length=10)
    doc = metrics_document(compute_metrics(labels, steps, MetricParams(window=20, n_boot=50)), control_hz=None)
    assert doc["params"]["control_hz"] is None
    assert sum(item["n"] for item in doc["summary"]["short_episodes"]) == len(labels)
    assert all(c["h_prior"] is not None for c in doc["cells"])


def test_a_pose_group_pools_the_episodes_every_pose_has_and_a_cell_keeps_its_extra_episodes():
    """A probe adds confirmation episodes to one pose (here teleop_default: episodes 6–17, all failures): its cell
    counts them, but the groups pool episodes 0–5 of every pose, so that pose does not weigh three times."""
    rng = np.random.default_rng(1)
    rows = grid(poses=("pose01", "pose02", "teleop_default", "right_sim"), n=6)
    rows += [dict(policy="A", pose="teleop_default", apple_location=x, episode_index=k, hand="none", success=0.0)
             for x in ("left", "center", "right") for k in range(6, 18)]
    labels, steps = make_batch(rng, rows)
    result = compute_metrics(labels, steps, PARAMS)
    cells = {c.pose: c.stats for c in result.cells}
    groups = {g.group: g.stats for g in result.groups}
    assert cells["teleop_default"].n_episodes == 54 and int(cells["teleop_default"].success.n) == 54
    assert int(cells["teleop_default"].success.k) == 9, "its first 18 episodes succeed half the time"
    everything = groups["all"]
    assert everything.n_episodes == 4 * 18 and int(everything.success.n) == 4 * 18
    assert float(everything.success.value) == pytest.approx(0.5), "each pose at its episodes 0-5: half succeed"
    assert int(groups["diagnostic"].success.n) == 2 * 18 and int(groups["diversified"].success.n) == 2 * 18


def test_a_before_after_comparison_pools_the_indices_every_pose_has():
    """Fig. 4's pooled row: 'after' was probed further at teleop_default (episodes 6–17, all failures); pooled over
    the poses, both policies count episodes 0–5 of every pose, and the paired test pairs those."""
    from handprior.report.analyses import Cells, compare_policies

    rng = np.random.default_rng(2)
    rows = grid(policies=("before", "after"), poses=("pose01", "teleop_default"), n=6)
    rows += [dict(policy="after", pose="teleop_default", apple_location=x, episode_index=k, hand="none", success=0.0)
             for x in ("left", "center", "right") for k in range(6, 18)]
    labels, steps = make_batch(rng, rows)
    result = compute_metrics(labels, steps, PARAMS)
    comparison = compare_policies(Cells(result, []), result.labels, "before", "after")
    at_pose = {c.pose: c for c in comparison.per_pose}
    assert int(at_pose["teleop_default"].after.n) == 54, "the pose's row keeps its cell"
    assert (int(comparison.before_mean.n), int(comparison.after_mean.n)) == (36, 36)
    assert float(comparison.after_mean.value) == pytest.approx(0.5)
    assert comparison.test.n_pairs == 36


def test_common_indices_are_those_every_cell_has_not_every_pose():
    """'before' has episodes 0–17 at every pose, 'after' 0–5: pooled over the poses both count episodes 0–5 (a
    limit per pose would keep all 18 of 'before', since each pose has an episode 17)."""
    from handprior.metrics.cells import common_indices

    rows = grid(policies=("before",), n=18) + grid(policies=("after",), n=6)
    labels, _ = make_batch(np.random.default_rng(3), rows)
    kept = common_indices(labels, np.ones(len(labels), bool))
    assert kept.sum() == 2 * 2 * 3 * 6 and labels.episode_index[kept].max() == 5
    only_before = labels.policy == "before"
    assert common_indices(labels, only_before).sum() == 2 * 3 * 18, "one policy alone keeps its own episodes"
