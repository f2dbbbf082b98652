"""``handprior demo`` end to end at tiny sizes: every step runs, decisions come from the measurements, the report
opens in a browser; and the probe choices on constructed metrics."""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from browser import CHROMIUM, chromium
from cli_helpers import all_commands
from handprior.demo import POLICY_DIVERSIFIED_H, POLICY_DIVERSIFIED_W, choose_probes
from handprior.metrics.cells import EpisodeLabels

TINY = {
    "coupled_episodes": 1, "diversified_episodes": 1, "real_episodes": 1, "augment_episodes": 1, "train_steps": 20,
    "eval_episodes": 1, "probe_episodes": 1, "augment_eval_episodes": 1, "image_size": 32, "seeds": 1,
    "controls": {"teleop_episodes": 1, "train_steps": 20, "episodes": 1, "shares": [0, 1], "scripted": True},
}


def _cell(policy, pose, h_prior, success):
    return {"policy": policy, "pose": pose, "condition": "none", "h_prior": h_prior, "success_rate": success}


def _labels(right_on_left: dict[str, int], n: int = 10) -> EpisodeLabels:
    """The W policy's main episodes: per pose, ``n`` left-target episodes of which the first
    ``right_on_left[pose]`` take the right hand, and ``n`` right-target episodes with the right hand."""
    rows = [(pose, place, k, "right" if place == "right" or k < wrong else "left")
            for pose, wrong in right_on_left.items() for place in ("left", "right") for k in range(n)]
    pose, place, k, hand = (np.array(column) for column in zip(*rows))
    ones = np.ones(len(rows))
    return EpisodeLabels(policy=np.full(len(rows), POLICY_DIVERSIFIED_W), pose=pose, condition=np.full(len(rows), "none"),
                         apple_location=place, episode_index=k, full_observation=ones.astype(bool),
                         ok=ones.astype(bool), success=ones, hand=hand, wrong_hand=(hand != place).astype(float),
                         bimanual_indecision=0 * ones)


def test_probes_follow_the_behaviour_not_h_prior():
    poses = {"a": np.zeros(28), "b": np.full(28, 0.1), "c": np.full(28, 0.5), "d": np.full(28, 0.45)}
    metrics = {"cells": [  # pose a has the largest |H_prior|: the old rule's pick
        _cell(POLICY_DIVERSIFIED_W, "a", 0.6, 0.5), _cell(POLICY_DIVERSIFIED_W, "b", -0.2, 0.9),
        _cell(POLICY_DIVERSIFIED_W, "c", 0.1, 0.9), _cell(POLICY_DIVERSIFIED_W, "d", 0.05, 0.9),
        _cell(POLICY_DIVERSIFIED_H, "a", 0.1, 1.0), _cell(POLICY_DIVERSIFIED_H, "b", 0.0, 0.2),
        _cell(POLICY_DIVERSIFIED_H, "c", 0.3, 0.2), _cell(POLICY_DIVERSIFIED_H, "d", 0.0, 0.8),
    ]}
    labels = _labels({"a": 0, "b": 1, "c": 9, "d": 6})
    picks = choose_probes(metrics, poses, labels, POLICY_DIVERSIFIED_W, POLICY_DIVERSIFIED_H)
    assert picks["biased_pose"] == "c"  # the right hand takes 9/10 left targets there; at a, 0/10
    assert picks["bias_measure"] == "right_hand_left_target"
    assert picks["source_pose"] == "b"  # d is nearer but its 6/10 is more than half of 9/10; b's 1/10 is not
    assert picks["weakest_pose"] == "c"  # lowest success of the H policy; the tie goes to the larger |H_prior|
    assert picks["sham_pose"] == "a"  # the farthest from c in the arm joints
    nearest = choose_probes(metrics, poses, _labels({"a": 8, "b": 8, "c": 9, "d": 8}), POLICY_DIVERSIFIED_W,
                            POLICY_DIVERSIFIED_H)
    assert nearest["source_pose"] == "d"  # no pose at half the rate: the nearest


