"""Bad pose files and bad names: every `poses` command exits 1 naming the pose and the field or joint, no traceback."""

import json
import subprocess
import sys

import pytest

from handprior.poses.defaults import shipped_default_set
from handprior.poses.posefile import save_pose_set

from cli_helpers import run_poses as run


@pytest.fixture()
def good(tmp_path):
    return save_pose_set(shipped_default_set(), tmp_path / "poses.json")


def broken(tmp_path, good, edit) -> str:
    doc = json.loads(good.read_text())
    edit(doc["poses"])
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(doc))  # json writes NaN as the bare token NaN, as other tools do
    return path


def shorten(poses):
    poses[3]["values"] = poses[3]["values"][:27]


def nan(poses):
    poses[5]["values"][10] = float("nan")


def past_limit(poses):
    poses[12]["values"][10] = 3.0  # right_elbow_joint's upper limit is 2.0944


BROKEN = {
    "27 values": (shorten, ["pose04", "'values' has 27 values, expected 28"]),
    "NaN": (nan, ["pose06", "'values'[10] (right_elbow_joint) is nan"]),
    "past a limit": (past_limit, ["teleop_default", "right_elbow_joint (R3) = 3.0000 rad is outside"]),
}


def commands(path):
    return {
        "check": ["check", path],
        "swap": ["swap", "--base", "pose01", "--source", "pose02", "--poses", path, "--out", f"{path}.swaps.json"],
        "augment": ["augment", "--around", "pose01", "--poses", path, "--out", f"{path}.aug.json"],
        "mirror": ["mirror", "pose01", "--poses", path, "--out", f"{path}.mirrored.json"],
        "pca": ["pca", path, "--out", f"{path}.png"],
    }


@pytest.mark.parametrize("case", BROKEN)
@pytest.mark.parametrize("command", ["check", "swap", "augment", "mirror", "pca"])
def test_a_broken_pose_file_exits_1_naming_pose_and_field_or_joint(tmp_path, good, monkeypatch, case, command):
    edit, needles = BROKEN[case]
    path = broken(tmp_path, good, edit)
    result = run(monkeypatch, *commands(path)[command])
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    message = result.stderr
    for needle in needles:
        assert needle in message, message
    assert isinstance(result.exception, SystemExit)


def test_unknown_joint_names_exit_1_naming_the_joint(good, monkeypatch, tmp_path):
    result = run(monkeypatch, "swap", "--base", "teleop_default", "--source", "right_sim", "--joints",
                 "R3,right_elbow_joints", "--poses", good, "--out", tmp_path / "s.json")
    assert result.exit_code == 1
    assert "--joints: unknown joint 'right_elbow_joints'" in result.stderr


@pytest.mark.parametrize("args", [
    ["swap", "--base", "teleop", "--source", "right_sim"],
    ["swap", "--base", "teleop_default", "--source", "right"],
    ["augment", "--around", "right_rea"],
    ["mirror", "pose9"],
])
def test_unknown_pose_names_exit_1_naming_the_pose(good, monkeypatch, tmp_path, args):
    result = run(monkeypatch, *args, "--poses", good, "--out", tmp_path / "o.json")
    assert result.exit_code == 1
    name = next(a for a in args[1:] if not a.startswith("--") and a not in ("teleop_default", "right_sim"))
    assert f"unknown pose {name!r}" in result.stderr and str(good) in result.stderr


def test_a_component_that_does_not_exist_exits_1(good, monkeypatch, tmp_path):
    result = run(monkeypatch, "augment", "--around", "right_real", "--pc", "40", "--poses", good,
                 "--out", tmp_path / "o.json")
    assert result.exit_code == 1 and "component 40 does not exist" in result.stderr


def test_no_traceback_reaches_the_terminal(tmp_path, good):
    path = broken(tmp_path, good, nan)
    done = subprocess.run([sys.executable, "-m", "handprior", "poses", "check", str(path)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert "Traceback" not in done.stderr and "pose06" in done.stderr
