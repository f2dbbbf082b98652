"""The training-composition study: ``demo --configs`` (letters, steps, study.json), the trend test, the report's
composition section and findings on a rollout store written by hand, and a small calibration of those findings."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.demo import QUICK, Demo, parse_configs
from handprior.metrics.trend import ordered_trend_test
from handprior.report.calibration import SimulationSizes
from handprior.report.composition_calibration import COMPOSITION_IDS, calibrate_composition
from handprior.report.study import StudyError, load_study
from handprior.report.verdicts import CLAIMS, FINDINGS, SUPPORTED
from handprior.vocabulary import TABLE2_CONFIGURATIONS
from stores import HandWrittenStore

_register()


def test_configs_letters_name_table2_groups():
    assert parse_configs("all") == TABLE2_CONFIGURATIONS
    assert parse_configs("e, A") == ("A1", "A2", "E"), "Table II order, whatever the order given"
    assert parse_configs("b") == ("B1", "B2", "B3")
    assert parse_configs("A1,b,c1,d,e") == ("A1", "B1", "B2", "B3", "C1", "D", "E"), "single IDs too"
    with pytest.raises(ValueError, match="'f'.*a,b,c,d,e"):
        parse_configs("a,f")
    result = CliRunner().invoke(app, ["demo", "--configs", "x", "--out", "unused"])
    assert result.exit_code == 2 and "--configs" in result.output


def test_the_composition_steps_are_handprior_commands(tmp_path, monkeypatch):
    steps = {}
    monkeypatch.setattr(Demo, "_step", lambda self, name, args: steps.setdefault(name, [str(a) for a in args]))
    demo = Demo(tmp_path, QUICK, quick=True, workers=1, log=lambda _: None, configs=parse_configs("b,d"))
    groups = tmp_path / "groups"
    groups.mkdir()
    (groups / "groups.json").write_text(json.dumps({"schema": "handprior.groups/1", "groups": {
        "P_sim": {"dataset_args": [f"{groups}/P_sim:W"]}, "7-task": {"dataset_args": [f"{groups}/tasks/T:H"]}}}))
    demo._composition()
    assert steps["collect_groups"][:3] == ["collect-groups", "--out", str(groups)] and "--quick" in steps["collect_groups"]
    reuse = [steps["collect_groups"][i + 1] for i, a in enumerate(steps["collect_groups"]) if a == "--reuse"]
    assert reuse == [f"P_sim={tmp_path / 'data' / 'diversified'}", f"P_real={tmp_path / 'data' / 'real'}"], (
        "the demo's own diversified and real datasets are the groups' P_sim and P_real")
    assert json.loads((groups / "table2_groups.json").read_text()) == {
        "P_sim": [f"{groups}/P_sim"], "7-task": [f"{groups}/tasks/T"]}, "paths without the formats"
    for name in ("B1", "B2", "B3", "D"):
        train = steps[f"train_config_{name}"]
        assert train[:3] == ["train", "--config", name] and train[train.index("--out") + 1].endswith(f"policies/{name}")
    evaluation = steps["eval_composition_B1-B2-B3-D"]
    assert evaluation[evaluation.index("--out") + 1] == str(tmp_path / "runs" / "composition")
    assert evaluation[evaluation.index("--locations") + 1] == "left,center,right"
    assert [evaluation[i + 1] for i, a in enumerate(evaluation) if a == "--policy"] == [
        f"{n}=builtin:{tmp_path / 'policies' / n}" for n in ("B1", "B2", "B3", "D")]


def test_the_trend_test_keeps_its_level_under_no_effect_and_finds_a_fall():
    rng = np.random.default_rng(0)
    blocks = np.repeat(np.arange(60), 4)
    rank = np.tile(np.arange(4), 60)
    p_null = [ordered_trend_test(rng.random(240) < 0.5, rank, blocks).p_value for _ in range(400)]
    assert 0.02 <= np.mean(np.array(p_null) < 0.05) <= 0.09, "two-sided level 5 %"
    falling = rng.random(240) < np.array([0.8, 0.6, 0.4, 0.2])[rank]
    result = ordered_trend_test(falling, rank, blocks)
    assert result.p_value < 0.01 and -0.25 < result.estimate < -0.15, "−20 points per step"
    assert result.ci95[0] < result.estimate < result.ci95[1]


def test_with_few_successes_the_trend_test_is_a_permutation_test_that_keeps_its_level():
    # 4 configurations × 51 episodes at a 2 % success rate: ~4 successes, where the normal tail rejects too often.
    rng = np.random.default_rng(1)
    blocks, rank = np.repeat(np.arange(51), 4), np.tile(np.arange(4), 51)
    p_null = np.array([ordered_trend_test(rng.random(204) < 0.02, rank, blocks).p_value for _ in range(200)])
    assert np.mean(p_null < 0.05) <= 0.06
    again = rng.random(204) < 0.02
    assert ordered_trend_test(again, rank, blocks).p_value == ordered_trend_test(again, rank, blocks).p_value


RATES = {"A1": 0.9, "A2": 0.5, "B1": 0.7, "B2": 0.1, "B3": 0.05, "C1": None, "C2": 0.5, "D": 0.9, "E": None}
"""Planted: a fall A1 → B3 and B2 → D; C1 and E repeat B1 and D episode by episode (no zero-fill effect, and no
diagnostic difference D → E)."""
POSES = ("pose01", "pose02", "teleop_default", "right_sim")


@pytest.fixture(scope="module")
def composition_report(tmp_path_factory):
    root = tmp_path_factory.mktemp("composition")
    rng = np.random.default_rng(11)
    store = HandWrittenStore(root / "run", rng)
    copies = {"C1": "B1", "E": "D"}
    outcomes = {}
    for name in TABLE2_CONFIGURATIONS:
        for pose in POSES:
            for location in ("left", "center", "right"):
                for k in range(6):
                    key = (pose, location, k)
                    success = outcomes[(copies[name], *key)] if name in copies else bool(rng.random() < RATES[name])
                    outcomes[(name, *key)] = success
                    store.episode(name, pose, "none", location, k, success, "right" if k % 2 else "left")
    study = {"title": "composition", "main_episodes": [0, 6],
             "composition": {"configurations": {name: name for name in TABLE2_CONFIGURATIONS}}}
    (root / "study.json").write_text(json.dumps(study))
    out = root / "report.html"
    result = CliRunner().invoke(app, ["report", str(root / "run"), "--study", str(root / "study.json"),
                                      "--out", str(out), "--window", "20"])
    assert result.exit_code == 0, result.output
    return json.loads(out.with_suffix(".json").read_text()), out.read_text()


def test_the_composition_section_compares_the_nine_configurations(composition_report):
    report, page = composition_report
    section = report["sections"]["composition"]
    assert section["available"]
    assert [c["configuration"] for c in section["configurations"]] == list(TABLE2_CONFIGURATIONS)
    b2 = next(c for c in section["configurations"] if c["configuration"] == "B2")
    assert b2["paper_success"] == 0.403 and b2["groups"]["all"]["success"]["n"] == 4 * 3 * 6
    assert set(b2["groups"]) == {"all", "diversified", "diagnostic"}
    assert b2["groups"]["diversified"]["success"]["n"] == 2 * 3 * 6, "pose01, pose02"
    assert "wrong_hand" in b2["groups"]["diagnostic"] and "bimanual_indecision" in b2["groups"]["diagnostic"]
    assert "A1 61.5 %" in page and "C1 80.9 %" in page and "E 72.4 %" in page, "captions give the paper's figures"


def test_the_composition_findings_follow_their_tests(composition_report):
    report, _ = composition_report
    findings = {f["id"]: f for f in report["sections"]["composition"]["findings"]}
    everywhere = [f for f in report["sections"]["findings"]["findings"] if f["id"] in COMPOSITION_IDS]
    assert [f["verdict"] for f in everywhere] == [f["verdict"] for f in report["sections"]["composition"]["findings"]]
    assert findings["auxiliary_natural_ratio"]["verdict"] == SUPPORTED and findings["auxiliary_natural_ratio"]["effect"] < 0
    assert findings["sim_ratio_reweighting"]["verdict"] == SUPPORTED and findings["sim_ratio_reweighting"]["n"] == 72
    zero_fill = [f for f in everywhere if f["id"] == "wrist_zero_fill"]
    assert len(zero_fill) == 2 and all(f["effect"] == 0 and f["verdict"] not in CLAIMS for f in zero_fill)
    assert findings["diagnostic_robustness"]["effect"] == 0 and findings["diagnostic_robustness"]["verdict"] not in CLAIMS
    for finding_id in COMPOSITION_IDS:
        assert FINDINGS[finding_id].family and report["sections"]["verdicts"]["findings"][finding_id]["claim"]


def test_a_study_naming_unknown_configurations_or_policies_is_refused(tmp_path, composition_report):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"composition": {"configurations": {"F1": "x"}}}))
    with pytest.raises(StudyError, match="F1.*A1, A2"):
        load_study(bad)
    bad.write_text(json.dumps({"composition": {"configurations": {"A1": 3}}}))
    with pytest.raises(StudyError, match="non-empty policy name"):
        load_study(bad)
    report, _ = composition_report
    run = report["sources"][0]
    bad.write_text(json.dumps({"composition": {"configurations": {"A1": "nobody"}}}))
    result = CliRunner().invoke(app, ["report", run, "--study", str(bad), "--out", str(tmp_path / "r.html")])
    assert result.exit_code == 1 and "composition.configurations.A1" in result.output


def test_a_small_calibration_of_the_composition_findings():
    result = calibrate_composition(SimulationSizes(main=5, probe=0, augment=0), null_studies=20, planted_studies=6,
                                   seed=5)
    for finding_id in COMPOSITION_IDS:
        assert result["worlds"]["mirror"]["claim"][finding_id] <= 0.2, finding_id
        assert not result["worlds"]["mirror"]["disagreements"][finding_id], finding_id
    assert result["planted"]["sim_ratio_reweighting"] >= 0.8, "40 → 62 % over 255 pairs"
    assert result["planted"]["auxiliary_natural_ratio"] >= 0.8


@pytest.mark.slow  # the tiny demo (~5 min on a quiet machine) plus the groups, nine trainings and 459 episodes
def test_tiny_demo_with_every_configuration_reports_the_composition(tmp_path):
    import subprocess
    import sys

    from test_demo import TINY

    sizes = tmp_path / "sizes.json"
    sizes.write_text(json.dumps(TINY))
    out = tmp_path / "demo"
    command = [sys.executable, "-m", "handprior", "demo", "--sizes", str(sizes), "--workers", "2", "--out", str(out),
               "--configs", "all"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=3600)
    assert result.returncode == 0, result.stderr[-3000:]
    commands = (out / "commands.sh").read_text().splitlines()
    study = json.loads((out / "study.json").read_text())
    mapped = study["composition"]["configurations"]
    reused = {c for c, policy in mapped.items() if policy != c}
    assert reused == {"A1", "A2"}, "A1 and A2 are the A-group's diversified_H and diversified_W, not trained again"
    assert sum(line.startswith("handprior train --config") for line in commands) == 9 - len(reused)
    assert sum(line.startswith("handprior collect-groups") for line in commands) == 1
    report = json.loads((out / "report.json").read_text())
    section = report["sections"]["composition"]
    assert section["available"] and [c["configuration"] for c in section["configurations"]] == list(
        TABLE2_CONFIGURATIONS)
    # Every configuration ran the 17 poses × 3 locations; at tiny sizes a pose derived from the few demonstrations
    # may be infeasible (right_sim touched the table in one run): refused with its reason, not run, not counted.
    from handprior.evaluation.store import read_episodes

    episodes = [*read_episodes(out / "runs" / "composition").to_pylist(),
                *read_episodes(out / "runs" / "study").to_pylist()]
    for c in section["configurations"]:
        recipe = mapped[c["configuration"]]
        checkpoints = study.get("seeds", {}).get(recipe, [recipe])
        mine = [r for r in episodes if r["policy"] in checkpoints and r["condition"] == "none"
                and r["episode_index"] < study["main_episodes"][1]]
        assert len(mine) == 17 * 3 * len(checkpoints) and {r["status"] for r in mine} <= {"ok", "infeasible_pose"}
        # A recipe of several checkpoints shows its first (its findings use them all).
        assert c["policy"] == checkpoints[0]
        assert c["groups"]["all"]["success"]["n"] == sum(r["status"] == "ok" for r in mine if r["policy"] == c["policy"])
    assert {f["id"] for f in section["findings"]} == set(COMPOSITION_IDS)
    groups = json.loads((out / "groups" / "groups.json").read_text())
    assert groups["datasets"]["P_sim"]["path"] == str(out / "data" / "diversified")
    assert groups["datasets"]["P_sim"]["reused"] and not groups["datasets"]["PickOrangeBowl"]["reused"]
    training = {row["policy"]: row["mixture"] for row in report["sections"]["training"]["policies"]}
    assert training["D"]["mode"] == "reweighted" and training["B2"]["mode"] == "natural"
    again = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "[run]" not in again.stderr, "a finished demo resumes to nothing"