@pytest.mark.slow  # every step of the study (seven trainings, the paper's swaps, sweeps): ~9 min on 2 cores
def test_tiny_demo_runs_every_step_and_writes_a_report_that_opens(tmp_path):
    sizes = tmp_path / "sizes.json"
    sizes.write_text(json.dumps(TINY))
    out = tmp_path / "demo"
    command = [sys.executable, "-m", "handprior", "demo", "--sizes", str(sizes), "--workers", "2", "--out", str(out)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=1500)
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    for section in ("success", "hand_prior", "interventions", "wrist_masks", "pca", "diversification", "augmentation"):
        assert report["sections"][section]["available"], section
    picks = json.loads((out / "picks.json").read_text())
    assert picks["biased_pose"] in json.dumps(report["sections"]["interventions"])
    commands = (out / "commands.sh").read_text().splitlines()
    sham = not (out / ".steps" / "sham.skipped").exists()
    # One seed per recipe, diversified_H's second for the augmentation's comparison, augmented_H and the sham.
    assert sum(line.startswith("handprior train") for line in commands) == 6 + sham

    again = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "[run]" not in again.stderr, "a finished demo resumes to nothing"

    if CHROMIUM.exists():
        dom = chromium(tmp_path, "--virtual-time-budget=10000", "--dump-dom", (out / "report.html").resolve().as_uri())
        assert dom.returncode == 0 and 'data-decoded="no"' not in dom.stdout
        assert dom.stdout.count('data-decoded="yes"') == (out / "report.html").read_text().count("<img")
    else:
        pytest.skip("/usr/bin/chromium is missing: the browser check did not run")


def test_augmentation_shrinks_delta_once_when_the_expert_cannot_demonstrate(tmp_path):
    from handprior.demo import QUICK, Demo, DemoStepFailed

    ran = []

    class Scripted(Demo):  # steps recorded, not run: what is tested is the decision between them
        def _step(self, name, args):
            marker = self.out / ".steps" / f"{name}.done"
            if marker.exists():
                return
            ran.append((name, [str(a) for a in args]))
            if name.startswith("augment_poses"):
                out = Path(args[args.index("--out") + 1])
                delta = float(args[args.index("--delta") + 1]) if "--delta" in args else 0.26
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_text(json.dumps({"poses": [{"provenance": {"delta": delta}}]}))
            if name == "collect_augment":
                raise DemoStepFailed("pose 'w_pc1_plus', apple right: all 6 attempts failed at stage reach")
            marker.parent.mkdir(parents=True, exist_ok=True)
            marker.touch()

    demo = Scripted(tmp_path, QUICK, quick=True, workers=1, log=lambda line: None)
    data = demo._collect_augmentation("w")
    assert data == tmp_path / "data" / "augment_0.5delta"
    assert demo.augment_poses == tmp_path / "poses" / "augment_0.5delta.json"
    second = dict(ran)["augment_poses_0.5delta"]
    assert float(second[second.index("--delta") + 1]) == pytest.approx(0.13)
    assert (tmp_path / ".steps" / "collect_augment.failed").exists()
    ran.clear()  # a resume decides nothing again
    assert Scripted(tmp_path, QUICK, quick=True, workers=1, log=lambda line: None)._collect_augmentation("w") == data
    assert ran == []


def test_steps_side_by_side_run_together_record_their_output_and_resume(tmp_path):
    from handprior.demo import QUICK, Demo

    lines = []
    demo = Demo(tmp_path, QUICK, quick=True, workers=2, log=lines.append)
    demo._steps_side_by_side([("a", ["runs", "--help"]), ("b", ["eval", "--help"])], lanes=2)
    assert (tmp_path / ".steps" / "a.done").exists() and (tmp_path / ".steps" / "b.done").exists()
    assert "Usage" in (tmp_path / "logs" / "a.log").read_text() and "--policy" in (tmp_path / "logs" / "b.log").read_text()
    assert (tmp_path / "commands.sh").read_text().splitlines() == ["handprior runs --help", "handprior eval --help"]
    assert sum(line.startswith("[run]  ") for line in lines) == 2 and sum("[done] a in" in line for line in lines) == 1
    lines.clear()
    demo._steps_side_by_side([("a", ["runs", "--help"]), ("b", ["eval", "--help"])], lanes=2)
    assert lines == ["[done] a", "[done] b"], "a finished step is not run again"


