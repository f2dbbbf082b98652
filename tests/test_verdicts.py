"""The verdict layer: the tests behind findings, the verdict rule, Holm families, confirmation episodes, and
``handprior report`` on a rollout store written by hand from docs/rollout_store.md with a planted effect and nulls."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats
from stores import HandWrittenStore, report
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.metrics.significance import (
    contrast_bootstrap_test,
    contrast_test,
    holm,
    homogeneity_permutation_test,
    interaction_test,
    mirror_bootstrap_test,
    paired_proportions,
)
from handprior.report.calibration import PLANTED, SimulationSizes, calibrate, null_claim_rate
from handprior.report.calibration_worlds import NULL_WORLDS
from handprior.report.verdicts import (
    ABSENT,
    CLAIMS,
    CONTRADICTED,
    FINDINGS,
    INCONCLUSIVE,
    MAX_MARGIN_FRACTION,
    MEASURED,
    NOT_TESTABLE,
    SUPPORTED,
    TESTED,
    VERDICTS,
    decide,
)

_register()


def test_holm_matches_the_step_down_definition():
    p = np.array([0.01, 0.04, 0.03, np.nan, 0.2])
    # sorted 0.01, 0.03, 0.04, 0.2 (m = 4): 0.04, 0.09, max(0.09, 0.08), max(0.09, 0.2)
    assert holm(p)[[0, 2, 1, 4]] == pytest.approx([0.04, 0.09, 0.09, 0.2])
    assert math.isnan(holm(p)[3])


def test_paired_proportions_is_mcnemar_with_the_exact_interval_that_agrees_with_it():
    baseline = np.array([1] * 12 + [0] * 8, dtype=bool)
    treatment = np.array([0] * 10 + [1] * 2 + [1] * 2 + [0] * 6, dtype=bool)
    result = paired_proportions(baseline, treatment)
    b, c = 10, 2
    assert result.estimate == pytest.approx((c - b) / 20)
    assert result.p_value == pytest.approx(min(1, 2 * stats.binom.cdf(2, 12, 0.5)))
    lo, hi = result.ci95
    assert lo < result.estimate < hi and result.ci90[0] > lo and result.ci90[1] < hi
    rng = np.random.default_rng(4)
    for _ in range(2000):  # every size and rate: 0 in the 95 % interval exactly when McNemar's p ≥ 0.05
        n = int(rng.integers(1, 60))
        r = paired_proportions(rng.random(n) < rng.random(), rng.random(n) < rng.random())
        assert (r.ci95[0] <= 0 <= r.ci95[1]) == (r.p_value >= 0.05), r
        assert r.ci95[0] <= r.estimate <= r.ci95[1] and r.ci90[0] >= r.ci95[0] and r.ci90[1] <= r.ci95[1]


def _bimodal(rng, n, left_active, magnitudes=(0.79, 0.77), noise=0.02):
    """Per-episode H of a policy that picks one arm: about −0.79 when the left arm moves, +0.77 for the right."""
    left = rng.random(n) < left_active
    return np.where(left, -magnitudes[0], magnitudes[1]) + rng.normal(0, noise, n)


def test_the_mirror_test_tests_the_mean_it_reports_and_its_interval_agrees():
    rng = np.random.default_rng(5)
    claims, ranks = 0, 0
    for _ in range(300):
        # Apple-side hand 80 % on both sides, the left arm's |H| a little larger: H_prior ≈ −0.01, no side bias.
        left, right = _bimodal(rng, 14, 0.8), _bimodal(rng, 14, 0.2)
        result = mirror_bootstrap_test(left, right)
        assert result.estimate == pytest.approx((left.mean() + right.mean()) / 2)
        assert (result.ci95[0] <= 0 <= result.ci95[1]) == (result.p_value >= 0.05)
        claims += result.p_value < 0.05
        ranks += stats.mannwhitneyu(left, -right).pvalue < 0.05
    assert claims <= 0.08 * 300, "a mean of −0.01 at n = 14 is no effect the test can see"
    assert ranks >= 0.2 * 300, "the old rank test saw the 0.02 difference between the modes (about a third)"


def test_the_mirror_test_keeps_its_level_in_a_holm_tail():
    rng = np.random.default_rng(6)
    p = np.array([mirror_bootstrap_test(_bimodal(rng, 14, 0.7, (0.78, 0.78)), _bimodal(rng, 14, 0.3, (0.78, 0.78))
                                        ).p_value for _ in range(1500)])
    assert np.mean(p < 0.01) <= 0.016 and np.mean(p < 0.05) <= 0.062, "bimodal H without a bias: the level holds"


def test_the_mirror_test_sees_no_bias_in_float_rounding_but_sees_a_real_one():
    # The scripted expert: left-target H = -1 + 1e-9 wobble, right-target +1 - 1e-8: mirrors up to rounding.
    rng = np.random.default_rng(2)
    left, right = -1 + rng.uniform(0, 1e-9, 14), 1 - 1e-8 - rng.uniform(0, 1e-9, 14)
    rounding = mirror_bootstrap_test(left, right)
    assert rounding.p_value == 1.0 and abs(rounding.estimate) < 1e-7
    biased = mirror_bootstrap_test(left + 0.05, right + 0.05)  # every episode shifted right by 0.05
    assert biased.p_value < 1e-3 and biased.estimate == pytest.approx(0.05, abs=1e-6)
    assert biased.ci95[0] > 0


def test_a_test_based_interval_agrees_with_its_p():
    from handprior.metrics.significance import TestResult, interval_from_p
    for p in (0.001, 0.049, 0.051, 0.5):
        result = interval_from_p(TestResult(0.1, (0.0, 0.2), (0.0, 0.2), p, 100, 0.05))
        assert (result.ci95[0] <= 0) == (p >= 0.05) and result.ci90[0] > result.ci95[0]


def test_contrast_test_with_two_groups_is_welchs_t():
    rng = np.random.default_rng(0)
    x, y = rng.normal(0.3, 1, 15), rng.normal(0, 2, 9)
    result = contrast_test([x, y], [1, -1])
    reference = stats.ttest_ind(x, y, equal_var=False)
    assert result.p_value == pytest.approx(reference.pvalue)
    assert result.estimate == pytest.approx(x.mean() - y.mean())
    assert math.isnan(contrast_test([x, y[:1]], [1, -1]).p_value), "one value gives no variance"


def test_the_contrast_bootstrap_keeps_its_level_in_the_tail_at_a_few_bimodal_episodes():
    """H_target at one pose with 4 episodes a side (a retrained checkpoint at the weak pose), H bimodal at ±0.35:
    Welch's t claims at p < 0.002 — the Holm level of a family of 25 — in 0.8 % of null draws (4 times its level:
    one side's episodes in one mode, the other's in the other); the bootstrap-t of the same statistic keeps it."""
    rng = np.random.default_rng(3)

    def bimodal(n: int) -> np.ndarray:
        return np.where(rng.random(n) < 0.5, 0.35, -0.35) + rng.normal(0, 0.15, n)

    p = np.array([contrast_bootstrap_test([bimodal(4), bimodal(4)], [-0.5, 0.5]).p_value for _ in range(3000)])
    assert np.mean(p < 0.05) <= 0.06 and np.mean(p < 0.002) <= 0.005
    many = [bimodal(14) for _ in range(6)]  # more groups and episodes: the bootstrap's p is Welch's
    assert contrast_bootstrap_test(many, [1, -1] * 3).p_value == pytest.approx(contrast_test(many, [1, -1] * 3).p_value,
                                                                             abs=0.03)


def test_omnibus_tests_see_a_spread_and_not_its_absence():
    rng = np.random.default_rng(1)
    group = np.repeat(np.arange(8), 30)
    block = np.tile(np.arange(30), 8)
    flat = (rng.random(240) < 0.5).astype(float)
    spread = (rng.random(240) < np.linspace(0.1, 0.9, 8)[group]).astype(float)
    assert homogeneity_permutation_test(spread, group, block).p_value < 0.01
    assert homogeneity_permutation_test(flat, group, block).p_value > 0.05
    k = np.array([[5, 25], [25, 5], [15, 15]])
    assert interaction_test(k, np.full(k.shape, 30)).p_value < 0.002, "no resample reaches it: p = 1 / (1 + B)"
    assert interaction_test(np.array([[10, 20], [12, 22], [9, 19]]), np.full((3, 2), 30)).p_value > 0.2


def test_the_interaction_tests_level_holds_at_a_few_episodes_per_cell():
    """17 poses × 17 checkpoints × 12 episodes (the full demo's main table), no interaction: the χ² reference of
    the residual sum of squares claimed in ~7 % of tables at rates ½ (measured over 1000: 6.8 %); the parametric
    bootstrap keeps 5 %, also beside rates near the floor (coupled policies at 5.8 %)."""
    rng = np.random.default_rng(4)
    n = np.full((17, 17), 12)
    for rates in (np.full((17, 17), 0.5), np.column_stack([np.full((17, 8), 0.058), np.full((17, 9), 0.6)])):
        rejected = [interaction_test(rng.binomial(12, rates), n, n_boot=199).p_value < 0.05 for _ in range(200)]
        assert np.mean(rejected) <= 0.09, rates[0, :3]


def test_the_verdict_rule():
    spec = FINDINGS["diversification"]  # paper: after − before > 0, margin 15 points
    assert decide(spec, 0.3, 0.01, (0.2, 0.4)) == SUPPORTED
    assert decide(spec, -0.3, 0.01, (-0.4, -0.2)) == CONTRADICTED
    assert decide(spec, 0.02, 0.6, (-0.05, 0.09)) == ABSENT
    assert decide(spec, 0.02, 0.6, (-0.2, 0.24)) == INCONCLUSIVE, "not significant is not absent"
    assert decide(FINDINGS["sample_size"], 1, 0.0, None) == MEASURED
    assert set(VERDICTS) == {SUPPORTED, CONTRADICTED, ABSENT, INCONCLUSIVE, NOT_TESTABLE, MEASURED}
    for finding in FINDINGS.values():  # "absent" rules out half the paper's effect, never less
        if finding.margin is not None:
            assert finding.paper_effect and finding.margin <= MAX_MARGIN_FRACTION * finding.paper_effect, finding.id
    required = {"pose_dependence", "pose_policy_interaction", "residual_bias", "teleop_default_bias",
                "target_responsiveness", "diversification", "augmentation", "swap_intervention", "swap_reverse",
                "swap_contrast", "wrist_mask_both_success", "wrist_mask_same_side", "wrist_benefit"}
    assert required <= set(TESTED)


def test_calibration_worlds_keep_every_interval_consistent_and_null_claims_rare():
    """A small run of every calibration world (tests/../benchmarks/verdict_calibration.py runs the full one)."""
    result = calibrate(SimulationSizes(main=3, probe=8, augment=8), null_studies=8, planted_studies=5, seed=3)
    assert set(result["worlds"]) == {*NULL_WORLDS, PLANTED}
    for world, entry in result["worlds"].items():
        # Every tested finding of every id: 0 outside the 95 % interval exactly when p < 0.05; no claim holds 0.
        assert not any(entry["disagreements"].values()), (world, entry["disagreements"])
        for finding_id in TESTED:
            null = null_claim_rate(result, world, finding_id)
            assert world == PLANTED or null is None or null <= 3 / 8, (world, finding_id, null)  # the benchmark: ≤ 7 %
    floor = result["worlds"]["floor"]
    for finding_id in ("swap_intervention", "swap_contrast", "swap_reverse", "wrist_mask_same_side"):
        assert floor["not_testable"][finding_id] == 1.0 and floor["absent"][finding_id] == 0.0, finding_id
    # K = 1: coupled_W → diversified_W compares one checkpoint each (exact McNemar), found even at these sizes;
    # coupled_H → diversified_H has diversified_H's two checkpoints (seed 0 chooses the weak pose): a t test, df 1.
    assert result["by_subject"]["diversification: coupled_W"] >= 0.8, "5.8 % → 78 % is found even at these sizes"


# --- a rollout store written by hand (docs/rollout_store.md, tests/stores.py) -------------------------------------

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


def test_an_h_bias_the_early_hand_mode_does_not_show_is_called_an_activity_bias(tmp_path):
    """At teleop_default A's and B's right arms move most whatever the apple's side (H leans right), while the
    apple-side hand is the one that moves towards the apple: A's early hand modes are recorded, B's are not. At
    pose01 (center targets only: no H_prior, but in the σ pool) the arm that moves is the hand's."""
    rng = np.random.default_rng(3)
    store = HandWrittenStore(tmp_path / "run", rng)
    for policy in ("A", "B"):
        for location in ("left", "center", "right"):
            for k in range(20):
                hand = location if location != "center" else ("right" if k % 2 else "left")
                store.episode(policy, "teleop_default", "none", location, k, True, hand,
                              hand if policy == "A" else None, "right")
        for k in range(40):
            hand = "right" if k % 2 else "left"
            store.episode(policy, "pose01", "none", "center", k, True, hand, hand if policy == "A" else None)
    study = tmp_path / "study.json"
    study.write_text(json.dumps({"title": "hand-written"}))
    out = tmp_path / "report.html"
    result = CliRunner().invoke(app, ["report", str(tmp_path / "run"), "--study", str(study), "--out", str(out),
                                      "--window", "20"])
    assert result.exit_code == 0, result.output
    findings = json.loads(out.with_suffix(".json").read_text())["sections"]["findings"]["findings"]
    by = {(f["id"], f["subject"]): f for f in findings}
    for finding_id in ("teleop_default_bias", "residual_bias"):
        a, b = by[(finding_id, "A")], by[(finding_id, "B")]
        assert a["verdict"] == b["verdict"] == SUPPORTED and a["effect"] > 0.25, finding_id
        assert "activity bias without a hand bias" in a["text"] and "0/20 left-target" in a["text"], finding_id
        assert "activity bias without a hand bias" not in b["text"], "B's hand modes are unknown: nothing to say"


def test_each_paper_row_carries_its_own_finding_or_says_why_not(tmp_path):
    """W: the paper's Table III planted (teleop_default 18/20 right hand on left targets, R3,R5 → 0/20, the
    control R0,R6 leaves 18/20; right_sim 0/20, the reverse R3,R5 → 18/20, its control 0/20). V: the right hand
    never takes a left apple. Neither the R3-alone row nor pose08 ran."""
    store = HandWrittenStore(tmp_path / "run", np.random.default_rng(5))
    swap, control = "teleop_default+swap[R3,R5]<-right_sim", "teleop_default+swap[R0,R6]<-right_sim"
    reverse, reverse_control = "right_sim+swap[R3,R5]<-teleop_default", "right_sim+swap[R0,R6]<-teleop_default"
    biased = {("teleop_default", "none"), ("teleop_default", control), ("right_sim", reverse)}
    for policy in ("V", "W"):
        for pose, conditions in (("teleop_default", ("none", swap, control)),
                                 ("right_sim", ("none", reverse, reverse_control))):
            for condition in conditions:
                for location in ("left", "right"):
                    for k in range(20):
                        wrong = policy == "W" and (pose, condition) in biased and k < 18
                        hand = "right" if location == "right" or wrong else "left"
                        store.episode(policy, pose, condition, location, k, True, hand)
    study = tmp_path / "study.json"
    study.write_text(json.dumps({"title": "hand-written"}))
    by = {(f["id"], f["subject"]): f for f in report(tmp_path / "run", study, tmp_path / "report.html")["sections"][
        "findings"]["findings"]}
    for finding_id, effect in (("paper_swap_r3_r5", -0.9), ("paper_swap_control", -0.9),
                               ("paper_reverse_r3_r5", 0.9), ("paper_reverse_control", 0.9)):
        w = by[(finding_id, f"W at {'teleop_default' if 'swap' in finding_id else 'right_sim'}")]
        assert w["verdict"] == SUPPORTED and w["effect"] == pytest.approx(effect), finding_id
        v = by[(finding_id, w["subject"].replace("W", "V", 1))]
        assert v["verdict"] == NOT_TESTABLE and "left-target episodes 0/" in v["text"] and "lower bound is below 25 %" in v["text"]
    for finding_id, subject in (("paper_swap_r3", "teleop_default ← right_sim"), ("paper_pose08_swap",
                                                                                "pose08 ← teleop_default")):
        missing = by[(finding_id, subject)]
        assert missing["verdict"] == NOT_TESTABLE and "not run" in missing["text"], finding_id
    assert not any(f["id"].startswith("paper_") for f in _findings_of_a_store_without_paper_rows(tmp_path))


def _findings_of_a_store_without_paper_rows(tmp_path):
    """A store with none of the paper's rows: no paper-row finding at all (a user's own study is not the paper's)."""
    store = HandWrittenStore(tmp_path / "plain", np.random.default_rng(6))
    for location in ("left", "right"):
        for k in range(5):
            store.episode("W", "pose01", "none", location, k, True, location)
    study = tmp_path / "plain_study.json"
    study.write_text(json.dumps({"title": "hand-written"}))
    return report(tmp_path / "plain", study, tmp_path / "plain.html")["sections"]["findings"]["findings"]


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


def test_the_families_and_the_sigma_pool_are_fixed_by_the_design():
    from handprior.metrics.cells import EpisodeLabels
    from handprior.report.evidence import Episodes, reference_pool
    from handprior.sources import reference_policies
    from handprior.report.study import Augmentation, Composition, Diversification, Study

    rows = [(policy, condition, k) for policy in ("A", "B", "expert", "B2") for condition in ("none", "p+swap")
            for k in range(4)]
    policy, condition, k = (np.array(c) for c in zip(*rows))
    n = len(rows)
    labels = EpisodeLabels(policy=policy, pose=np.full(n, "p"), condition=condition, apple_location=np.full(n, "left"),
                           episode_index=k, full_observation=np.ones(n, bool), ok=np.ones(n, bool),
                           success=np.ones(n), hand=np.full(n, "left"), wrong_hand=np.zeros(n),
                           bimanual_indecision=np.zeros(n))
    study = Study(main_episodes=(0, 2), diversification=Diversification(before=("A",), after=("B",)),
                  composition=Composition({"B2": "B2", "A1": "A"}))
    outside = reference_policies([{"policies": {"expert": {"spec": "expert=scripted", "kind": "scripted"},
                                                "A": {"spec": "builtin:a", "kind": "builtin"}}}])
    assert outside == {"expert"}
    assert Episodes(labels, np.zeros(n), study, outside).policies() == ["A", "B"], "no expert, no composition run"
    pool = reference_pool(labels, study, outside)
    assert set(zip(policy[pool], condition[pool], k[pool])) == {(p, "none", i) for p in ("A", "B") for i in (0, 1)}
    # The augmentation's retrained policy (here B2, trained after the probe selection) is in its finding, not in
    # the pool the selection saw; a policy the diversification names (B) stays in the pool.
    augmented = Study(main_episodes=(0, 2), diversification=Diversification(before=("A", "B2"), after=("B",)),
                      augmentation=Augmentation(pose="p", before="B", after="B2"))
    pool = reference_pool(labels, augmented, outside)
    assert sorted(set(policy[pool])) == ["A", "B", "B2"], "B2 is named by the diversification"
    augmented = Study(main_episodes=(0, 2), augmentation=Augmentation(pose="p", before="B", after="B2"))
    assert sorted(set(policy[reference_pool(labels, augmented, outside)])) == ["A", "B"]


def test_a_calibration_measured_on_another_design_says_its_rates_are_not_this_codes():
    """The stored table (report/calibration.json) carries the design version it was measured on; the report's
    caption says so when the code's tests or design have moved on since."""
    from handprior.report.calibration import DESIGN_VERSION, SimulationSizes, calibrate
    from handprior.report.verdict_sections import calibration_table

    result = calibrate(SimulationSizes(main=2, probe=4, augment=4), null_studies=1, planted_studies=1, seed=1)
    assert result["design_version"] == DESIGN_VERSION
    assert "Not this code&#x27;s rates" not in calibration_table(result)
    older = {k: v for k, v in result.items() if k != "design_version"}
    assert "Not this code&#x27;s rates: measured on an earlier design and tests (version 1" in calibration_table(older)
    level = {"checkpoints_per_recipe": 5, "episodes_per_checkpoint": 15, "success": 0.5, "runs": 200_000,
             "claimed": 0.051}
    assert ("The recipe test alone (Student t on 5 + 5 checkpoint means of 15 episodes, the augmentation&#x27;s "
            "sizes, success ½) claims in 5.1% of 200,000 runs") in calibration_table({**result, "recipe_level_check": level})
