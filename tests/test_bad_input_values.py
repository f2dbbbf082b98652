"""Inputs validated before the work (issue 32, defects 9–14): a damaged store, an unlabelled episode, groups that
are not what a Table II configuration needs, a resumed checkpoint given another way, degenerate numbers."""

from __future__ import annotations

import numpy as np
import pytest

from bad_input_helpers import commit_episode, digests, handprior, one_line_failure, tiny_dataset, tiny_run_dir
from handprior.evaluation.store import RolloutStore
from handprior.sim.tasks import TARGET_TASK, TASKS, task_names


def test_runs_check_dry_run_exits_1_on_a_damaged_store(tmp_path):
    run = tiny_run_dir(tmp_path / "run")
    steps = next((run / "steps").glob("*.parquet"))
    steps.write_bytes(steps.read_bytes()[:40])
    before = digests(run)
    ran = handprior("runs", "check", run, "--dry-run")
    assert ran.code == 1 and "damaged" in ran.stderr and "Traceback" not in ran.stderr, ran.stderr
    assert digests(run) == before, "--dry-run moves nothing"
    assert handprior("runs", "check", run, "--dry-run", "--json").code == 1
    assert handprior("runs", "check", run).code == 0, "repaired: sound again"


def test_an_ok_episode_without_success_is_refused_not_counted_in_n_only(tmp_path):
    run = tiny_run_dir(tmp_path / "run")
    with RolloutStore(run) as store:
        commit_episode(store, np.random.default_rng(1), "A2", "pose02", "left", 7, success=None)
    for command in ("metrics", "report"):
        extra = ["--out", tmp_path / "r.html"] if command == "report" else []
        one_line_failure(handprior(command, run, *extra), "status ok but no success")


def test_a_store_without_episodes_says_so(tmp_path):
    with RolloutStore(tmp_path / "empty") as store:
        store.write_manifest({"policies": {}})
    one_line_failure(handprior("metrics", tmp_path / "empty"), "no episodes yet")


# -- train --config --groups ------------------------------------------------------------------------------------

GROUP_CAMERAS = {"P_sim": "high,wrist", "P_real": "high"}


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    """A tiny dataset of every task the five groups hold, with the cameras collect-groups gives it."""
    root = tmp_path_factory.mktemp("groups_data")
    found = {}
    for name in ("P_sim", "P_real", *task_names(auxiliary=True)):
        task = TASKS[TARGET_TASK if name in GROUP_CAMERAS else name]
        cameras = GROUP_CAMERAS.get(name, "high,wrist" if task.kind == "nonpick" else "high")
        found[name] = tiny_dataset(root / name, task.instruction, cameras=cameras)
    return found


def _train(groups, out, *extra):
    return handprior("train", "--config", "B2", "--groups", groups, "--out", out, "--steps", "1", "--batch-size",
                     "2", "--image-size", "16", "--threads", "1", "--chunk", "2", "--steps-per-query", "1", *extra)


def test_collect_groups_output_is_what_train_config_reads(datasets, tmp_path):
    groups = tmp_path / "groups"
    reuse = [arg for name, path in datasets.items() for arg in ("--reuse", f"{name}={path}")]
    made = handprior("collect-groups", "--out", groups, *reuse)
    assert made.code == 0, made.stderr
    for given in (groups, groups / "groups.json"):
        ran = _train(given, tmp_path / f"ck_{given.name}")
        assert ran.code == 0, ran.stderr
        assert "checkpoint:" in ran.stdout


def _groups_dir(root, datasets, seven):
    (root / "7-task").mkdir(parents=True)
    (root / "P_sim").symlink_to(datasets["P_sim"])
    for name in seven:
        (root / "7-task" / name).symlink_to(datasets[name])
    return root


@pytest.mark.parametrize("seven, needle", [
    (task_names("pick", auxiliary=True)[:1], "missing"),
    (("PushBlockForward", *task_names("pick", auxiliary=True)[1:]), "PushBlockForward"),
])
def test_a_group_must_hold_each_of_its_tasks_once(datasets, tmp_path, seven, needle):
    groups = _groups_dir(tmp_path / "groups", datasets, seven)
    one_line_failure(_train(groups, tmp_path / "ck"), "7-task", needle)
    assert not (tmp_path / "ck").exists()