class _ScriptedProcess:
    """A step's process whose ``poll()`` follows a script per step name (the step's log file names it), so the
    side-by-side scheduler's rules are tested without hoping one real command outlasts another: under load
    ``eval --help`` could end before ``runs check`` failed, free its lane and start the next step."""

    scripts = {"bad": [1], "slow": [None, None, 0], "later": [0]}
    started: list[str] = []

    def __init__(self, command, stdout, stderr):
        self.name = Path(stdout.name).stem
        self.started.append(self.name)
        self.script = list(self.scripts[self.name])
        if self.name == "bad":
            stdout.write(b"no such run\n")

    def poll(self):
        return self.script.pop(0) if len(self.script) > 1 else self.script[0]


def test_a_failed_step_side_by_side_lets_the_running_one_finish_and_starts_no_other(tmp_path, monkeypatch):
    import handprior.demo_steps as demo_steps
    from handprior.demo import QUICK, Demo, DemoStepFailed

    monkeypatch.setattr(demo_steps.subprocess, "Popen", _ScriptedProcess)
    monkeypatch.setattr(demo_steps, "SIDE_BY_SIDE_POLL_S", 0.0)
    _ScriptedProcess.started = []
    demo = Demo(tmp_path, QUICK, quick=True, workers=2, log=lambda line: None)
    steps = [("bad", ["runs", "check", tmp_path / "no-such-run"]), ("slow", ["eval", "--help"]),
             ("later", ["runs", "--help"])]
    with pytest.raises(DemoStepFailed, match=r"step 'bad' failed \(exit 1\).*no-such-run") as failure:
        demo._steps_side_by_side(steps, lanes=2)
    assert str(tmp_path / "logs" / "bad.log") in str(failure.value) and "no such run" in str(failure.value)
    assert _ScriptedProcess.started == ["bad", "slow"], "no step starts after one failed"
    assert (tmp_path / ".steps" / "slow.done").exists(), "the step running beside it finished"
    assert not (tmp_path / ".steps" / "bad.done").exists() and not (tmp_path / "logs" / "later.log").exists()


@pytest.mark.parametrize("workers, threads", [(2, ["1", "1", "1"]), (1, [None, None, None])])
def test_trainings_side_by_side_split_the_workers_and_keep_the_split_on_resume(tmp_path, monkeypatch, workers, threads):
    from handprior.demo import QUICK, Demo, Recipe

    seen = {}
    monkeypatch.setattr(Demo, "_steps_side_by_side", lambda self, steps, lanes: seen.update(steps=steps, lanes=lanes))
    demo = Demo(tmp_path, QUICK, quick=True, workers=workers, log=lambda line: None)
    (tmp_path / ".steps").mkdir()
    (tmp_path / ".steps" / "train_x.done").touch()  # finished: the others keep the lanes of the whole list
    demo._train_side_by_side([t for n in ("x", "y", "z") for t in demo._recipe_trainings(Recipe(n, (0,)), [])])
    assert seen["lanes"] == workers
    given = [[str(a) for a in args] for _, args in seen["steps"]]
    assert [a[a.index("--threads") + 1] if "--threads" in a else None for a in given] == threads


def test_every_flag_the_demo_spells_is_an_option_of_its_command():
    """The demo drives the CLI through argument lists: each list in its source that starts with a command is
    checked against that command's options (a renamed flag fails here, not hours into a demo), and a flag in a
    list without its command (appended to one built elsewhere) must be an option of some command."""
    import ast

    from handprior import demo
    from handprior.demo_steps import check_args, command_options

    every_option = set()
    for path, _ in all_commands():
        every_option |= command_options(path)[1]
    commands = {path[0] for path, _ in all_commands()}
    checked, loose = 0, []
    sources = [path.read_text() for path in sorted(Path(demo.__file__).parent.glob("*.py"))]
    for node in (node for source in sources for node in ast.walk(ast.parse(source))):
        if not isinstance(node, ast.List):
            continue
        words = [e.value if isinstance(e, ast.Constant) and isinstance(e.value, str) else "<value>" for e in node.elts]
        if words and words[0] in commands:
            check_args(words)
            checked += 1
        else:
            loose += [w for w in words if w.startswith("--") and w not in every_option]
    assert checked >= 15 and not loose, loose
    with pytest.raises(ValueError, match="--episodez"):
        check_args(["eval", "--policy", "scripted", "--episodez", "3"])



def _recorded_demo(tmp_path, monkeypatch, sizes, configs=()):
    """A demo whose steps are recorded (name → arguments as strings), not run."""
    from handprior.demo import Demo

    steps = {}
    monkeypatch.setattr(Demo, "_step", lambda self, name, args: steps.setdefault(name, [str(a) for a in args]))
    return Demo(tmp_path, sizes, quick=False, workers=1, log=lambda _: None, configs=configs), steps


