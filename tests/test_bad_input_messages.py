"""One error path (issue 32's tracebacks and messages; issue 30's exception root): an expected failure is one line
printed literally, exit 1 (usage 2); Ctrl-C is one line whenever it comes; anything else is a bug with its
traceback."""

from __future__ import annotations

import ast
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from bad_input_helpers import handprior, one_line_failure, tiny_dataset, tiny_run_dir
from handprior.cli import INTERRUPTED
from handprior.errors import HandpriorError

SRC = Path(__file__).resolve().parents[1] / "src" / "handprior"


def test_every_exception_class_of_the_project_is_rooted_at_handprior_error():
    """By the source: each public class deriving from an exception derives (through project classes) from
    HandpriorError; private ones (``_QueryTimeout``, ``_EpisodeFault``) are internal signals, never shown."""
    bases: dict[str, list[str]] = {}
    for path in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                bases[node.name] = [b.id if isinstance(b, ast.Name) else getattr(b, "attr", "") for b in node.bases]

    def is_exception(name: str, seen=()) -> bool:
        return name.endswith(("Error", "Exception")) or any(
            b in bases and b not in seen and is_exception(b, (*seen, b)) for b in bases.get(name, []))

    def rooted(name: str) -> bool:
        return name == "HandpriorError" or any(rooted(b) for b in bases.get(name, []) if b in bases)

    errors = [n for n in bases if is_exception(n) and not n.startswith("_") and n != "HandpriorError"]
    assert len(errors) >= 19
    assert [n for n in errors if not rooted(n)] == []


def test_a_bug_keeps_its_traceback_and_an_expected_failure_is_one_line(monkeypatch):
    import handprior.cli.plan as plan_cli

    def bug(*args, **kwargs):
        raise ValueError("a bug, not the user's input")

    monkeypatch.setattr(plan_cli, "plan_h", bug)
    with pytest.raises(ValueError, match="a bug"):
        handprior("plan", "--h-difference", "0.1")

    def expected(*args, **kwargs):
        raise HandpriorError("the user can fix [this]")

    monkeypatch.setattr(plan_cli, "plan_h", expected)
    one_line_failure(handprior("plan", "--h-difference", "0.1"), "error: the user can fix [this]")


def test_user_strings_print_literally_not_as_markup(tmp_path):
    one_line_failure(handprior("poses", "check", tmp_path / "run[v2]" / "poses.json"), "run[v2]/poses.json")
    one_line_failure(handprior("metrics", tmp_path / "[bold]x[/]"), "[bold]x[/]")


def test_a_usage_error_is_one_line_with_exit_2():
    one_line_failure(handprior("plan", "--h-difference", "x"), "--h-difference", "handprior plan --help", code=2)
    one_line_failure(handprior("nosuch"), "nosuch", code=2)


def test_ctrl_c_in_a_command_is_one_line(monkeypatch):
    import handprior.cli.plan as plan_cli

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(plan_cli, "plan_h", interrupted)
    ran = handprior("plan", "--h-difference", "0.1")
    assert ran.code == 130 and ran.lines == [INTERRUPTED], ran.stderr


