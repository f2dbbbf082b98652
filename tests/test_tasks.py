"""The task registry: PickApple unchanged, every auxiliary task's scene, goal, expert, dataset and CLI; the groups.

Sizes are small (one episode per task in the default suite); the ≥ 40-episode expert check per task is ``slow``.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.evaluation.collect import CollectConfig, collect_dataset
from handprior.data.lerobot import open_dataset
from handprior.sim.tasks.expert import task_expert
from handprior.data.writer import DEFAULT_TASK
from handprior.designs.groups import (
    GROUP_NAMES,
    group_datasets,
    group_members,
    planned_episodes,
)
from handprior.poses.diversified import diversified_poses
from handprior.sim.env import PickAppleEnv
from handprior.sim.labels import Labeller, StepFacts
from handprior.sim.scene import SceneConfig, build_model
from handprior.vocabulary import CAMERAS
from handprior.sim.tasks import TARGET_TASK, TASKS, get_task, task_names

_register()
RUNNER = CliRunner()
POSES = diversified_poses()
AUXILIARY = task_names(auxiliary=True)


def run_episode(env: PickAppleEnv, expert, pose, location: str, seed: int):
    obs, _ = env.reset(seed=seed, options={"pose": pose, "apple_location": location})
    expert.reset(seed=seed)
    while True:
        for action in expert.act(obs):
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                return info["episode_label"]


# --- the registry -------------------------------------------------------------------------------------------


def test_registry_holds_the_target_task_first_and_seven_pick_and_six_nonpick_auxiliary_tasks() -> None:
    assert next(iter(TASKS)) == TARGET_TASK == "PickApple"
    assert len(task_names("pick", auxiliary=True)) >= 7 and len(task_names("nonpick")) >= 6
    instructions = [t.instruction for t in TASKS.values()]
    assert len(set(instructions)) == len(instructions), "each task has its own instruction"
    assert TASKS[TARGET_TASK].instruction == DEFAULT_TASK
    for task in TASKS.values():
        assert task.locations and all(x in ("left", "center", "right") for x in task.locations)
    with pytest.raises(KeyError, match="unknown task 'Nope'.*PickApple"):
        get_task("Nope")


def test_sim_tasks_lists_every_task_and_json_is_only_json() -> None:
    result = RUNNER.invoke(app, ["sim", "tasks", "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)
    assert rows == [{"name": t.name, "kind": t.kind, "instruction": t.instruction} for t in TASKS.values()]
    table = RUNNER.invoke(app, ["sim", "tasks"])
    assert table.exit_code == 0 and all(name in table.stdout for name in TASKS)


def test_pick_apple_env_is_the_default_and_unchanged() -> None:
    default, named = PickAppleEnv(render_every=0, cameras=()), PickAppleEnv(render_every=0, cameras=(), task="PickApple")
    assert default.model is named.model is build_model(SceneConfig()), "PickApple builds the one PickApple scene"
    trajectories = []
    for env in (default, named):
        expert = task_expert(env.task_definition, 8)
        obs, _ = env.reset(seed=3, options={"pose": POSES["pose02"], "apple_location": "left"})
        expert.reset(seed=3)
        states = [obs["agent_pos"]]
        for action in expert.act(obs):
            obs, *_ = env.step(action)
            states.append(obs["agent_pos"])
        trajectories.append(np.array(states))
    assert np.array_equal(*trajectories)
    assert type(task_expert(default.task_definition, 8)).__name__ == "ScriptedExpert"


# --- scenes, goals and labels -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", AUXILIARY)
def test_every_task_scene_keeps_the_robot_and_cameras_and_shows_its_object(name: str) -> None:
    env = PickAppleEnv(task=name, cameras=("cam_high",), image_size=(64, 64))
    assert env.model.nu == 28 and all(env.model.camera(c) is not None for c in CAMERAS)
    location = env.task_definition.locations[0]
    obs, info = env.reset(seed=0, options={"apple_location": location})
    assert info["pose_error"] < 1e-3
    start = obs["pixels"]["cam_high"].astype(int)
    # The object is what the head camera sees of the task: moving it out of view changes the image.
    env.move_apple([0.0, 3.0, 0.5])
    away = env.render_camera("cam_high").astype(int)
    assert np.abs(start - away).sum(axis=2).max() > 60
    changed = np.argwhere(np.abs(start - away).sum(axis=2) > 60)
    left_half = changed[:, 1].mean() < 32
    assert left_half == (location == "left"), "egocentric: a left object appears in the left half"
    env.close()


def test_a_block_resting_on_the_mark_is_a_success_and_ends_the_episode() -> None:
    env = PickAppleEnv(task="PushBlockForward", render_every=0, cameras=())
    env.reset(seed=0, options={"apple_location": "left"})
    _, _, terminated, _, info = env.step(env.joint_positions)
    assert not terminated and not info["is_success"]
    mark_x = env.task_definition.goal.center
    env.move_apple([mark_x, 0.1, env.task_definition.object_rest_z])
    _, reward, terminated, _, info = env.step(env.joint_positions)
    assert terminated and info["is_success"] and reward == 1.0 and info["episode_label"].stage == "done"


@pytest.mark.parametrize(("name", "joint", "force", "success"), [
    ("PressButton", "button_joint", -3.0, True), ("PressButton", "button_joint", -0.5, False),
    ("OpenDrawer", "drawer_joint", -20.0, True), ("CloseDrawer", "drawer_joint", 20.0, True),
    ("OpenDrawer", "drawer_joint", 0.0, False),
])
def test_mechanism_goals_read_their_joint(name: str, joint: str, force: float, success: bool) -> None:
    """A force on the mechanism's joint (N; the button's spring needs 1.8 N at full travel) moves it; the goal
    holds once it has moved far enough."""
    env = PickAppleEnv(task=name, render_every=0, cameras=())
    env.reset(seed=0, options={"apple_location": "left"})
    env.data.qfrc_applied[env.model.joint(joint).dofadr[0]] = force
    infos = [env.step(env.joint_positions)[4] for _ in range(10)]
    assert any(info["is_success"] for info in infos) == success


def test_a_goal_replaces_the_pick_stages_in_the_labeller() -> None:
    facts = {"apple_position": np.zeros(3), "site_position": {"left": np.ones(3), "right": np.ones(3)},
             "hand_contact": {"left": False, "right": False}, "apple_on_plate": False, "apple_on_support": True,
             "lifted": False, "over_plate": False, "off_table": False}
    labeller = Labeller("left")
    assert not labeller.update(StepFacts(**facts, goal_reached=False)).success
    label = labeller.update(StepFacts(**facts, goal_reached=True))
    assert label.success and label.stage == "done" and label.success_step == 1 and labeller.terminal


def test_a_location_the_task_does_not_start_from_is_refused() -> None:
    env = PickAppleEnv(task="OpenDrawer", render_every=0, cameras=())
    with pytest.raises(ValueError, match="OpenDrawer starts only at left, right"):
        env.reset(seed=0, options={"apple_location": "center"})


# --- experts ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", AUXILIARY)
def test_every_expert_succeeds_once_from_pose01(name: str) -> None:
    task = get_task(name)
    env = PickAppleEnv(task=name, render_every=0, cameras=(), apple_jitter=0.015)
    expert = task_expert(task, 8)
    label = run_episode(env, expert, POSES["pose01"], task.locations[-1], seed=5)
    assert label.success and label.hand == expert.chosen_hand, label


@pytest.mark.slow
@pytest.mark.parametrize("name", AUXILIARY)
def test_every_expert_succeeds_in_95_percent_of_48_episodes_from_pose01_to_08(name: str) -> None:
    task = get_task(name)
    env = PickAppleEnv(task=name, render_every=0, cameras=(), apple_jitter=0.015)
    expert = task_expert(task, 8)
    reps = 3 if len(task.locations) == 2 else 2
    outcomes = [
        run_episode(env, expert, pose, location, seed=9000 + k).success
        for pose in POSES.values() for location in task.locations for k in range(reps)
    ]
    assert len(outcomes) >= 40 and np.mean(outcomes) >= 0.95, f"{np.mean(outcomes):.3f} of {len(outcomes)}"


# --- datasets and the groups --------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "cameras"), [("PickCubeTray", "high"), ("LiftCupAndHold", "high,wrist")])
def test_collect_task_writes_a_lerobot_dataset_with_the_task_instruction(tmp_path: Path, name: str, cameras: str) -> None:
    from test_writer import check_dataset

    out = tmp_path / name
    config = CollectConfig(poses={"pose01": POSES["pose01"]}, locations=("left", "right"), episodes=1, out=out,
                           cameras=cameras, image_size=(64, 64), workers=1, task=name)
    summary = collect_dataset(config)
    assert summary.added == 2
    instruction = TASKS[name].instruction
    assert [json.loads(x) for x in (out / "meta/tasks.jsonl").read_text().splitlines()] == [
        {"task_index": 0, "task": instruction}
    ]
    info = json.loads((out / "meta/info.json").read_text())
    rows = [json.loads(x) for x in (out / "meta/episodes.jsonl").read_text().splitlines()]
    assert info["codebase_version"] == "v2.1" and info["total_episodes"] == 2
    assert info["total_frames"] == sum(r["length"] for r in rows)
    check_dataset(out, [r["length"] for r in rows], ("cam_high",) if cameras == "high" else CAMERAS)
    assert all(row["tasks"] == [instruction] and row["success"] is True for row in rows)
    dataset = open_dataset(out)
    assert dataset.tasks == {0: instruction}
    assert dataset.read_frames()["observation.state"].shape == (info["total_frames"], 28)
    # Resuming with another task is refused (the dataset records its instruction).
    with pytest.raises(ValueError, match="tasks"):
        collect_dataset(CollectConfig(poses={"pose01": POSES["pose01"]}, locations=("left",), episodes=1, out=out,
                                      cameras=cameras, image_size=(64, 64), workers=1, task="PickOrangeBowl"))


def test_collect_task_flag_errors_name_the_task(tmp_path: Path) -> None:
    from test_collect import write_poses

    poses = write_poses(tmp_path / "poses.json", {"pose01": POSES["pose01"]})
    base = ["collect", "--poses", str(poses), "--episodes", "1", "--out", str(tmp_path / "d"), "--workers", "1"]
    unknown = RUNNER.invoke(app, [*base, "--locations", "left", "--task", "Nope"])
    assert unknown.exit_code == 1 and "unknown task 'Nope'" in unknown.stderr
    outside = RUNNER.invoke(app, [*base, "--locations", "center", "--task", "SlideBlockToMiddle"])
    assert outside.exit_code == 1 and "starts only at left, right" in outside.stderr


def test_groups_are_built_from_one_dataset_per_task_with_the_papers_camera_formats(tmp_path: Path) -> None:
    datasets = group_datasets(tmp_path)
    members = group_members(datasets)
    assert tuple(members) == GROUP_NAMES
    assert members["P_sim"] == [f"{tmp_path / 'P_sim'}:W"] and members["P_real"] == [f"{tmp_path / 'P_real'}:H"]
    assert datasets["P_sim"].config.cameras == "high,wrist" and datasets["P_real"].config.cameras == "high"
    assert len(members["7-task"]) == 7 and all(a.endswith(":H") for a in members["7-task"])
    assert len(members["13-common"]) == 13 and all(a.endswith(":H") for a in members["13-common"])
    wrist = [a for a in members["13-all"] if a.endswith(":W")]
    assert len(wrist) == 6 and all(TASKS[Path(a.rpartition(":")[0]).name].kind == "nonpick" for a in wrist)
    for name in AUXILIARY:
        config = datasets[name].config
        assert config.task == name and config.cameras == ("high,wrist" if TASKS[name].kind == "nonpick" else "high")
    full = planned_episodes()
    assert full["P_sim"] == 304 and all(full[name] >= 40 for name in AUXILIARY)


@pytest.mark.slow
def test_collect_groups_quick_end_to_end(tmp_path: Path) -> None:
    result = RUNNER.invoke(app, ["collect-groups", "--out", str(tmp_path), "--quick", "--workers", "2",
                                 "--image-size", "64", "--json"])
    assert result.exit_code == 0, result.output
    manifest = json.loads(result.stdout)
    from handprior.data.mixture import parse_dataset_args

    for group, row in manifest["groups"].items():
        entries = parse_dataset_args(row["dataset_args"])
        assert all(open_dataset(e.path).episodes for e in entries), group
        assert row["episodes"] == sum(len(open_dataset(e.path).episodes) for e in entries)


def test_sim_check_task_renders_every_camera_and_runs_the_expert(tmp_path: Path) -> None:
    result = RUNNER.invoke(app, ["sim", "check", "--task", "PressButton", "--image-size", "32", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    pngs = {p.name for p in tmp_path.glob("*.png")}
    locations = TASKS["PressButton"].locations
    assert pngs == {f"{x}_{c}{end}.png" for x in locations for c in CAMERAS for end in ("", "_end")}
    assert result.stderr.count("True") == len(locations), result.stderr
    unknown = RUNNER.invoke(app, ["sim", "check", "--task", "Nope", "--out", str(tmp_path)])
    assert unknown.exit_code == 1 and "unknown task 'Nope'" in unknown.stderr


def test_a_reused_dataset_must_hold_the_groups_task_and_cameras(tmp_path: Path) -> None:
    """``collect-groups --reuse P_sim=DIR`` reads DIR as it is; one of another task or without the cameras the
    groups read it with is refused, naming it, before anything is collected."""
    from handprior.designs.groups import check_reused

    def collect(name: str, cameras: str, task: str = TARGET_TASK) -> Path:
        config = CollectConfig(poses={"pose01": POSES["pose01"]}, locations=("left",), episodes=1,
                               out=tmp_path / name, cameras=cameras, image_size=(32, 32), workers=1, task=task)
        collect_dataset(config)
        return config.out

    wrist, high, orange = collect("wrist", "high,wrist"), collect("high", "high"), collect("orange", "high",
                                                                                             "PickOrangeBowl")
    configs = {name: d.config for name, d in group_datasets(tmp_path / "groups").items()}
    length = open_dataset(wrist).episodes[0]["length"]
    assert check_reused("P_sim", replace(configs["P_sim"], out=wrist)) == (1, length)
    assert check_reused("P_real", replace(configs["P_real"], out=wrist))[0] == 1, "extra cameras are fine"
    with pytest.raises(ValueError, match=r"--reuse P_sim=.*high: no cam_left_wrist, cam_right_wrist video"):
        check_reused("P_sim", replace(configs["P_sim"], out=high))
    with pytest.raises(ValueError, match=r"its tasks are .*orange.*P_real holds PickApple"):
        check_reused("P_real", replace(configs["P_real"], out=orange))
    base = ["collect-groups", "--out", str(tmp_path / "groups"), "--quick", "--workers", "1"]
    for reuse, message in ((f"P_sim={high}", "no cam_left_wrist"), ("P_sim", "expected NAME=DIR"),
                           (f"Nope={wrist}", "Nope: not a dataset of the groups"),
                           (f"P_sim={tmp_path / 'missing'}", str(tmp_path / "missing"))):
        result = RUNNER.invoke(app, [*base, "--reuse", reuse])
        assert result.exit_code == 1 and message in result.stderr, (reuse, result.output)
    assert not (tmp_path / "groups").exists() or not any((tmp_path / "groups").iterdir()), "nothing collected"


def test_collect_groups_with_every_dataset_reused_collects_nothing_and_points_the_groups_at_them(tmp_path: Path):
    from handprior.designs.groups import build_groups

    datasets = group_datasets(tmp_path / "groups", quick=True)
    reuse = {}
    for name, d in datasets.items():
        first = next(iter(d.config.poses))
        config = replace(d.config, poses={first: d.config.poses[first]}, locations=d.config.locations[:1], episodes=1,
                         out=tmp_path / "own" / name, image_size=(32, 32), workers=1)
        collect_dataset(config)
        reuse[name] = config.out
    manifest = build_groups(tmp_path / "groups", quick=True, reuse=reuse)
    assert all(row["reused"] and row["episodes"] == 1 and row["path"] == str(reuse[name])
               for name, row in manifest["datasets"].items())
    assert manifest["groups"]["P_sim"]["dataset_args"] == [f"{reuse['P_sim']}:W"]
    assert manifest["groups"]["13-all"]["episodes"] == 13
    assert sorted(p.name for p in (tmp_path / "groups").iterdir()) == ["groups.json"], "nothing collected"