def _values(args, flag):
    return [args[i + 1] for i, a in enumerate(args) if a == flag]


def test_each_recipe_trains_k_single_seed_checkpoints_and_every_one_is_evaluated(tmp_path, monkeypatch):
    from handprior.demo import FULL
    from handprior.demo.pipeline import A_GROUP_DATA

    demo, steps = _recorded_demo(tmp_path, monkeypatch, FULL)
    k = FULL.seeds
    assert k >= 3, "the full demo's recipe findings rest on several checkpoints"
    for recipe in A_GROUP_DATA:
        demo._train_side_by_side(demo._recipe_trainings(demo.recipes[recipe], demo._a_group_data(recipe)))
    seeds = {"coupled_H": k, "coupled_W": k, "diversified_W": k, "diversified_H": k + 1}
    assert len([n for n in steps if n.startswith("train_")]) == sum(seeds.values())
    for recipe, k in seeds.items():
        for s in range(k):
            train = steps[f"train_{recipe}@seed{s}"]
            assert _values(train, "--seed") == [str(s)]
            assert _values(train, "--out") == [str(tmp_path / "policies" / recipe / f"seed{s}")]
    demo._evaluate_main()
    evaluated = _values(steps["eval_main"], "--policy")
    assert len(evaluated) == sum(seeds.values()) + 1 and "expert=scripted" in evaluated
    assert f"diversified_W@seed2=builtin:{tmp_path / 'policies' / 'diversified_W' / 'seed2'}" in evaluated
    assert _values(steps["eval_main"], "--episodes") == [str(FULL.eval_episodes)]


def test_the_probes_run_on_seed_0_and_the_augmentation_is_compared_on_the_other_seeds(tmp_path, monkeypatch):
    from handprior.demo import FULL

    demo, steps = _recorded_demo(tmp_path, monkeypatch, FULL)
    picks = {"biased_pose": "teleop_default", "source_pose": "right_sim", "weakest_pose": "right_real",
             "sham_pose": "left_sim"}
    demo._probe_swap(picks)
    demo._probe_masks(picks)
    assert [p.split("=")[0] for p in _values(steps["eval_swap"], "--policy")] == ["diversified_W@seed0",
                                                                                   "diversified_H@seed0"]
    assert [p.split("=")[0] for p in _values(steps["eval_masks"], "--policy")] == ["diversified_W@seed0"]
    assert demo._augment(picks), "the sham ran"
    for recipe, around in (("augment", "right_real"), ("sham", "left_sim")):
        assert _values(steps[f"{recipe}_poses"], "--around") == [around]
        assert _values(steps[f"collect_{recipe}"], "--episodes") == [str(FULL.augment_episodes)], "as many episodes"
    compared_seeds = range(1, FULL.seeds + 1)
    for s in compared_seeds:
        assert _values(steps[f"train_augmented_H@seed{s}"], "--dataset")[1] == f"{tmp_path / 'data' / 'augment'}:H"
        assert _values(steps[f"train_sham_H@seed{s}"], "--dataset")[1] == f"{tmp_path / 'data' / 'sham'}:H"
    assert "train_augmented_H@seed0" not in steps
    compared = [p.split("=")[0] for p in _values(steps["eval_augment"], "--policy")]
    assert compared == [f"{r}@seed{s}" for r in ("diversified_H", "augmented_H", "sham_H") for s in compared_seeds], (
        "diversified_H@seed0 chose the pose: it is not compared")


def test_seeds_re_allocate_the_evaluation_episodes_across_checkpoints():
    from handprior.demo import FULL, QUICK, study_recipes
    from handprior.demo.design import augmentation_split

    per_cell, per_augment_cell = FULL.eval_episodes * FULL.seeds, FULL.augment_eval_episodes * FULL.seeds
    for k in (1, 2, 3, 5):
        sizes = FULL.with_seeds(k)
        assert sizes.seeds == k and sizes.probe_episodes == FULL.probe_episodes
        assert per_cell <= sizes.eval_episodes * k < per_cell + k, "each recipe keeps its episodes per cell"
        assert per_augment_cell <= sizes.augment_eval_episodes * k < per_augment_cell + k
        recipes = study_recipes(sizes)
        assert len(recipes["diversified_W"].checkpoints) == k and len(recipes["diversified_H"].checkpoints) == k + 1
        selected, compared = augmentation_split(recipes)
        assert selected == ("diversified_H@seed0",) and len(compared) == k and not set(selected) & set(compared)
    assert QUICK.with_seeds(3).eval_episodes == 1, "at least one episode per checkpoint"
    plain = study_recipes(QUICK)
    assert plain["coupled_W"].checkpoints == ("coupled_W",), "a recipe trained once with seed 0 keeps its name"
    assert plain["augmented_H"].checkpoints == ("augmented_H@seed1",)
    for bad in (0, 101):
        with pytest.raises(ValueError, match=f"--seeds {bad}: give 1 to 100"):
            FULL.with_seeds(bad)


