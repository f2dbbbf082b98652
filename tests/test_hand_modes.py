"""The early hand mode: constructed grasp-site trajectories pin it (left first, right first, both, neither, a late
switch), and the four-category tables and the paper's hand rates count what they should."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from handprior.embodiment import group_slice
from handprior.evaluation.store import EPISODES_SCHEMA, RolloutStore, read_episodes
from handprior.metrics.hand_modes import (
    HAND_BIAS_FLOOR,
    activity_bias_without_hand_bias,
    h_sign_agreement,
    hand_mode_counts,
    joint_contributions,
    paper_hand_rate,
)
from handprior.metrics.handprior_score import DecisionWindow, RaggedSteps, pooled_scale, score_episodes
from handprior.sim.labels import (
    APPROACH_RADIUS,
    INDECISION_WINDOW,
    HAND_MODE_MARGIN,
    HAND_MODE_TIE_STEPS,
    Labeller,
    StepFacts,
)
from handprior.vocabulary import APPLE_LOCATIONS, SIDES

APPLE = np.array([0.30, 0.10, 0.80])
START = {"left": APPLE + [0.0, 0.0, 0.30], "right": APPLE + [0.0, -0.30, 0.10]}
"""Both grasp sites start 30 cm or more from the apple."""


def towards(hand: str, fraction: float) -> np.ndarray:
    """``hand``'s site ``fraction`` of the way from its start to the apple centre."""
    return START[hand] + fraction * (APPLE - START[hand])


def facts(left: float, right: float) -> StepFacts:
    """A step whose sites are at the given fractions of their way to the apple; nothing touches it."""
    return StepFacts(
        apple_position=APPLE.copy(),
        site_position={"left": towards("left", left), "right": towards("right", right)},
        hand_contact={"left": False, "right": False},
        apple_on_plate=False, apple_on_support=True, lifted=False, over_plate=False, off_table=False,
    )


def label_of(trajectory: list[tuple[float, float]], window: int = INDECISION_WINDOW):
    labeller = Labeller("left", window)
    for left, right in trajectory:
        labeller.update(facts(left, right))
    return labeller.finish()


def ramp(n: int, start: int = 0, speed: float = 0.02) -> list[float]:
    """Fractions of the way to the apple: still until ``start``, then ``speed`` of the way per step (≤ 1)."""
    return [min(1.0, max(0, t - start) * speed) for t in range(n)]


def test_left_first_is_left_and_arrives_left():
    label = label_of(list(zip(ramp(80), [0.0] * 80)))
    assert label.hand_mode == "left"
    assert label.hand == "left"
    # 2 % of 30 cm per step: the 3 cm margin is passed at step 5, the 6 cm arrival later
    assert label.hand_mode_step == 5
    assert label.first_attempt_step > label.hand_mode_step


def test_right_first_is_right():
    label = label_of(list(zip(ramp(80, start=30), ramp(80, start=10))))
    assert label.hand_mode == "right"
    assert label.hand == "right"


