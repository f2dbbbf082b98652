"""The verdict layer: the tests behind findings, the verdict rule, Holm families, confirmation episodes, and
``handprior report`` on a rollout store written by hand from docs/rollout_store.md with a planted effect and nulls."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scipy import stats
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.metrics.significance import (
    contrast_test,
    holm,
    homogeneity_permutation_test,
    interaction_test,
    mirror_rank_test,
    paired_proportions,
)
from handprior.report.calibration import SimulationSizes, calibrate
from handprior.report.verdicts import (
    ABSENT,
    CLAIMS,
    CONTRADICTED,
    FINDINGS,
    INCONCLUSIVE,
    MEASURED,
    SUPPORTED,
    TESTED,
    VERDICTS,
    decide,
)

_register()
DOF = 28


def test_holm_matches_the_step_down_definition():
    p = np.array([0.01, 0.04, 0.03, np.nan, 0.2])
    # sorted 0.01, 0.03, 0.04, 0.2 (m = 4): 0.04, 0.09, max(0.09, 0.08), max(0.09, 0.2)
    assert holm(p)[[0, 2, 1, 4]] == pytest.approx([0.04, 0.09, 0.09, 0.2])
    assert math.isnan(holm(p)[3])


def test_paired_proportions_is_mcnemar_with_an_agresti_min_interval():
    baseline = np.array([1] * 12 + [0] * 8, dtype=bool)
    treatment = np.array([0] * 10 + [1] * 2 + [1] * 2 + [0] * 6, dtype=bool)
    result = paired_proportions(baseline, treatment)
    b, c = 10, 2
    assert result.estimate == pytest.approx((c - b) / 20)
    assert result.p_value == pytest.approx(min(1, 2 * stats.binom.cdf(2, 12, 0.5)))
    lo, hi = result.ci95
    assert lo < result.estimate < hi and result.ci90[0] > lo and result.ci90[1] < hi


def test_contrast_test_with_two_groups_is_welchs_t():
    rng = np.random.default_rng(0)
    x, y = rng.normal(0.3, 1, 15), rng.normal(0, 2, 9)
    result = contrast_test([x, y], [1, -1])
    reference = stats.ttest_ind(x, y, equal_var=False)
    assert result.p_value == pytest.approx(reference.pvalue)
    assert result.estimate == pytest.approx(x.mean() - y.mean())
    assert math.isnan(contrast_test([x, y[:1]], [1, -1]).p_value), "one value gives no variance"


def test_mirror_test_sees_no_bias_in_float_rounding_but_sees_a_real_one():
    # The scripted expert: left-target H = -1 + 1e-9 wobble, right-target +1 - 1e-8: mirrors up to rounding.
    rng = np.random.default_rng(2)
    left, right = -1 + rng.uniform(0, 1e-9, 14), 1 - 1e-8 - rng.uniform(0, 1e-9, 14)
    rounding = mirror_rank_test(left, right)
    assert rounding.p_value == 1.0 and abs(rounding.estimate) < 1e-7
    biased = mirror_rank_test(left + 0.05, right + 0.05)  # every episode shifted right by 0.05
    assert biased.p_value < 1e-4 and biased.estimate == pytest.approx(0.05, abs=1e-6)


def test_omnibus_tests_see_a_spread_and_not_its_absence():
    rng = np.random.default_rng(1)
    group = np.repeat(np.arange(8), 30)
    block = np.tile(np.arange(30), 8)
    flat = (rng.random(240) < 0.5).astype(float)
    spread = (rng.random(240) < np.linspace(0.1, 0.9, 8)[group]).astype(float)
    assert homogeneity_permutation_test(spread, group, block).p_value < 0.01
    assert homogeneity_permutation_test(flat, group, block).p_value > 0.05
    k = np.array([[5, 25], [25, 5], [15, 15]])
    assert interaction_test(k, np.full(k.shape, 30)).p_value < 0.001
    assert interaction_test(np.array([[10, 20], [12, 22], [9, 19]]), np.full((3, 2), 30)).p_value > 0.2


def test_the_verdict_rule():
    spec = FINDINGS["diversification"]  # paper: after − before > 0, margin 15 points
    assert decide(spec, 0.3, 0.01, (0.2, 0.4)) == SUPPORTED
    assert decide(spec, -0.3, 0.01, (-0.4, -0.2)) == CONTRADICTED
    assert decide(spec, 0.02, 0.6, (-0.05, 0.09)) == ABSENT
    assert decide(spec, 0.02, 0.6, (-0.2, 0.24)) == INCONCLUSIVE, "not significant is not absent"
    assert decide(FINDINGS["sample_size"], 1, 0.0, None) == MEASURED
    assert set(VERDICTS) == {SUPPORTED, CONTRADICTED, ABSENT, INCONCLUSIVE, MEASURED}
    required = {"pose_dependence", "pose_policy_interaction", "residual_bias", "teleop_default_bias",
                "target_responsiveness", "diversification", "augmentation", "swap_intervention", "swap_reverse",
                "swap_contrast", "wrist_mask_both_success", "wrist_mask_same_side", "wrist_benefit"}
    assert required <= set(TESTED)


def test_a_small_calibration_keeps_null_claims_rare_and_finds_planted_effects():
    result = calibrate(SimulationSizes(main=3, probe=8, augment=8), null_studies=25, planted_studies=8, seed=3)
    rates = result["rates"]
    for finding_id in TESTED:
        null = rates[finding_id]["null_claim"]
        assert null is None or null <= 0.2, (finding_id, null)
    assert rates["diversification"]["planted_supported"] >= 0.8, "5.8 % → 63 % is found even at these sizes"


# --- a rollout store written by hand (docs/rollout_store.md) -----------------------------------------------------

EPISODE_FIELDS = {
    "episode_id": pa.string(), "policy": pa.string(), "pose": pa.string(), "pose_values": pa.list_(pa.float64(), DOF),
    "apple_location": pa.string(), "condition": pa.string(), "full_observation": pa.bool_(),
    "episode_index": pa.int64(), "seed": pa.int64(), "apple_position": pa.list_(pa.float64(), 3),
    "success": pa.bool_(), "stage": pa.string(), "hand": pa.string(), "wrong_hand": pa.bool_(),
    "bimanual_indecision": pa.bool_(), "status": pa.string(), "error": pa.string(), "n_steps": pa.int64(),
    "control_hz": pa.float64(), "wall_time_s": pa.float64(), "policy_time_s": pa.float64(),
}


class HandWrittenStore:
    """Writes episodes and steps as the documented parquet tables, without handprior's writer."""

    def __init__(self, root: Path, rng: np.random.Generator):
        self.root, self.rng = root, rng
        for sub in ("episodes", "steps"):
            (root / sub).mkdir(parents=True, exist_ok=True)
        (root / "manifest.json").write_text(json.dumps({"schema": "hand-written", "seed": 0}))

    def episode(self, policy: str, pose: str, condition: str, location: str, k: int, success: bool, hand: str):
        episode_id = f"{policy}_{pose}_{condition}_{location}_{k:03d}".replace("+", "-")
        n = 20
        q = self.rng.normal(size=(n, DOF)).astype(np.float32)
        delta = self.rng.normal(size=(n, DOF)).astype(np.float32)
        delta[:, slice(7, 14) if hand == "right" else slice(0, 7)] *= 3  # the attempting arm moves more
        row = {"episode_id": episode_id, "policy": policy, "pose": pose, "pose_values": [0.0] * DOF,
               "apple_location": location, "condition": condition,
               "full_observation": not condition.startswith("wrist_mask"), "episode_index": k, "seed": k,
               "apple_position": [0.5, 0.0, 0.8], "success": success, "stage": "done" if success else "reach",
               "hand": hand, "wrong_hand": hand != location and location != "center", "bimanual_indecision": False,
               "status": "ok", "error": "", "n_steps": n, "control_hz": 20.0, "wall_time_s": 1.0,
               "policy_time_s": 0.1}
        schema = pa.schema(list(EPISODE_FIELDS.items()))
        pq.write_table(pa.Table.from_pylist([row], schema=schema), self.root / "episodes" / f"{episode_id}.parquet")
        steps = pa.table({"t": pa.array(np.arange(n, dtype=np.int32)),
                          "q": pa.FixedSizeListArray.from_arrays(pa.array(q.ravel()), DOF),
                          "a": pa.FixedSizeListArray.from_arrays(pa.array((q + delta).ravel()), DOF)})
        pq.write_table(steps, self.root / "steps" / f"{episode_id}.parquet")


