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
from handprior.demo import POLICY_DIVERSIFIED_H, POLICY_DIVERSIFIED_W, choose_probes

TINY = {
    "coupled_episodes": 1, "diversified_episodes": 1, "real_episodes": 1, "augment_episodes": 1, "train_steps": 20,
    "eval_episodes": 1, "probe_episodes": 1, "augment_eval_episodes": 1, "image_size": 32,
}


def _cell(policy, pose, h_prior, success):
    return {"policy": policy, "pose": pose, "condition": "none", "h_prior": h_prior, "success_rate": success}


def test_probes_follow_the_measurements():
    poses = {"a": np.zeros(28), "b": np.full(28, 0.1), "c": np.full(28, 0.5), "d": np.full(28, 0.05)}
    metrics = {"cells": [
        _cell(POLICY_DIVERSIFIED_W, "a", 0.6, 0.5), _cell(POLICY_DIVERSIFIED_W, "b", -0.2, 0.9),
        _cell(POLICY_DIVERSIFIED_W, "c", -0.1, 0.9), _cell(POLICY_DIVERSIFIED_W, "d", 0.5, 0.9),
        _cell(POLICY_DIVERSIFIED_H, "a", 0.1, 1.0), _cell(POLICY_DIVERSIFIED_H, "b", 0.0, 0.2),
        _cell(POLICY_DIVERSIFIED_H, "c", 0.3, 0.2), _cell(POLICY_DIVERSIFIED_H, "d", 0.0, 0.8),
    ]}
    picks = choose_probes(metrics, poses)
    assert picks["biased_pose"] == "a"  # largest |H_prior| of the W policy
    assert picks["source_pose"] == "b"  # nearest among opposite-signed or at most half as biased (d is too biased)
    assert picks["weakest_pose"] == "c"  # lowest success of the H policy; the tie goes to the larger |H_prior|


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