def test_both_together_is_bimanual():
    label = label_of(list(zip(ramp(80, start=10), ramp(80, start=10 + HAND_MODE_TIE_STEPS // 2))))
    assert label.hand_mode == "bimanual"


def test_the_second_hand_after_the_tie_steps_leaves_the_first():
    label = label_of(list(zip(ramp(80, start=10), ramp(80, start=10 + HAND_MODE_TIE_STEPS + 5))))
    assert label.hand_mode == "left"


def test_neither_is_undecided_and_arrives_nowhere():
    # both sites wander by less than the margin: 2.5 cm of 30 cm and back
    wobble = [0.08 * np.sin(t / 7) ** 2 for t in range(150)]
    label = label_of(list(zip(wobble, wobble[::-1])))
    assert 0.08 * 0.30 < HAND_MODE_MARGIN
    assert label.hand_mode == "undecided"
    assert label.hand_mode_step == -1
    assert label.hand == "none"


def test_late_switch_keeps_the_early_mode_beside_the_arrival():
    # the left site sets off (4.5 cm), stops and goes back; the right one then takes the apple
    left = [min(0.15, 0.01 * t) if t < 40 else max(0.0, 0.15 - 0.01 * (t - 40)) for t in range(120)]
    label = label_of(list(zip(left, ramp(120, start=50))))
    assert label.hand_mode == "left"
    assert label.hand == "right"


def test_an_approach_after_the_window_does_not_count():
    label = label_of(list(zip(ramp(130, start=60), [0.0] * 130)), window=50)
    assert label.hand_mode == "undecided"
    assert label.hand == "left"  # the arrival label looks at the whole episode


def test_moving_away_is_not_an_approach():
    label = label_of(list(zip([-0.01 * t for t in range(60)], [0.0] * 60)))
    assert label.hand_mode == "undecided"


def test_margin_is_below_the_arrival_radius():
    assert 0 < HAND_MODE_MARGIN < APPROACH_RADIUS


# -- the store ------------------------------------------------------------------------------------------------

ROW = {"policy": "p", "pose": "zero", "pose_values": [0.0] * 28, "apple_location": "left", "condition": "none",
       "full_observation": True, "episode_index": 0, "seed": 1, "status": "ok"}
STEPS = {"q": np.zeros((3, 28)), "a": np.zeros((3, 28))}


def test_the_store_keeps_the_hand_mode_and_rejects_other_words(tmp_path):
    with RolloutStore(tmp_path) as store:
        store.commit_episode({**ROW, "hand": "right", "hand_mode": "left"}, STEPS)
        with pytest.raises(ValueError, match="hand_mode"):
            store.commit_episode({**ROW, "episode_index": 1, "hand_mode": "none"}, STEPS)
    rows = read_episodes(tmp_path).to_pylist()
    assert [(r["hand"], r["hand_mode"]) for r in rows] == [("right", "left")]


def test_a_store_written_before_the_hand_mode_reads_it_as_null(tmp_path):
    with RolloutStore(tmp_path) as store:
        eid = store.commit_episode({**ROW, "hand": "left"}, STEPS)
    path = tmp_path / "episodes" / f"{eid}.parquet"
    table = pq.read_table(path)
    older = pa.schema([f for f in EPISODES_SCHEMA if f.name != "hand_mode"])
    pq.write_table(table.drop(["hand_mode"]).cast(older), path)
    rows = read_episodes(tmp_path).to_pylist()
    assert rows[0]["hand"] == "left" and rows[0]["hand_mode"] is None


# -- tables, the paper's rates and what makes H --------------------------------------------------------------

MODES = np.array(["left", "right", "right", "bimanual", "undecided", "", "right", "left"])
PLACES = np.array(["left", "left", "left", "left", "left", "left", "right", "right"])
GROUP = np.array([0, 0, 0, 0, 0, 0, 0, 1])


def test_four_category_table_counts_every_episode_once():
    table = hand_mode_counts(MODES, PLACES, GROUP, 2)
    left, right = APPLE_LOCATIONS.index("left"), APPLE_LOCATIONS.index("right")
    assert table.counts[0, left].tolist() == [1, 2, 1, 1]  # HAND_MODES order: left, right, bimanual, undecided
    assert table.unknown[0, left] == 1
    assert table.counts[0, right].tolist() == [0, 1, 0, 0] and table.counts[1, right].tolist() == [1, 0, 0, 0]
    assert table.counts.sum() + table.unknown.sum() == len(MODES)


def test_the_paper_rate_counts_only_single_hand_modes_and_shows_the_rest():
    rate = paper_hand_rate(MODES, PLACES, hand_side="right", apple_side="left", group=GROUP, n_groups=2)
    assert (int(rate.rate.k[0]), int(rate.rate.n[0])) == (2, 3)
    assert (rate.bimanual[0], rate.undecided[0], rate.unknown[0], rate.left_out[0]) == (1, 1, 1, 3)
    assert int(rate.rate.n[1]) == 0


def test_joint_contributions_sum_to_the_side_activity():
    rng = np.random.default_rng(5)
    lengths = np.array([30, 7, 0, 12])
    q = rng.normal(size=(lengths.sum(), 28))
    a = q + rng.normal(size=q.shape) * np.linspace(0.1, 2.0, 28)
    a[:, 10] = q[:, 10]  # a joint that never moves contributes nothing
    steps = RaggedSteps(q=q, a=a, lengths=lengths)
    window = DecisionWindow(T=20)
    sigma = pooled_scale(steps, window)
    parts = joint_contributions(steps, sigma, window, lam=0.5)
    scores = score_episodes(steps, sigma, window, lam=0.5)
    for i, side in enumerate(SIDES):
        columns = np.r_[group_slice(side, "arm"), group_slice(side, "hand")]
        np.testing.assert_allclose(parts[:, columns].sum(axis=1), scores.activity[:, i], rtol=1e-9)
    assert np.isnan(parts[2]).all()
    assert (parts[[0, 1, 3], 10] == 0).all()


def test_h_sign_agreement_compares_only_single_hand_modes():
    h = np.array([0.4, -0.2, 0.3, 0.5, np.nan, 0.1])
    modes = np.array(["right", "right", "left", "bimanual", "left", "undecided"])
    agreement = h_sign_agreement(h, modes, np.zeros(6, dtype=int), 1)
    assert (int(agreement.k[0]), int(agreement.n[0])) == (1, 3)


def test_activity_bias_without_a_hand_bias_is_flagged_only_when_the_hands_disagree():
    places = np.array(["left"] * 20 + ["right"] * 20)
    left_takes_left = np.array(["left"] * 20 + ["right"] * 20)
    check = activity_bias_without_hand_bias(0.5, left_takes_left, places)
    assert check.bias_hand == "right" and (int(check.rate.k), int(check.rate.n)) == (0, 20)
    assert check.flagged and check.upper95 < HAND_BIAS_FLOOR
    right_takes_left = np.array(["right"] * 12 + ["left"] * 8 + ["right"] * 20)
    assert not activity_bias_without_hand_bias(0.5, right_takes_left, places).flagged
    assert not activity_bias_without_hand_bias(0.05, left_takes_left, places).flagged  # H names no hand
    assert not activity_bias_without_hand_bias(-0.5, np.array(["undecided"] * 40), places).flagged  # n = 0


# -- the report section on a hand-written store --------------------------------------------------------------


def _write_pulling_store(root, n=20):
    """teleop_default, left and right apples: the right arm always moves (R3 pulled back), the left arm barely;
    the early hand mode is always the apple's side. H_prior > 0 without a right-hand bias."""
    rng = np.random.default_rng(0)
    with RolloutStore(root) as store:
        for place in ("left", "right"):
            for k in range(n):
                q = rng.normal(0, 0.01, size=(40, 28))
                a = q + rng.normal(0, 0.01, size=q.shape)
                a[:, group_slice("right", "arm").start + 3] += 0.3  # R3
                store.commit_episode({**ROW, "pose": "teleop_default", "apple_location": place, "episode_index": k,
                                      "hand": place, "hand_mode": place, "success": True}, {"q": q, "a": a})
        store.commit_episode({**ROW, "pose": "teleop_default", "episode_index": n, "hand": "left", "success": True},
                             {"q": np.zeros((40, 28)), "a": np.zeros((40, 28))})  # written before hand modes


def test_the_section_tables_hand_modes_and_flags_activity_without_a_hand_bias(tmp_path):
    from handprior.metrics.cells import MetricParams, compute_metrics
    from handprior.report.build import Context
    from handprior.report.hand_modes import PAPER_DIFFERENCES, hand_modes_section
    from handprior.report.study import Study
    from handprior.sources import load_sources

    _write_pulling_store(tmp_path)
    sources = load_sources([tmp_path])
    result = compute_metrics(sources.labels, sources.steps, MetricParams(window=40, n_boot=20))
    section = hand_modes_section(Context(result, sources.control_hz, list(sources.runs), Study(), sources.steps))
    assert section.available
    left = next(r for r in section.data["hand_modes"] if r["apple_location"] == "left")
    assert left["hand_modes"] == {"left": 20, "right": 0, "bimanual": 0, "undecided": 0} and left["unknown"] == 1
    rate = section.data["paper_hand_rates"][0]["right_hand_left_target"]
    assert (rate["k"], rate["n"], rate["unknown"]) == (0, 20, 1)
    explained = section.data["h_explained"][0]
    assert explained["A_R"] > explained["A_L"]
    assert max(explained["contributions_right"], key=explained["contributions_right"].get) == "R3"
    assert explained["h_sign_agrees_with_hand_mode"] == {"k": 20, "n": 40}  # H says right on every episode
    (flag,) = section.data["activity_bias_without_hand_bias"]
    assert flag["pose"] == "teleop_default" and flag["bias_hand"] == "right" and (flag["k"], flag["n"]) == (0, 20)
    assert "activity bias without a hand bias" in section.body
    assert section.data["paper_differences"] == PAPER_DIFFERENCES and "never saw teleop_default" in section.body