@pytest.fixture(scope="module")
def hand_written(tmp_path_factory):
    """Two policies on three poses. Planted: B succeeds far more than A (diversification). Nulls, exact: the hand
    alternates with the episode index everywhere (no bias, no target response), and B's swap and control at pose02
    repeat the baseline's hand pair by pair on the confirmation episodes 10..29 — although on the selection
    episodes 0..9, which chose pose02, B always used the right hand on left targets."""
    root = tmp_path_factory.mktemp("verdicts")
    rng = np.random.default_rng(7)
    store = HandWrittenStore(root / "run", rng)

    def alternate(k: int) -> str:
        return "right" if k % 2 else "left"

    for policy, rate in (("A", 0.15), ("B", 0.85)):
        for pose in ("pose01", "pose02", "teleop_default"):
            for location in ("left", "center", "right"):
                for k in range(10):
                    selected = policy == "B" and pose == "pose02" and location == "left"
                    store.episode(policy, pose, "none", location, k, bool(rng.random() < rate),
                                  "right" if selected else alternate(k))
    for location in ("left", "right"):
        for k in range(10, 30):
            success = bool(rng.random() < 0.85)
            for condition in ("none", "pose02+swap", "pose02+control"):
                store.episode("B", "pose02", condition, location, k, success, alternate(k))
    study = {"title": "hand-written", "main_episodes": [0, 10],
             "diversification": {"before": ["A"], "after": ["B"]},
             "swap": {"policy": "B", "base": "pose02", "source": "pose01", "intervention": "pose02+swap",
                      "control": "pose02+control", "selection_episodes": [0, 10], "confirmation_episodes": [10, 30]}}
    (root / "study.json").write_text(json.dumps(study))
    out = root / "report.html"
    result = CliRunner().invoke(app, ["report", str(root / "run"), "--study", str(root / "study.json"),
                                      "--out", str(out), "--window", "20"])
    assert result.exit_code == 0, result.output
    return json.loads(out.with_suffix(".json").read_text())