def _study(sizes, configs=(), sham=True):
    from handprior.demo import study_recipes
    from handprior.demo.composition import configuration_recipe, reused_configurations
    from handprior.demo.study_file import StudyInputs, study_document

    reused = reused_configurations(sizes, configs)
    recipes = {**study_recipes(sizes), **{c: configuration_recipe(sizes, c) for c in configs if c not in reused}}
    picks = {"biased_pose": "teleop_default", "source_pose": "right_sim", "weakest_pose": "right_real",
             "sham_pose": "left_sim"}
    return study_document(sizes, recipes, StudyInputs(
        out=Path("/demo"), quick=False, picks=picks, swap={"intervention": "t+swap", "control": "t+ctrl"},
        reverse={"intervention": "r+swap", "control": "r+ctrl"}, swap_files=(),
        configurations={c: reused.get(c, c) for c in configs}, sham=sham))


def test_the_study_file_names_recipes_their_seeds_and_checkpoint_level_probes():
    from handprior.demo import FULL

    doc, k = _study(FULL, ("A1", "A2", "B1")), FULL.seeds
    assert doc["seeds"] == {
        **{r: [f"{r}@seed{s}" for s in range(k)] for r in ("coupled_H", "coupled_W", "diversified_W")},
        "diversified_H": [f"diversified_H@seed{s}" for s in range(k + 1)],
        **{r: [f"{r}@seed{s}" for s in range(1, k + 1)] for r in ("augmented_H", "sham_H")},
    }, "B1 is trained once: its name is its checkpoint"
    assert doc["diversification"] == {"before": ["coupled_H", "coupled_W"], "after": ["diversified_H", "diversified_W"]}
    assert doc["wrist"] == {"before": ["diversified_H"], "after": ["diversified_W"]}
    augmentation = doc["augmentation"]
    assert (augmentation["before"], augmentation["after"], augmentation["sham"]) == ("diversified_H", "augmented_H",
                                                                                     "sham_H")
    assert augmentation["selection_policies"] == ["diversified_H@seed0"]
    assert doc["swap"]["policy"] == "diversified_W@seed0"
    assert doc["composition"]["configurations"] == {"A1": "diversified_H", "A2": "diversified_W", "B1": "B1"}
    assert "sham" not in _study(FULL, sham=False)["augmentation"]


def test_the_study_file_with_seeds_loads_as_the_report_reads_it(tmp_path):
    from handprior.demo import FULL
    from handprior.report.study import load_study

    path = tmp_path / "study.json"
    path.write_text(json.dumps(_study(FULL, ("A1", "B1"))))
    study = load_study(path)
    assert study.seeds["diversified_W"] == tuple(f"diversified_W@seed{s}" for s in range(FULL.seeds))
    assert study.augmentation.selection_policies == ("diversified_H@seed0",)
    assert study.swap.policy == "diversified_W@seed0"


def test_a1_and_a2_come_from_the_a_group_when_trained_alike(tmp_path, monkeypatch):
    from dataclasses import replace

    from handprior.demo import FULL, parse_configs

    demo, steps = _recorded_demo(tmp_path, monkeypatch, FULL, parse_configs("a,b"))
    (tmp_path / "groups").mkdir()
    (tmp_path / "groups" / "groups.json").write_text(json.dumps({"schema": "handprior.groups/1", "groups": {
        "P_sim": {"dataset_args": [f"{tmp_path}/groups/P_sim:W"]}}}))
    demo._composition()
    assert not [n for n in steps if "A1" in n or "A2" in n], "A1 and A2 are neither trained nor evaluated again"
    assert [p.split("=")[0] for p in _values(steps["eval_composition_B1-B2-B3"], "--policy")] == ["B1", "B2", "B3"]
    only_a, steps = _recorded_demo(tmp_path / "a", monkeypatch, FULL, parse_configs("a"))
    only_a._composition()
    assert steps == {}, "nothing to train: not even the groups are collected"
    other, steps = _recorded_demo(tmp_path, monkeypatch, replace(FULL, config_train_steps=2000), parse_configs("a"))
    other._composition()
    assert _values(steps["train_config_A1"], "--steps") == ["2000"], "other steps: another recipe, trained"
    assert _study(replace(FULL, config_train_steps=2000), ("A1",))["composition"]["configurations"] == {"A1": "A1"}


