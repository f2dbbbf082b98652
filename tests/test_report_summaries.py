"""The summaries at the top of the report: findings at a glance and the diagnosis with next steps, on synthetic
stores of the documented format (tests/synthetic_store.py) with a planted weak pose and a planted hand bias, and
on a null store where nothing differs."""

from __future__ import annotations

import json
import re

import pytest
from synthetic_store import CellPlan, StorePlan, several_policies_plan, several_policies_study, write_store
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.metrics.power import plan_success
from handprior.report.verdicts import FINDINGS, INCONCLUSIVE, SUPPORTED

_register()


def build(root, plan: StorePlan, study: dict | None = None) -> tuple[dict, str]:
    run = write_store(root / "run", plan)
    args = ["report", str(run), "--out", str(root / "report.html"), "--window", "20"]
    if study is not None:
        (root / "study.json").write_text(json.dumps(study))
        args += ["--study", str(root / "study.json")]
    result = CliRunner().invoke(app, args, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return json.loads((root / "report.json").read_text()), (root / "report.html").read_text()


def open_loop_doc(policy: str, pose: str, ranked: list[tuple[str, str, float]]) -> dict:
    """A ``handprior.sensitivity/1`` document (docs/sensitivity.md) with the given ranking (short, joint, dH)."""
    joints = [{"short": short, "joint": joint, "method": "central", "dH": dh, "dH_ci95": [dh - 0.5, dh + 0.5],
               "dH_prior": dh / 2, "dH_prior_ci95": [dh / 2 - 0.3, dh / 2 + 0.3], "dH_target": 0.0,
               "dH_target_ci95": [-0.1, 0.1]} for short, joint, dh in ranked]
    return {"schema": "handprior.sensitivity/1", "policy": policy, "pose": pose, "n_queries": 84, "seconds": 12.0,
            "settings": {"deltas_deg": [3.0], "seeds": [0, 1, 2], "locations": ["left", "right"], "queries": 1},
            "base": {"h": 0.4}, "by_delta": [{"delta_deg": 3.0, "joints": joints}],
            "ranking": [joint for _, joint, _ in ranked]}


@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    root = tmp_path_factory.mktemp("planted")
    ranked = [("R3", "right_elbow_joint", 3.1), ("R5", "right_wrist_roll_joint", -1.4), ("L3", "left_elbow_joint", 0.2)]
    (root / "sensitivity.json").write_text(json.dumps(open_loop_doc("A2", "teleop_default", ranked)))
    study = {**several_policies_study(), "sensitivity": {"open_loop": "sensitivity.json"}}
    return build(root, several_policies_plan(), study)


@pytest.fixture(scope="module")
def null(tmp_path_factory):
    cells = {(p, s): CellPlan(success=0.6) for p in ("A1", "A2", "B1") for s in ("pose01", "pose02", "teleop_default")}
    return build(tmp_path_factory.mktemp("null"), StorePlan(cells, episodes=4))


def test_the_glance_table_comes_first_with_a_row_per_finding(planted):
    doc, page = planted
    assert list(doc["sections"])[:2] == ["glance", "diagnosis"]
    assert page.index('id="glance-table"') < page.index('<section id="overview"')
    findings = doc["sections"]["findings"]["findings"]
    rows = doc["sections"]["glance"]["rows"]
    assert [(r["id"], r["subject"], r["verdict"]) for r in rows] == [(f["id"], f["subject"], f["verdict"])
                                                                    for f in findings]
    assert len(re.findall(r'<tr class="finding"', page)) == len(findings)
    assert len(re.findall(r'<tr class="prose"[^>]* hidden>', page)) == len(findings), "the prose starts folded"
    by = {(r["id"], r["subject"]): r for r in rows}
    assert by[("pose_dependence", "A2")]["question"] == "pose_dependence"
    assert by[("teleop_default_bias", "A2")]["question"] == "bias"
    assert by[("diversification", "A1 → A2")]["policies"] == ["A1", "A2"]
    assert by[("swap_intervention", "A2 at teleop_default")]["question"] == "interventions"
    assert by[("auxiliary_natural_ratio", "A1 → B1 → B2")]["unit_of_inference"] == "recipe"
    # One checkpoint per recipe: a recipe finding whose test's unit is the episode pair.
    assert by[("diversification", "A1 → A2")]["unit_of_inference"] == "recipe"
    assert by[("diversification", "A1 → A2")]["test_unit"] == "episode"
    assert by[("swap_intervention", "A2 at teleop_default")]["unit_of_inference"] == "checkpoint"
    assert by[("augmentation", "B1 → B2")]["paper_effect"] == FINDINGS["augmentation"].paper_effect


def test_the_diagnosis_names_the_planted_weak_pose_and_the_planted_bias(planted):
    doc, page = planted
    diagnosis = {d["policy"]: d for d in doc["sections"]["diagnosis"]["policies"]}
    assert doc["sections"]["diagnosis"]["supported"]
    weak = diagnosis["A2"]["weak_poses"]
    assert [w["pose"] for w in weak] == ["right_real"]
    assert weak[0]["cause"] == "other" and weak[0]["failure_stage"] == "reach", "planted: failures stop at reach"
    assert weak[0]["success"]["ci95"][1] < 0.5
    assert [(b["pose"], b["cause"]) for b in diagnosis["A2"]["biases"]] == [("teleop_default", "hand prior")]
    assert all(not d["weak_poses"] and not d["biases"] for p, d in diagnosis.items() if p != "A2")
    assert [j["short"] for j in diagnosis["A2"]["joints"]["top"]] == ["R3", "R5", "L3"], "the sensitivity ranking"
    assert all(d["joints"] is None for p, d in diagnosis.items() if p != "A2"), "the results are A2's only"
    assert "moves most with R3" in page
    glance = page[page.index('<section id="glance"'):page.index('<section id="diagnosis"')]
    assert "A2 fails at right_real" in glance and "A2: hand prior at teleop_default" in glance, "the headline"
    plan = plan_success(FINDINGS["augmentation"].paper_effect, weak[0]["success"]["rate"], poses=1, sides=3)
    commands = weak[0]["commands"]
    assert commands[0].startswith("handprior poses augment --around right_real")
    assert f"--select right_real --episodes {plan.per_pose_side} " in commands[-1]
    assert weak[0]["plan"]["needed"] == plan.needed
    section = page[page.index('<section id="diagnosis"'):page.index('<section id="overview"')]
    anchors = set(re.findall(r'href="#(finding-[0-9a-f]+)"', section))
    rows = {r["anchor"]: r for r in doc["sections"]["glance"]["rows"]}
    assert anchors and anchors <= set(rows), "every statement links to a finding's row"
    linked = {(rows[a]["id"], rows[a]["subject"]) for a in anchors}
    assert {("pose_dependence", "A2"), ("teleop_default_bias", "A2")} <= linked


def test_on_a_null_store_nothing_is_supported_and_the_needed_n_is_given(null):
    doc, page = null
    section = doc["sections"]["diagnosis"]
    assert not section["supported"]
    assert all(not d["weak_poses"] and not d["biases"] for d in section["policies"])
    html_part = page[page.index('<section id="diagnosis"'):page.index('<section id="overview"')]
    assert "Nothing is supported" in html_part
    assert "Nothing is supported" in page[page.index('<section id="glance"'):page.index('<section id="diagnosis"')]
    findings = {(f["id"], f["subject"]): f for f in doc["sections"]["findings"]["findings"]}
    verdicts = [findings[("pose_dependence", policy)]["verdict"] for policy in ("A1", "A2", "B1")]
    assert SUPPORTED not in verdicts and INCONCLUSIVE in verdicts, "4 episodes per side cannot tell"
    assert len(re.findall(r"needs n ≈ \d+", html_part)) >= verdicts.count(INCONCLUSIVE)


def test_the_diagnosis_line_speaks_per_recipe_not_per_checkpoint():
    """With K training seeds the line names each recipe's pose once ("3 of 5 checkpoints"), most shared first, and
    at most HEADLINE_ITEMS statements (the full demo's 31 checkpoints had filled the first screen)."""
    from handprior.report import html
    from handprior.report.sections.glance import HEADLINE_ITEMS, _headline

    weak = {"pose": "pose03", "success": {"rate": 0.0}, "cause": "activity bias without a hand bias"}
    policies = [{"policy": f"H@seed{s}", "weak_poses": [weak] if s < 3 else [], "biases": []} for s in range(5)]
    policies += [{"policy": "W@seed0", "weak_poses": [{**weak, "pose": f"pose{i:02d}"} for i in range(12)],
                  "biases": [{"pose": "teleop_default", "cause": "hand prior"}]}]
    diagnosis = html.Section("diagnosis", "Diagnosis", "", {"policies": policies})
    line = _headline(diagnosis, lambda policy: policy.split("@")[0])
    assert line.count("H (3 of 5 checkpoints) fails at pose03") == 1 and "H@seed" not in line
    assert line.index("W fails at pose00") < line.index("H (3 of 5") < line.index("W fails at pose01"), (
        "each recipe named before any gets its second statement")
    assert line.count(" fails at ") + line.count(": hand prior") == HEADLINE_ITEMS
    assert f"and {13 + 1 - HEADLINE_ITEMS} more statements" in line
