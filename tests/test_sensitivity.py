"""Open-loop joint sensitivity (``handprior sensitivity``): a policy whose hand choice depends on R3 alone."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from cli_helpers import RUNNER, app

from handprior.cli import _common
from handprior.embodiment import DOF, group_slice, joint_index


class ElbowThresholdPolicy:
    """Moves the right arm when the start pose's right elbow (R3) is above ``threshold``, else the left arm.

    The choice is made at the first query of an episode from ``agent_pos`` alone (the images are ignored), so the
    hand choice depends on q0[R3] and nothing else. Loaded as ``python:test_sensitivity:ElbowThresholdPolicy``.
    """

    def __init__(self, threshold: str, chunk: str = "8", **_):
        self.threshold = np.float32(float(threshold))
        self.rows = int(chunk)
        self.side = None

    def reset(self, seed=None):
        self.side = None

    def act(self, observation):
        q = np.asarray(observation["agent_pos"], dtype=np.float32)
        if self.side is None:
            self.side = "right" if q[joint_index("R3")] > self.threshold else "left"
        chunk = np.tile(q.astype(np.float64), (self.rows, 1))
        # The shoulder pitch moves forward (negative) and the elbow bends: both have room at every test pose.
        arm = group_slice(self.side, "arm")
        chunk[:, arm.start + 0] -= np.linspace(0.02, 0.16, self.rows)
        chunk[:, arm.start + 3] -= np.linspace(0.01, 0.08, self.rows)
        return chunk


def _sensitivity(monkeypatch, tmp_path, *args):
    monkeypatch.setattr(_common.err, "width", 10_000)
    result = RUNNER.invoke(app, ["sensitivity", *map(str, args), "--out", str(tmp_path / "s.json")])
    assert result.exit_code == 0, result.output
    return result


def _teleop_default() -> np.ndarray:
    from handprior.poses.defaults import shipped_default_set

    return shipped_default_set()["teleop_default"].values


def test_a_policy_that_reads_only_r3_is_found_by_its_elbow(monkeypatch, tmp_path):
    threshold = float(_teleop_default()[joint_index("R3")])
    result = _sensitivity(
        monkeypatch, tmp_path, "--policy", f"elbow=python:test_sensitivity:ElbowThresholdPolicy?threshold={threshold!r}",
        "--pose", "teleop_default", "--joints", "arms", "--seeds", 3, "--cameras", "cam_high", "--image-size", 32,
        "--n-boot", 300, "--source", "right_sim", "--validation-swaps", tmp_path / "swaps.json", "--json",
    )
    doc = json.loads(result.stdout)
    assert set(doc) == {"pose", "policy", "joints"} and doc["pose"] == "teleop_default" and doc["policy"] == "elbow"
    joints = doc["joints"]
    assert len(joints) == 14 and set(joints[0]) == {"joint", "index", "dH", "ci95"}
    first, others = joints[0], joints[1:]
    assert first["joint"] == "right_elbow_joint" and first["index"] == 10
    lo = first["ci95"][0]
    assert lo > 0 and first["dH"] == pytest.approx(2 / (2 * math.radians(3.0)))  # H jumps from −1 to +1 over 2δ
    for joint in others:
        assert joint["ci95"][0] <= 0 <= joint["ci95"][1], joint
    assert [abs(j["dH"]) for j in joints] == sorted((abs(j["dH"]) for j in joints), reverse=True)
    full = json.loads((tmp_path / "s.json").read_text())
    assert full["schema"] == "handprior.sensitivity/1" and full["ranking"][0] == "right_elbow_joint"
    assert (tmp_path / "s.png").read_bytes().startswith(b"\x89PNG")
    rows = full["validation"]["joints"]
    assert [r["group"] for r in rows] == ["top"] * 3 + ["bottom"] * 3 and rows[0]["short"] == "R3"
    swaps = json.loads((tmp_path / "swaps.json").read_text())["poses"]
    names = {p["name"] for p in swaps}
    assert {"teleop_default", "right_sim"} <= names
    assert {r["condition"] for r in rows if "refused" not in r} == names - {"teleop_default", "right_sim"}
    # The top joint gets its validation swap, or a refusal that says why (from the shipped teleop_default the
    # single-joint R3 swap puts the right hand into the table, so it is refused before any rollout).
    assert "teleop_default+swap[R3]<-right_sim" in names or rows[0].get("refused")
    _report_section_reads_it(tmp_path / "s.json")


def _report_section_reads_it(path):
    """The report's section renders the file as written: ranking, chart, and the validation (no closed-loop cells
    yet, so its tests say they cannot be run)."""
    from handprior.report.sensitivity import section
    from handprior.report.study import SensitivityFiles, Study

    part = section(Study(path=path.parent / "study.json", sensitivity=SensitivityFiles(open_loop=path)), _Cells({}))
    assert part.available and part.data["open_loop"]["ranking"][0] == "right_elbow_joint"
    assert part.body.count("<img") == 1 and "not testable" in part.body
    assert part.data["tests"]["rank_agreement"]["p"] is None and part.data["validation"]["verdict"] == "inconclusive"


def test_a_side_refused_as_infeasible_gives_a_one_sided_difference_with_its_reason(monkeypatch, tmp_path):
    # teleop_default's right thumb_2 (RH2) sits on its upper limit (0), so +δ leaves the limits.
    result = _sensitivity(
        monkeypatch, tmp_path, "--policy", "python:test_sensitivity:ElbowThresholdPolicy?threshold=0",
        "--pose", "teleop_default", "--joints", "RH2,R3", "--seeds", 2, "--locations", "left",
        "--cameras", "cam_high", "--image-size", 32, "--n-boot", 200,
    )
    full = json.loads((tmp_path / "s.json").read_text())
    by_name = {j["short"]: j for j in full["by_delta"][0]["joints"]}
    assert by_name["RH2"]["method"] == "backward"
    assert "outside" in by_name["RH2"]["reason"] and "right_hand_thumb_2_joint" in by_name["RH2"]["reason"]
    assert by_name["R3"]["method"] == "central"
    assert by_name["RH2"]["dH_prior"] is None  # one apple side: H_prior is not defined
    assert "poses swap --base teleop_default" in result.stderr


def test_an_unknown_or_out_of_limits_base_pose_is_refused_naming_it(monkeypatch, tmp_path):
    monkeypatch.setattr(_common.err, "width", 10_000)
    poses = tmp_path / "poses.json"
    values = np.zeros(DOF)
    values[joint_index("R3")] = 5.0
    poses.write_text(json.dumps({"schema": "handprior.poses/1", "poses": [
        {"name": "bent", "values": list(values), "provenance": {"method": "test"}}]}))
    for args, message in ((["--pose", "nope"], "unknown pose 'nope'"),
                          (["--pose", "bent", "--poses", str(poses)], "right_elbow_joint (R3) = 5.0000 rad is outside")):
        result = RUNNER.invoke(app, ["sensitivity", "--policy", "scripted", *args, "--out", str(tmp_path / "s.json")])
        assert result.exit_code == 1 and message in result.stderr, result.stderr
    assert not (tmp_path / "s.json").exists()


def _validation_doc(predicted: list[float]) -> dict:
    groups = ["top"] * 3 + ["bottom"] * 3
    joints = [{"joint": f"j{i}", "short": f"R{i}", "rank": i + 1, "group": g, "condition": f"swap{i}",
               "delta_q": 0.1, "predicted_dH": p, "predicted_dH_prior": p}
              for i, (g, p) in enumerate(zip(groups, predicted))]
    return {"policy": "W", "pose": "base", "validation": {"source": "src", "joints": joints}}


class _Cells:
    """The report's cell lookup over given H_prior values ((policy, pose, condition) → H_prior)."""

    def __init__(self, h_prior: dict):
        from types import SimpleNamespace

        self.stats = {k: SimpleNamespace(h_prior=v, h_prior_ci95=(v - 0.1, v + 0.1), n_episodes=6)
                      for k, v in h_prior.items()}

    def get(self, policy, pose, condition="none"):
        return self.stats.get((policy, pose, condition))