def test_demo_seeds_option_re_allocates_the_sizes(tmp_path, monkeypatch):
    from cli_helpers import RUNNER, app
    from handprior.demo import FULL, QUICK
    from handprior.demo.pipeline import Demo

    seen = []
    monkeypatch.setattr(Demo, "run", lambda self: seen.append(self.sizes) or (tmp_path / "report.html"))
    for args, expected in (([], FULL), (["--quick"], QUICK), (["--seeds", "5"], FULL.with_seeds(5))):
        result = RUNNER.invoke(app, ["demo", *args, "--out", str(tmp_path / f"d{len(seen)}")])
        assert result.exit_code == 0, result.output
        assert seen[-1] == expected
    assert seen[-1].seeds == 5 and seen[-1].eval_episodes == -(-FULL.eval_episodes * FULL.seeds // 5)


def test_the_controls_run_in_the_demo_into_their_own_store_and_sizes_files_set_them(tmp_path, monkeypatch):
    from handprior.demo import FULL, QUICK
    from handprior.demo.controls import ControlsSizes

    demo, steps = _recorded_demo(tmp_path, monkeypatch, FULL)
    assert FULL.controls and QUICK.controls, "both sizes run the controls of the causal test"
    demo.controls.run(demo._step, demo._train_side_by_side)
    trainings = [n for n in steps if n.startswith("train_prior_")]
    assert len(trainings) == len(FULL.controls.shares)
    evaluated = [a for name, args in steps.items() if name.startswith("eval_") for a in args]
    assert str(tmp_path / "runs" / "controls") in evaluated and str(demo.study_run) not in evaluated
    tiny = FULL.with_overrides({"controls": {"teleop_episodes": 1, "train_steps": 5, "episodes": 1, "shares": [0, 1]}})
    assert tiny.controls == ControlsSizes(teleop_episodes=1, train_steps=5, episodes=1, shares=(0, 1))
    assert FULL.with_overrides({"controls": None}).controls is None
    with pytest.raises(TypeError):
        FULL.with_overrides({"controls": {"teleop_episodes": 1, "train_steps": 5, "episodes": 1, "steps": 3}})


def test_the_study_files_paths_hold_for_the_default_relative_demo_directory(tmp_path, monkeypatch):
    """``demo`` writes DEMO_DIR/study.json with paths relative to DEMO_DIR, which is where ``load_study`` reads
    them from: with the default ``--out handprior-demo`` (relative) a path spelled from the working directory
    would point at handprior-demo/handprior-demo/…"""
    from PIL import Image

    from handprior.demo import FULL, study_recipes
    from handprior.demo.study_file import StudyInputs, study_document
    from handprior.report.study import load_study

    monkeypatch.chdir(tmp_path)
    out = Path("handprior-demo")
    (out / "poses").mkdir(parents=True)
    for name in ("pca.png", "poses.png", "augment_poses.png"):
        Image.new("RGB", (4, 4)).save(out / name)
    swap_file = out / "poses" / "paper_r3_r5.json"
    swap_file.write_text("{}")
    picks = {"biased_pose": "teleop_default", "source_pose": "right_sim", "weakest_pose": "right_real"}
    doc = study_document(FULL, study_recipes(FULL), StudyInputs(
        out=out, quick=False, picks=picks, swap={"intervention": "t+swap"}, reverse={}, swap_files=(swap_file,),
        configurations={}, sham=False))
    (out / "study.json").write_text(json.dumps(doc))
    study = load_study(out / "study.json")
    assert study.poses_png.resolve() == (tmp_path / out / "poses.png").resolve()
    assert [p.resolve() for p in study.swap_files] == [swap_file.resolve()]
