"""Issue 27 / 28 acceptance through ``handprior report`` on stores written by hand (tests/stores.py): a planted
store whose effects are supported while a policy that never shows the wrong hand is not testable, and (slow) the
world where every policy takes the apple-side hand 80 % of the time with side-asymmetric arms and nothing matters."""

from __future__ import annotations

import numpy as np
import pytest
from stores import StoreWorld, apple_side, findings_by_id, report, write_world

from handprior.report.verdicts import CLAIMS, NOT_TESTABLE, SUPPORTED, TESTED

pytestmark = pytest.mark.slow  # each report on ~1,100 hand-written episodes: ~20 s of CPU, over a minute when busy
SWAP_FINDINGS = ("swap_intervention", "swap_contrast", "swap_reverse", "wrist_mask_same_side")


def _planted_right(policy: str, pose: str, condition: str, location: str) -> float:
    """P leans to the right hand at pose02 (95 % on left targets) and at no other pose; its swap removes that,
    its control does not, its reverse swap induces it at right_sim, masking its right wrist lowers it. F takes
    the apple-side hand every time. B takes the right hand at teleop_default."""
    if policy == "F":
        return apple_side(1.0)(policy, pose, condition, location)
    if policy == "P" and location == "left":
        if pose == "pose02":
            return {"pose02+swap": 0.0, "wrist_mask_right": 0.2}.get(condition, 0.95)
        if pose == "right_sim":
            return 0.95 if condition == "right_sim+swap" else 0.0
    if policy == "B" and pose == "teleop_default":
        return 1.0
    return apple_side(0.8)(policy, pose, condition, location)


def _planted_success(policy: str, pose: str, condition: str) -> float:
    if policy == "A":
        return 0.15
    return 0.2 if condition == "wrist_mask_both" else 0.85


@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    root = tmp_path_factory.mktemp("planted")
    world = StoreWorld(policies=("A", "B", "P", "F"), right=_planted_right, success=_planted_success,
                       swap_policies=("P", "F"))
    run, study = write_world(root, world, np.random.default_rng(11))
    return findings_by_id(report(run, study, root / "report.html"))


def _of(findings: list[dict], subject_prefix: str) -> dict:
    return next(f for f in findings if f["subject"].startswith(subject_prefix))


def test_a_planted_store_supports_the_papers_effects(planted):
    assert planted["diversification"][0]["verdict"] == SUPPORTED  # A 15 % → B 85 %
    assert _of(planted["teleop_default_bias"], "B")["verdict"] == SUPPORTED
    for finding_id in (*SWAP_FINDINGS, "wrist_mask_both_success"):
        assert _of(planted[finding_id], "P ")["verdict"] == SUPPORTED, finding_id


def test_swap_findings_are_not_testable_where_the_base_never_shows_the_wrong_hand(planted):
    for finding_id in SWAP_FINDINGS:
        finding = _of(planted[finding_id], "F ")
        assert finding["verdict"] == NOT_TESTABLE, (finding_id, finding["text"])
        assert "Not testable" in finding["text"] and "/10 = 0 %" in finding["text"], finding["text"]
        assert finding["p_adjusted"] is None, "not in the family"
    # The untestable policy does not dilute the testable one's family.
    assert "over 1 test" in _of(planted["swap_intervention"], "P ")["text"]


def test_every_claim_states_its_size_against_the_papers(planted):
    for findings in planted.values():
        for f in findings:
            if f["verdict"] in CLAIMS and f["ci95"] is not None:
                assert not f["ci95"][0] <= 0 <= f["ci95"][1], f
                assert "of the paper's" in f["text"], f["text"]


def test_nothing_is_claimed_where_nothing_matters_and_the_arms_differ(tmp_path):
    """Every policy takes the apple-side hand 80 % of the time on both sides, the arms' H modes differ by side, no
    pose, condition or policy matters. H_target is a real effect there (the hand follows the apple), so
    target_responsiveness is left out of the count. Issue 27 saw residual_bias and teleop_default_bias claim in 14
    of their 40 findings over 8 such stores: now none does, at most 10 % of all tested findings claim, no claim's
    interval holds 0, and no other id claims in more than one store (a valid 5 % test claims in 2 of 8 with
    probability 0.057, in 1 of 8 with 0.28: "more than 10 % of 8 stores" cannot be asked of any one id)."""
    stores = dict.fromkeys(TESTED, 0)
    claimed_findings, tested_findings = 0, 0
    for seed in range(8):
        root = tmp_path / f"s{seed}"
        run, study = write_world(root, StoreWorld(), np.random.default_rng(100 + seed))
        for finding_id, findings in findings_by_id(report(run, study, root / "report.html")).items():
            if finding_id not in stores or finding_id == "target_responsiveness":
                continue
            claimed = [f for f in findings if f["verdict"] in CLAIMS]
            for f in claimed:
                assert f["ci95"] is None or not f["ci95"][0] <= 0 <= f["ci95"][1], f
            stores[finding_id] += bool(claimed)
            claimed_findings += len(claimed)
            tested_findings += sum(f["verdict"] != NOT_TESTABLE for f in findings)
    assert stores["residual_bias"] == stores["teleop_default_bias"] == 0, stores
    # pose_policy_interaction claimed in 2 of these 8 stores when its p came from the χ² reference, which is
    # anti-conservative at a few episodes per cell; its p now comes from a parametric bootstrap of the same statistic
    # (metrics.significance.interaction_test). The bound is the one measured before that change.
    assert stores.pop("pose_policy_interaction") <= 2
    assert all(n <= 1 for n in stores.values()), stores
    assert claimed_findings <= 0.1 * tested_findings, (claimed_findings, tested_findings, stores)