@contextmanager
def _ctrl_c_as_at_a_terminal():
    """Children started inside get Ctrl-C's default action, as under a terminal. A shell without job control
    starts a background command (``pytest … &``, a CI step) with SIGINT ignored, and an ignored signal stays
    ignored through exec, so a child would never see the Ctrl-C these tests send (it slept on, silent, exit 0).
    A handler installed here is reset to the default by exec."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def test_ctrl_c_while_the_command_line_starts_is_one_line():
    """SIGINT after ``handprior.cli`` is imported but before any command runs (the first 0.7 s of a real start)."""
    code = "import handprior.cli, os, signal, time; os.kill(os.getpid(), signal.SIGINT); time.sleep(30)"
    with _ctrl_c_as_at_a_terminal():
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                              env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert done.stderr.strip() == INTERRUPTED, done.stderr
    assert done.returncode in (130, -signal.SIGINT)


def _until_stopped(ready, stop) -> None:
    ready.set()
    stop.wait(30)


def test_a_pool_worker_ignores_ctrl_c_so_only_the_parent_speaks():
    from handprior.evaluation.backends import _serve_deaf_to_ctrl_c

    spawn = multiprocessing.get_context("spawn")
    ready, stop = spawn.Event(), spawn.Event()
    worker = spawn.Process(target=_serve_deaf_to_ctrl_c, args=(_until_stopped, ready, stop))
    with _ctrl_c_as_at_a_terminal():
        worker.start()
    try:
        assert ready.wait(60)
        os.kill(worker.pid, signal.SIGINT)
        time.sleep(0.5)
        assert worker.is_alive(), "Ctrl-C did not reach the worker's Python code"
    finally:
        stop.set()
        worker.join(30)
    assert worker.exitcode == 0


@pytest.mark.parametrize("command, out_kind", [
    (["sensitivity", "--policy", "scripted", "--pose", "teleop_default"], "dir"),
    (["poses", "risk", "--run", "RUN", "--dataset", "DATASET"], "dir"),
    (["poses", "render", "POSES"], "dir"),
    (["poses", "pca", "POSES"], "dir"),
    (["sweep", "--policy", "scripted", "--joints", "R3,R5", "--base", "teleop_default"], "file"),
    (["eval", "--policy", "scripted", "--poses", "POSES"], "file"),
    (["collect", "--poses", "POSES", "--locations", "left", "--episodes", "1"], "file"),
    (["collect-groups"], "file"),
    (["train", "--dataset", "DATASET"], "file"),
    (["sim", "check"], "file"),
])
def test_an_output_of_the_wrong_kind_is_one_line_before_any_work(command, out_kind, tmp_path):
    inputs = {"RUN": tiny_run_dir(tmp_path / "run"), "DATASET": tiny_dataset(tmp_path / "dataset"),
              "POSES": tmp_path / "poses.json"}
    assert handprior("poses", "build", "--out", inputs["POSES"]).code == 0
    out = tmp_path / "existing"
    out.mkdir() if out_kind == "dir" else out.write_text("mine")
    one_line_failure(handprior(*[str(inputs.get(a, a)) for a in command], "--out", out), str(out))
    assert out.is_dir() if out_kind == "dir" else out.read_text() == "mine"


def test_dataset_convert_names_a_broken_info_json(tmp_path):
    for content, needle in (("{\n", "not valid JSON"), ("[1, 2]", "JSON object"),
                            ('{"codebase_version": "v2.1"}', "'features'")):
        src = tiny_dataset(tmp_path / f"src{len(needle)}")
        (src / "meta" / "info.json").write_text(content)
        one_line_failure(handprior("dataset", "convert", src, tmp_path / "dst", "--to", "v3.0"), "info.json", needle)
    src = tiny_dataset(tmp_path / "ok")
    one_line_failure(handprior("dataset", "convert", src, tmp_path / "existing_file", "--to", "v3.0")
                     if (tmp_path / "existing_file").write_text("x") else None, "existing_file")


def test_poses_risk_names_a_policy_the_runs_do_not_have(tmp_path):
    run, dataset = tiny_run_dir(tmp_path / "run"), tiny_dataset(tmp_path / "dataset")
    ran = handprior("poses", "risk", "--run", run, "--dataset", dataset, "--policy", "nobody", "--out",
                    tmp_path / "risk.json")
    one_line_failure(ran, "--policy nobody", "A2")


def test_poses_render_size_is_bounded(tmp_path):
    poses = tmp_path / "poses.json"
    assert handprior("poses", "build", "--out", poses).code == 0
    one_line_failure(handprior("poses", "render", poses, "--size", "100000", "--out", tmp_path / "x.png"), "--size",
                     code=2)


def test_a_groups_manifest_of_another_schema_is_named(tmp_path):
    groups = tmp_path / "groups"
    groups.mkdir()
    (groups / "groups.json").write_text(json.dumps({"schema": "other/1", "groups": {}}))
    one_line_failure(handprior("train", "--config", "B2", "--groups", groups, "--out", tmp_path / "ck"),
                     "groups.json", "schema")
