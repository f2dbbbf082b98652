"""No command overwrites its inputs (issue 32, defects 1–5 and 8): every output path — the derived ones too — is
checked before any work, and a refused command leaves every file as it was."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bad_input_helpers import digests, handprior, one_line_failure, tiny_dataset, tiny_run_dir


@pytest.fixture()
def run_dir(tmp_path) -> Path:
    return tiny_run_dir(tmp_path / "run")


def test_report_refuses_a_json_beside_the_html_that_is_the_study_file(run_dir, tmp_path):
    study = tmp_path / "study.json"
    study.write_text(json.dumps({"title": "mine"}))
    before = digests(study, run_dir)
    ran = handprior("report", run_dir, "--study", study, "--out", tmp_path / "study.html")
    one_line_failure(ran, "--study", str(study), "overwritten")
    assert digests(study, run_dir) == before and not (tmp_path / "study.html").exists()


def test_report_refuses_an_out_inside_the_store_it_reads(run_dir):
    before = digests(run_dir)
    one_line_failure(handprior("report", run_dir, "--out", run_dir / "manifest.html"), "manifest.html", "RUN_DIR")
    assert digests(run_dir) == before


def test_report_refuses_an_out_inside_another_store(run_dir, tmp_path):
    other = tiny_run_dir(tmp_path / "other")
    before = digests(other)
    one_line_failure(handprior("report", run_dir, "--out", other / "manifest.html"), "rollout store")
    assert digests(other) == before


@pytest.mark.parametrize("command", [
    ["sensitivity", "--policy", "scripted", "--pose", "teleop_default"],
    ["poses", "risk", "--run", "RUN", "--dataset", "DATASET"],
])
def test_a_png_beside_the_json_that_is_the_json_itself_is_refused(command, run_dir, tmp_path):
    dataset = tiny_dataset(tmp_path / "dataset")
    out = tmp_path / "X.png"
    argv = [str(run_dir) if a == "RUN" else str(dataset) if a == "DATASET" else a for a in command]
    one_line_failure(handprior(*argv, "--out", out), str(out), "the second would replace the first")
    assert not out.exists()


def test_sensitivity_refuses_validation_swaps_on_its_own_out(tmp_path):
    swaps = tmp_path / "swaps.json"
    ran = handprior("sensitivity", "--policy", "scripted", "--pose", "teleop_default", "--source", "right_sim",
                    "--validation-swaps", swaps, "--out", swaps)
    one_line_failure(ran, "--validation-swaps", "--out")
    assert not swaps.exists()


@pytest.mark.parametrize("command", [
    ["poses", "swap", "--base", "teleop_default", "--source", "right_sim", "--poses", "POSES"],
    ["poses", "mirror", "teleop_default", "--poses", "POSES"],
    ["poses", "augment", "--around", "teleop_default", "--poses", "POSES"],
    ["poses", "render", "POSES"],
])
def test_a_pose_command_refuses_to_write_over_its_pose_file(command, tmp_path):
    poses = tmp_path / "poses.json"
    assert handprior("poses", "build", "--out", poses).code == 0
    before = digests(poses)
    ran = handprior(*[str(poses) if a == "POSES" else a for a in command], "--out", poses)
    one_line_failure(ran, "is the input", str(poses))
    assert digests(poses) == before


def _sweep(out: Path, *extra) -> list:
    return ["sweep", "--policy", "scripted", "--joints", "R3,R5", "--base", "teleop_default", "--grid", "2x2",
            "--episodes", "1", "--locations", "left", "--workers", "1", "--image-size", "16", "--cameras",
            "cam_high", "--max-steps", "2", "--out", out, *extra]


def test_a_sweep_that_cannot_resume_changes_nothing(tmp_path):
    out = tmp_path / "sweep"
    first = handprior(*_sweep(out, "--span", "0.05"))
    assert first.code == 0, first.stderr
    before = digests(out)
    ran = handprior(*_sweep(out, "--span", "0.1"))
    assert ran.code == 1 and "manifest.json" in ran.stderr and "Traceback" not in ran.stderr, ran.stderr
    assert digests(out) == before, "poses.json (and everything else) as it was"


def test_a_sweep_with_an_unknown_location_writes_nothing(tmp_path):
    out = tmp_path / "sweep"
    ran = handprior(*[a if a != "left" else "up" for a in _sweep(out)])
    assert ran.code == 1 and "--locations" in ran.stderr and "up" in ran.stderr, ran.stderr
    assert not out.exists()


def test_a_sweep_refuses_a_pose_file_inside_its_own_directory(tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    poses = out / "poses.json"
    assert handprior("poses", "build", "--out", poses).code == 0
    before = digests(poses)
    one_line_failure(handprior(*_sweep(out, "--poses", poses)), "poses.json", "is the input --poses")
    assert digests(poses) == before


def test_eval_refuses_a_dataset_as_its_store(tmp_path):
    dataset = tiny_dataset(tmp_path / "dataset")
    poses = tmp_path / "poses.json"
    assert handprior("poses", "build", "--out", poses).code == 0
    before = digests(dataset)
    ran = handprior("eval", "--policy", "scripted", "--poses", poses, "--episodes", "1", "--out", dataset)
    one_line_failure(ran, "LeRobot dataset", str(dataset))
    assert digests(dataset) == before


@pytest.mark.parametrize("where", ["dataset", "run"])
def test_collect_refuses_to_write_inside_a_dataset_or_a_store(where, tmp_path):
    container = tiny_dataset(tmp_path / "dataset") if where == "dataset" else tiny_run_dir(tmp_path / "run")
    poses = tmp_path / "poses.json"
    assert handprior("poses", "build", "--out", poses).code == 0
    before = digests(container)
    ran = handprior("collect", "--poses", poses, "--locations", "left", "--episodes", "1", "--out",
                    container / "inner")
    one_line_failure(ran, str(container))
    assert digests(container) == before