def test_findings_carry_the_documented_fields(hand_written):
    findings = hand_written["sections"]["findings"]["findings"]
    for f in findings:
        assert {"id", "verdict", "topic", "text", "effect", "ci95", "p_value", "p_adjusted", "n", "mde"} <= set(f)
        assert f["id"] in FINDINGS and f["verdict"] in VERDICTS
    tested = [f for f in findings if f["verdict"] != MEASURED]
    assert all(f["p_adjusted"] is None or f["p_adjusted"] >= f["p_value"] - 1e-12 for f in tested)
    assert hand_written["sections"]["verdicts"]["findings"]["swap_contrast"]["family"]


def test_the_planted_effect_is_supported_and_the_nulls_claim_nothing(hand_written):
    by_id = {}
    for f in hand_written["sections"]["findings"]["findings"]:
        by_id.setdefault(f["id"], []).append(f)
    diversification = by_id["diversification"][0]
    assert diversification["verdict"] == SUPPORTED and diversification["effect"] > 0.5
    assert diversification["n"] == 90, "main episodes only: 3 poses × 3 sides × 10"
    for finding_id in ("teleop_default_bias", "residual_bias", "swap_intervention", "swap_contrast"):
        assert all(f["verdict"] not in CLAIMS for f in by_id[finding_id]), finding_id


def test_swap_verdicts_use_only_confirmation_episodes(hand_written):
    findings = hand_written["sections"]["findings"]["findings"]
    swap = next(f for f in findings if f["id"] == "swap_intervention")
    assert swap["n"] <= 20 and "episodes 10–29" in swap["text"], "20 left-target pairs at most, indices 10..29"
    selection = next(f for f in findings if f["id"] == "selection_episodes")
    assert selection["verdict"] == MEASURED and "10/10" in selection["text"] and "episodes 0–9" in selection["text"]


# --- the demo tests chosen poses on fresh episodes ---------------------------------------------------------------


def test_the_demo_probes_run_on_episode_indices_the_picks_did_not_see(tmp_path, monkeypatch):
    from handprior.demo import FULL, Demo, probe_episode_ranges
    from handprior.embodiment import DEFAULT_POSE
    from handprior.poses.posefile import Pose, PoseSet, save_pose_set
    from handprior.report.study import load_study

    steps = {}
    monkeypatch.setattr(Demo, "_step", lambda self, name, args: steps.setdefault(name, [str(a) for a in args]))
    demo = Demo(tmp_path, FULL, quick=False, workers=1, log=lambda _: None)
    picks = {"biased_pose": "teleop_default", "source_pose": "right_sim", "weakest_pose": "right_real"}
    demo._evaluate_main()
    demo._probe_swap(picks)
    demo._probe_masks(picks)
    demo._augment(picks)

    def episodes(step: str) -> int:
        return int(steps[step][steps[step].index("--episodes") + 1])

    assert episodes("eval_main") == FULL.eval_episodes
    assert episodes("eval_swap") == episodes("eval_masks") == FULL.eval_episodes + FULL.probe_episodes
    assert episodes("eval_augment") == FULL.eval_episodes + FULL.augment_eval_episodes
    (tmp_path / "poses").mkdir()
    save_pose_set(PoseSet([
        Pose(name, DEFAULT_POSE, {"method": "swap", "base": base, "control": control})
        for name, base, control in (("t+swap", "teleop_default", False), ("t+ctrl", "teleop_default", True),
                                    ("r+swap", "right_sim", False), ("r+ctrl", "right_sim", True))]),
        tmp_path / "poses" / "swaps.json")
    demo._report(picks)
    study = load_study(tmp_path / "study.json")
    ranges = probe_episode_ranges(FULL)
    main = (0, FULL.eval_episodes)
    assert study.main_episodes == main == tuple(ranges["main"])
    for probe in (study.swap, study.wrist_masks, study.augmentation):
        assert probe.selection_episodes == main, "the picks were made on the main evaluation"
        lo, hi = probe.confirmation_episodes
        assert lo == FULL.eval_episodes and hi > lo, "confirmation indices start after every selection index"
    assert (study.swap.reverse, study.swap.reverse_control) == ("r+swap", "r+ctrl")
