"""HandPriorScore equations: known answers and properties (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from handprior.embodiment import DOF, group_slice
from handprior.metrics.handprior_score import (
    DecisionWindow,
    RaggedSteps,
    h_prior,
    h_target,
    hand_prior_score,
    location_codes,
    normalization_scale,
    pooled_scale,
    rms_magnitude,
    score_episodes,
    side_activity,
    target_means,
    window_deltas,
)

LEFT = np.r_[group_slice("left", "arm"), group_slice("left", "hand")]
RIGHT = np.r_[group_slice("right", "arm"), group_slice("right", "hand")]
SWAP_SIDES = np.r_[RIGHT[:7], LEFT[:7], RIGHT[7:], LEFT[7:]]
"""Column permutation exchanging the left and right 7-D groups (arm with arm, hand with hand)."""


def random_steps(rng: np.random.Generator, lengths, scale_left=1.0, scale_right=1.0) -> RaggedSteps:
    n = int(np.sum(lengths))
    q = rng.normal(size=(n, DOF))
    delta = rng.normal(size=(n, DOF))
    delta[:, LEFT] *= scale_left
    delta[:, RIGHT] *= scale_right
    return RaggedSteps(q=q, a=q + delta, lengths=np.asarray(lengths))


def scores_with_pooled_sigma(steps: RaggedSteps, window: DecisionWindow, lam=1.0, eps=1e-8):
    sigma = pooled_scale(steps, window)
    return score_episodes(steps, sigma, window, lam, eps), sigma


def test_hand_computed_example():
    # Two steps, σ = 1, ε = 0. Step 0: left arm Δa = 1 on every joint, right hand Δa = 2; step 1: no motion.
    q = np.zeros((2, DOF))
    a = np.zeros((2, DOF))
    a[0, group_slice("left", "arm")] = 1.0
    a[0, group_slice("right", "hand")] = 2.0
    deltas = window_deltas(RaggedSteps(q, a, [2]), DecisionWindow(T=2))
    magnitude = rms_magnitude(deltas.delta, np.ones(DOF), eps=0.0)
    assert magnitude[0].tolist() == [[1.0, 0.0], [0.0, 2.0]]  # [side][group]
    assert side_activity(magnitude, deltas.episode, deltas.counts, lam=0.5).tolist() == [[0.5, 0.5]]
    activity = side_activity(magnitude, deltas.episode, deltas.counts, lam=1.0)
    assert activity.tolist() == [[0.5, 1.0]]
    assert hand_prior_score(activity, eps=0.0)[0] == pytest.approx(1 / 3)


def test_rms_magnitude_normalizes_each_joint_by_its_sigma():
    delta = np.zeros((1, DOF))
    delta[0, group_slice("right", "arm").start] = 3.0  # one joint of seven
    sigma = np.ones(DOF)
    sigma[group_slice("right", "arm").start] = 1.5
    m = rms_magnitude(delta, sigma, eps=0.0)
    assert m[0, 1, 0] == pytest.approx(np.sqrt(2.0**2 / 7))
    assert m[0, 0].tolist() == [0.0, 0.0] and m[0, 1, 1] == 0.0


def test_only_the_right_side_moves_gives_plus_one():
    rng = np.random.default_rng(0)
    pool = random_steps(rng, [50, 50])  # both sides move in the pool, so σ is not degenerate
    right_only = random_steps(rng, [60])
    right_only.a[:, LEFT] = right_only.q[:, LEFT]
    steps = RaggedSteps.from_episodes([pool.q, right_only.q], [pool.a, right_only.a])
    steps = RaggedSteps(steps.q, steps.a, [50, 50, 60])
    scores, _ = scores_with_pooled_sigma(steps, DecisionWindow(T=120))
    assert scores.activity[2, 0] == 0.0
    assert scores.h[2] == pytest.approx(1.0, abs=1e-7)
    assert scores.h_raw[2] == pytest.approx(scores.activity[2, 1])


def test_mirrored_episodes_have_zero_prior():
    rng = np.random.default_rng(1)
    left_target = random_steps(rng, [40] * 10, scale_left=2.0)
    mirrored = RaggedSteps(left_target.q[:, SWAP_SIDES], left_target.a[:, SWAP_SIDES], left_target.lengths)
    steps = RaggedSteps(
        np.concatenate([left_target.q, mirrored.q]), np.concatenate([left_target.a, mirrored.a]), [40] * 20
    )
    scores, _ = scores_with_pooled_sigma(steps, DecisionWindow(T=30))
    location = np.array(["left"] * 10 + ["right"] * 10)
    mu = target_means(scores.h, location, np.zeros(20, dtype=int), 1)
    assert mu[0, 0] < -0.2  # the left side moves more on left targets
    assert h_prior(mu)[0] == pytest.approx(0.0, abs=1e-12)
    assert h_target(mu)[0] == pytest.approx(-mu[0, 0])
    assert np.isnan(mu[0, 1])  # no centre episodes


def test_target_following_policy_responds_and_ignoring_policy_does_not():
    rng = np.random.default_rng(2)
    n = 40
    location = np.array(["left"] * n + ["right"] * n)

    def policy_mu(scales: list[tuple[float, float]]) -> np.ndarray:
        episodes = [random_steps(rng, [30], *scale) for scale in scales]
        steps = RaggedSteps.from_episodes([e.q for e in episodes], [e.a for e in episodes])
        scores, _ = scores_with_pooled_sigma(steps, DecisionWindow(T=30))
        return target_means(scores.h, location, np.zeros(2 * n, dtype=int), 1)

    # Follows the apple: the apple's side moves three times as much as the other.
    follower = policy_mu([(3.0, 1.0)] * n + [(1.0, 3.0)] * n)
    assert h_target(follower)[0] > 0.3
    assert abs(h_prior(follower)[0]) < 0.05
    # Ignores the apple: the same behaviour whatever the target.
    ignorer = policy_mu([(1.0, 2.0)] * (2 * n))
    assert abs(h_target(ignorer)[0]) < 0.05
    # Identical behaviour at both targets gives exactly zero responsiveness.
    h = np.linspace(-0.5, 0.9, n)
    same = target_means(np.r_[h, h], location, np.zeros(2 * n, dtype=int), 1)
    assert h_target(same)[0] == 0.0 and h_prior(same)[0] == pytest.approx(h.mean())
    only_left = target_means(h, location[:n], np.zeros(n, dtype=int), 1)
    assert np.isnan(h_target(only_left)[0]) and np.isnan(h_prior(only_left)[0])


def test_window_selects_steps_and_flags_short_episodes():
    q = np.zeros((10 + 4, DOF))
    a = np.zeros_like(q)
    a[5:10, RIGHT] = 1.0  # episode 0 moves its right side only at t = 5..9
    a[10:14, LEFT] = 1.0  # episode 1 (4 steps) moves its left side throughout
    steps = RaggedSteps(q, a, [10, 4])
    deltas = window_deltas(steps, DecisionWindow(T=5, t0=0))
    assert deltas.counts.tolist() == [5, 4] and deltas.short.tolist() == [False, True]
    scores = score_episodes(steps, np.ones(DOF), DecisionWindow(T=5, t0=0))
    assert scores.short.tolist() == [False, True]
    assert scores.h[0] == 0.0  # nothing moved inside the window
    assert scores.h[1] == pytest.approx(-1.0, abs=1e-7)
    # A short episode averages over the steps it has: A_L = M_arm + M_hand = 2 per step.
    assert scores.activity[1, 0] == pytest.approx(2.0)
    later = score_episodes(steps, np.ones(DOF), DecisionWindow(T=5, t0=5))
    assert later.h[0] == pytest.approx(1.0, abs=1e-7)
    assert later.window_steps.tolist() == [5, 0] and np.isnan(later.h[1])


def test_sigma_is_the_population_std_over_the_pool_window_steps():
    rng = np.random.default_rng(3)
    steps = random_steps(rng, [12, 7, 20])
    window = DecisionWindow(T=10, t0=1)
    expected_rows = np.r_[1:11, 12 + 7 + 1 : 12 + 7 + 11]
    expected = np.std(steps.a[expected_rows] - steps.q[expected_rows], axis=0)
    np.testing.assert_allclose(pooled_scale(steps, window, np.array([True, False, True])), expected, rtol=1e-12)
    with pytest.raises(ValueError, match="pool is empty"):
        pooled_scale(steps, window, np.zeros(3, dtype=bool))


def test_blocks_of_whole_episodes_give_the_same_scores(monkeypatch):
    import handprior.metrics.handprior_score as hps

    rng = np.random.default_rng(4)
    steps = random_steps(rng, rng.integers(1, 40, size=50))
    window = DecisionWindow(T=25, t0=2)
    sigma = pooled_scale(steps, window)
    scores = score_episodes(steps, sigma, window)
    assert len(steps.blocks()) == 1
    small = steps.blocks(max_rows=64)
    assert small[0][0] == 0 and small[-1][1] == 50 and all(a[1] == b[0] for a, b in zip(small, small[1:]))
    monkeypatch.setattr(hps, "BLOCK_ROWS", 64)
    assert len(steps.blocks()) > 5
    np.testing.assert_allclose(pooled_scale(steps, window), sigma, rtol=1e-12)
    blocked = score_episodes(steps, sigma, window)
    np.testing.assert_allclose(blocked.h, scores.h, rtol=1e-12)
    np.testing.assert_array_equal(blocked.window_steps, scores.window_steps)
    single = window_deltas(steps, window).delta
    in_two = normalization_scale([single[:100], single[100:]])
    np.testing.assert_allclose(in_two, normalization_scale(single), rtol=1e-12)


def test_location_codes_reject_unknown_locations():
    assert location_codes(np.array(["left", "right", "center"])).tolist() == [0, 2, 1]
    with pytest.raises(ValueError, match="'middle'"):
        location_codes(np.array(["left", "middle"]))


episode_batches = st.tuples(
    st.integers(0, 2**32 - 1),
    st.lists(st.integers(1, 25), min_size=2, max_size=6),
    st.integers(1, 20),
    st.integers(0, 5),
)


@settings(max_examples=60, deadline=None)
@given(batch=episode_batches, joint=st.integers(0, DOF - 1), factor=st.floats(0.05, 20.0), negate=st.booleans())
def test_scaling_one_joint_leaves_h_unchanged_once_sigma_is_reestimated(batch, joint, factor, negate):
    seed, lengths, T, t0 = batch
    rng = np.random.default_rng(seed)
    steps = random_steps(rng, lengths)
    window = DecisionWindow(T=T, t0=t0)
    if window_deltas(steps, window).delta.shape[0] < 2:
        return
    # Exact with ε = 0; with ε > 0 it holds up to terms of order ε/σ.
    h, _ = scores_with_pooled_sigma(steps, window, eps=0.0)
    a = steps.a.copy()
    a[:, joint] = steps.q[:, joint] + (-factor if negate else factor) * (steps.a[:, joint] - steps.q[:, joint])
    h_scaled, _ = scores_with_pooled_sigma(RaggedSteps(steps.q, a, steps.lengths), window, eps=0.0)
    np.testing.assert_allclose(h_scaled.h, h.h, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(batch=episode_batches, lam=st.floats(0.0, 3.0))
def test_swapping_left_and_right_flips_the_sign_of_h(batch, lam):
    seed, lengths, T, t0 = batch
    rng = np.random.default_rng(seed)
    steps = random_steps(rng, lengths, scale_left=float(rng.uniform(0.5, 2)))
    window = DecisionWindow(T=T, t0=t0)
    if window_deltas(steps, window).delta.shape[0] < 2:
        return
    scores, sigma = scores_with_pooled_sigma(steps, window, lam=lam)
    swapped = RaggedSteps(steps.q[:, SWAP_SIDES], steps.a[:, SWAP_SIDES], steps.lengths)
    swapped_scores, swapped_sigma = scores_with_pooled_sigma(swapped, window, lam=lam)
    np.testing.assert_allclose(swapped_sigma, sigma[SWAP_SIDES], rtol=1e-12)
    np.testing.assert_allclose(swapped_scores.h, -scores.h, atol=1e-12)
    np.testing.assert_allclose(swapped_scores.activity, scores.activity[:, ::-1], rtol=1e-12)
