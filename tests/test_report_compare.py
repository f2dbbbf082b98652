"""``handprior report A B --compare``: two synthetic stores (tests/synthetic_store.py) that differ at one pose only;
the comparison pairs episode k of each cell and shows that difference, and only it, as significant."""

from __future__ import annotations

import json

import pytest
from synthetic_store import CellPlan, StorePlan, write_store
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.numerics import current_numerics
from handprior.report.compare import numerics_warnings

_register()
POSES = ("pose01", "pose02", "teleop_default", "right_real")


def plan(policy: str, improved: str | None = None) -> StorePlan:
    cells = {(policy, pose): CellPlan(success=0.95 if pose == improved else 0.5) for pose in POSES}
    return StorePlan(cells, episodes=20)


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    root = tmp_path_factory.mktemp("compare")
    a = write_store(root / "before", plan("P"))
    b = write_store(root / "after", plan("P_aug", improved="right_real"))
    out = root / "compare.html"
    result = CliRunner().invoke(app, ["report", str(a), str(b), "--compare", "--out", str(out), "--window", "20"],
                                catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return json.loads(out.with_suffix(".json").read_text()), out.read_text()


def test_only_the_planted_pose_changes_significantly(comparison):
    doc, page = comparison
    cells = doc["sections"]["cells"]["cells"]
    assert {c["pose"] for c in cells} == set(POSES) and all(c["policy"] == "P → P_aug" for c in cells)
    assert all(c["n_pairs"] == 60 for c in cells), "20 episodes × 3 apple locations, paired by index"
    significant = [c for c in cells if c["significant"]]
    assert [c["pose"] for c in significant] == ["right_real"]
    planted = significant[0]
    assert planted["difference"] > 0.3 and planted["ci95"][0] > 0
    for c in cells:
        if c["pose"] != "right_real":
            assert c["difference"] == 0 and c["p_value"] == 1, "the same draws: every pair agrees"
    assert "Changed significantly: P → P_aug at right_real." in page


def test_the_findings_of_both_are_matched_with_what_changed(comparison):
    doc, _ = comparison
    changes = {(f["id"], f["subject"]): f for f in doc["sections"]["findings"]["findings"]}
    dependence = changes[("pose_dependence", "P")]
    assert dependence["a"]["verdict"] != "supported" and dependence["b"]["verdict"] == "supported"
    assert dependence["changed"]


def test_numerics_are_shown_only_when_both_manifests_have_readable_records():
    here = current_numerics().to_json()
    other = {**here, "numpy_blas": "another BLAS", "cpu_flags": [*here["cpu_flags"], "amx_bf16"]}
    assert numerics_warnings({}, {"numerics": here}) == []
    assert numerics_warnings({"numerics": {"blas": "x"}}, {"numerics": here}) == []  # not a record: nothing said
    assert numerics_warnings({"numerics": here}, {"numerics": here}) == []
    warnings = numerics_warnings({"numerics": here}, {"numerics": other})
    assert len(warnings) == 2 and any("numpy_blas" in w for w in warnings) and any("amx_bf16" in w for w in warnings)


def test_compare_needs_two_stores(tmp_path):
    a = write_store(tmp_path / "a", plan("P"))
    result = CliRunner().invoke(app, ["report", str(a), "--compare", "--out", str(tmp_path / "c.html")])
    assert result.exit_code == 1 and "--compare takes two RUN_DIRs" in result.output
