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
    "eval_episodes": 1, "probe_episodes": 1, "augment_eval_episodes": 1, "image_size": 32,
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
    picks = choose_probes(metrics, poses, labels)
    assert picks["biased_pose"] == "c"  # the right hand takes 9/10 left targets there; at a, 0/10
    assert picks["bias_measure"] == "right_hand_left_target"
    assert picks["source_pose"] == "b"  # d is nearer but its 6/10 is more than half of 9/10; b's 1/10 is not
    assert picks["weakest_pose"] == "c"  # lowest success of the H policy; the tie goes to the larger |H_prior|
    nearest = choose_probes(metrics, poses, _labels({"a": 8, "b": 8, "c": 9, "d": 8}))
    assert nearest["source_pose"] == "d"  # no pose at half the rate: the nearest


@pytest.mark.slow  # every step of the study (five trainings, the paper's swaps, sweeps): ~8 min on 2 cores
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
    assert sum(line.startswith("handprior train") for line in commands) == 5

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


def test_a_failed_step_side_by_side_lets_the_running_one_finish_and_starts_no_other(tmp_path):
    from handprior.demo import QUICK, Demo, DemoStepFailed

    demo = Demo(tmp_path, QUICK, quick=True, workers=2, log=lambda line: None)
    steps = [("bad", ["runs", "check", tmp_path / "no-such-run"]), ("slow", ["eval", "--help"]),
             ("later", ["runs", "--help"])]
    with pytest.raises(DemoStepFailed, match=r"step 'bad' failed \(exit [1-9]\).*no-such-run") as failure:
        demo._steps_side_by_side(steps, lanes=2)
    assert str(tmp_path / "logs" / "bad.log") in str(failure.value)
    assert (tmp_path / ".steps" / "slow.done").exists(), "the step running beside it finished"
    assert not (tmp_path / ".steps" / "bad.done").exists() and not (tmp_path / "logs" / "later.log").exists()


@pytest.mark.parametrize("workers, threads", [(2, ["1", "1", "1"]), (1, [None, None, None])])
def test_trainings_side_by_side_split_the_workers_and_keep_the_split_on_resume(tmp_path, monkeypatch, workers, threads):
    from handprior.demo import QUICK, Demo

    seen = {}
    monkeypatch.setattr(Demo, "_steps_side_by_side", lambda self, steps, lanes: seen.update(steps=steps, lanes=lanes))
    demo = Demo(tmp_path, QUICK, quick=True, workers=workers, log=lambda line: None)
    (tmp_path / ".steps").mkdir()
    (tmp_path / ".steps" / "train_x.done").touch()  # finished: the others keep the lanes of the whole list
    demo._train_side_by_side([demo._train_step(n, [f"d:{n}"]) for n in ("x", "y", "z")])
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
    for node in ast.walk(ast.parse(Path(demo.__file__).read_text())):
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