def test_the_sections_two_pre_specified_tests_are_one_holm_family():
    from handprior.report.sensitivity import section_tests, separation, validation_rows
    from handprior.report.verdicts import INCONCLUSIVE, SUPPORTED

    predicted = [0.6, -0.5, 0.4, 0.03, -0.02, 0.01]
    doc = _validation_doc(predicted)
    measured = {("W", "base", "none"): 0.1, **{("W", "base", f"swap{i}"): 0.1 + p for i, p in enumerate(predicted)}}
    rows = validation_rows(doc, _Cells(measured))
    assert [r["measured_dH_prior"] for r in rows] == pytest.approx(predicted)
    # The far held-out poses fail, the near ones succeed: ρ(distance, success) = −1 over 8 poses.
    risk = _risk_doc(distances=[1, 2, 3, 4, 5, 6, 7, 8], success=[1, 1, 1, 0.5, 0.5, 0, 0, 0])
    tests = section_tests(rows, risk)
    agreement, distance = tests["rank_agreement"], tests["distance_held_out"]
    assert agreement["statistic"] == pytest.approx(1.0) and agreement["p"] == pytest.approx(1 / 720)
    assert distance["statistic"] < -0.9 and distance["p"] < 0.01
    assert agreement["p_holm"] == pytest.approx(2 / 720)  # the smaller p doubles under Holm over the two
    assert agreement["verdict"] == distance["verdict"] == SUPPORTED
    assert separation(rows)["difference"] == pytest.approx(np.mean([0.6, 0.5, 0.4]) - np.mean([0.03, 0.02, 0.01]))

    reversed_measurements = {**measured, **{("W", "base", f"swap{i}"): 0.1 - p for i, p in enumerate(predicted)}}
    against = section_tests(validation_rows(doc, _Cells(reversed_measurements)),
                            _risk_doc(distances=[1, 2, 3, 4, 5], success=[0, 0, 0.5, 1, 1]))
    assert against["rank_agreement"]["p"] == pytest.approx(1.0) and against["distance_held_out"]["p"] > 0.9
    assert against["rank_agreement"]["verdict"] == against["distance_held_out"]["verdict"] == INCONCLUSIVE

    missing = {k: v for k, v in measured.items() if k[2] not in ("swap0", "swap1", "swap2", "swap3")}
    untestable = section_tests(validation_rows(doc, _Cells(missing)), _risk_doc([1, 2, 3], [0, 0, 0]))
    assert untestable["rank_agreement"]["p"] is None and untestable["rank_agreement"]["p_holm"] is None
    assert "same success rate" in untestable["distance_held_out"]["reason"]
    assert separation(validation_rows(doc, _Cells(missing)))["difference"] is None
    # Alone in the family, a p keeps its value.
    alone = section_tests(None, risk)
    assert alone["distance_held_out"]["p_holm"] == pytest.approx(alone["distance_held_out"]["p"])
    assert "no validation swaps" in alone["rank_agreement"]["reason"]


def test_the_held_out_distance_test_keeps_its_false_positive_rate():
    """Under no relation (success rates drawn independently of distance) the test rejects at most α of the time."""
    from handprior.report.sensitivity import section_tests

    rng = np.random.default_rng(1)
    rejections = 0
    for _ in range(200):
        success = rng.integers(0, 3, size=12) / 2
        risk = _risk_doc(distances=list(rng.uniform(0, 10, size=12)), success=list(success))
        p = section_tests(None, risk)["distance_held_out"]["p"]
        rejections += p is not None and p < 0.05
    assert rejections / 200 <= 0.05 + 2 * math.sqrt(0.05 * 0.95 / 200)


def _risk_doc(distances: list[float], success: list[float]) -> dict:
    points = [{"policy": "W", "pose": f"p{i}", "mahalanobis": d, "knn": d / 10, "k": 0, "n": 2, "success_rate": s}
              for i, (d, s) in enumerate(zip(distances, success))]
    return {"fit": {"distance": "mahalanobis"}, "held_out": {"points": points}}