def test_a_checkpoint_resumes_however_its_directory_is_given_or_moved(datasets, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec = f"{datasets['P_real']}:H"
    base = ["train", "--dataset", spec, "--batch-size", "2", "--image-size", "16", "--threads", "1", "--chunk", "2",
            "--steps-per-query", "1"]
    assert handprior(*base, "--out", "ck", "--steps", "1").code == 0
    again = handprior(*base, "--out", tmp_path / "ck", "--steps", "2")
    assert again.code == 0 and "resuming" in again.stderr, again.stderr
    (tmp_path / "ck").rename(tmp_path / "moved")
    moved = handprior(*base, "--out", "moved", "--steps", "3")
    assert moved.code == 0 and "resuming" in moved.stderr, moved.stderr
    other = handprior(*base, "--out", "moved", "--steps", "4", "--lr", "0.1")
    one_line_failure(other, "lr")
    state = tmp_path / "moved" / "training_state.pt"
    state.write_bytes(state.read_bytes()[:100])
    one_line_failure(handprior(*base, "--out", "moved", "--steps", "4"), "training_state.pt", "damaged")


def test_train_names_an_unknown_camera_format_and_a_malformed_info_json(datasets, tmp_path):
    one_line_failure(handprior("train", "--dataset", f"{datasets['P_real']}:Q", "--out", tmp_path / "ck"),
                     "unknown camera format 'Q'")
    broken = tmp_path / "broken"
    (broken / "meta").mkdir(parents=True)
    (broken / "meta" / "info.json").write_text("[1, 2]")
    one_line_failure(handprior("train", "--dataset", broken, "--out", tmp_path / "ck"), "info.json", "features")
    study = tmp_path / "study.json"
    study.write_text('{"P_sim": 3, "7-task": [null]}')
    one_line_failure(handprior("train", "--config", "B2", "--groups", study, "--out", tmp_path / "ck"),
                     "must be a dataset path or a list of them")


# -- numbers ----------------------------------------------------------------------------------------------------

SENSITIVITY = ["sensitivity", "--policy", "scripted", "--pose", "teleop_default"]


@pytest.mark.parametrize("argv, needles", [
    ([*SENSITIVITY, "--delta", "nan"], ["--delta", "(0, 30]"]),
    ([*SENSITIVITY, "--delta", "1000"], ["--delta", "(0, 30]"]),
    ([*SENSITIVITY, "--delta", "-1"], ["--delta"]),
    ([*SENSITIVITY, "--locations", "left,left"], ["each value once"]),
    (["sweep", "--policy", "scripted", "--joints", "R3,R5", "--base", "teleop_default", "--span", "0"], ["--span"]),
    (["sweep", "--policy", "scripted", "--joints", "R3,R5", "--base", "teleop_default", "--span", "-0.1"], ["--span"]),
    (["sweep", "--policy", "scripted", "--joints", "R3,R3", "--base", "teleop_default"], ["two different joints"]),
    (["sweep", "--policy", "scripted", "--plane", "pc1,pc1"], ["two different components"]),
    (["sweep", "--policy", "scripted", "--joints", "R3,R5", "--base", "teleop_default", "--grid", "100000x100000"],
     ["--grid", "at most 10000"]),
    (["plan", "--h-difference", "-0.1"], ["--h-difference", "(0, 2]"]),
    (["plan", "--success-difference", "0.6"], ["must be rates"]),
])
def test_degenerate_numbers_are_refused_before_any_work(argv, needles, tmp_path):
    ran = handprior(*argv, "--out", tmp_path / "out") if argv[0] != "plan" else handprior(*argv)
    one_line_failure(ran, *needles)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv", [
    ["plan", "--h-difference", "inf"],
    ["plan", "--h-difference", "0.1", "--h-sd", "inf"],
    ["plan", "--success-difference", "nan"],
    ["plan", "--success-difference", "0.3", "--poses", "100000000000000000000"],
])
def test_a_non_finite_or_huge_number_is_a_usage_error_naming_its_flag(argv):
    one_line_failure(handprior(*argv), argv[-2], code=2)


def test_plan_sides_is_at_most_the_apple_locations():
    one_line_failure(handprior("plan", "--success-difference", "0.3", "--sides", "100"), "--sides", code=2)


@pytest.mark.parametrize("start, code", [("9223372036854775807", 2), ("1000000000", 1)])
def test_an_episode_index_past_a_billion_is_refused_before_any_episode(start, code, tmp_path):
    poses = tmp_path / "poses.json"
    assert handprior("poses", "build", "--out", poses).code == 0
    ran = handprior("eval", "--policy", "scripted", "--poses", poses, "--select", "teleop_default", "--locations",
                    "left", "--episodes", "2", "--episode-start", start, "--workers", "1", "--out", tmp_path / "run")
    one_line_failure(ran, "--episode-start", code=code)
    assert not (tmp_path / "run" / "episodes").exists() or not any((tmp_path / "run" / "episodes").iterdir())


def test_an_episode_start_that_is_not_an_integer_is_a_usage_error(tmp_path):
    ran = handprior("eval", "--policy", "scripted", "--poses", tmp_path / "p.json", "--episode-start", "1e23",
                    "--out", tmp_path / "run")
    one_line_failure(ran, "--episode-start", code=2)
