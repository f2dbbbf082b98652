"""A fuzzer over every command and flag of ``handprior`` (discovered from the typer app, not listed here).

Each case is one command line whose arguments are all valid but one, which gets a generated bad value: a
non-finite, negative or huge number, a missing path whose name holds ``[ ] $ %`` and spaces, an empty directory,
a file of garbage, a store's own file, an output inside a store, a dataset or under a file, an empty or unknown
name. Every case must end with exit 1 or 2 and exactly one line on stderr, raise nothing (no traceback), print
the bad value literally where it names it, and leave every input file byte-identical. A case that gets past the
command's checks to its first expensive step (workers, the simulator, training, rendering a report, …) is a
finding too: a bad value must be refused before any work. Those steps raise :class:`WorkStarted` here, which is
also what keeps a case fast: nothing heavy ever runs.

The default run tries the values below (its count is printed); ``-m slow`` adds more of each kind.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

import pytest
import typer

from bad_input_helpers import digests, handprior, tiny_dataset, tiny_run_dir
from handprior.cli import _register, app


class WorkStarted(BaseException):
    """The command got past its checks to its first expensive step (a BaseException: no handler swallows it)."""


WORK = (
    ("handprior.evaluation.backends", "WorkerPool"),
    ("handprior.evaluation.engine", "run_evaluation"),
    ("handprior.cli.collect", "collect_dataset"),
    ("handprior.evaluation.collect", "collect_dataset"),
    ("handprior.designs.groups", "build_groups"),
    ("handprior.training.trainer", "load_mixture"),
    ("handprior.sim.env", "PickAppleEnv"),
    ("handprior.poses.check", "SimulatorChecks"),
    ("handprior.sim.pose_grid", "render_poses"),
    ("handprior.policies.registry", "make_policy"),
    ("handprior.report.build", "build_report"),
    ("handprior.poses.pca_map", "save_pose_map"),
    ("handprior.poses.support_plot", "save_risk_plot"),
    ("handprior.demo", "Demo"),
)
"""The first expensive step of each command (module, attribute)."""

OUTPUTS = {"out", "out_path", "inputs_out", "collect_dir", "validation_swaps", "dst"}
"""Path parameters a command writes (every other path parameter is read)."""

CONTEXT = {
    "poses risk": ["--dataset", "{DS}"],
    "sweep": ["--joints", "R3,R5", "--base", "teleop_default"],
    "train": ["--dataset", "{DS}"],
    "plan": ["--h-difference", "0.1"],
    "sensitivity": ["--source", "right_sim"],
}
"""Flags a command needs besides its required ones for its base command line to reach its work."""

REQUIRED = {
    "policy": "scripted", "pose": "teleop_default", "poses": "{POSES}", "poses_file": "{POSES}",
    "poses_files": "{POSES}", "paths": "{RUN}", "run": "{RUN}", "locations": "left", "episodes": "1",
    "to": "v3.0", "src": "{DS}", "path": "{DS}", "base": "teleop_default", "source": "right_sim",
    "around": "teleop_default", "name": "teleop_default",
}
"""Values of required parameters (by parameter name) that make a valid base command line."""

ALLOWED = {
    ("eval", "--ray-address"): "read only with --backend ray",
    ("collect", "--ray-address"): "read only with --backend ray",
    ("sweep", "--plane"): "ignored when --joints is given (as in the base command line)",
}
"""(command, flag) whose bad values are accepted for a stated reason."""

NAME = "no such [v2] $x %y z"
"""A name of nothing, with the characters Rich markup and shells care about."""


@dataclass(frozen=True)
class Flag:
    command: str
    name: str
    """The parameter's Python name."""
    flag: str
    """How it is given: ``--out``, or ``ARG`` for a positional argument."""
    kind: str
    """int, float, str, path, bool."""
    positional: bool


def _kind(param) -> str:
    annotation = param.type_descriptor.annotation
    inner = getattr(annotation, "__args__", None)
    annotation = inner[0] if inner and annotation is not type(None) and hasattr(annotation, "__origin__") else annotation
    if getattr(param, "is_flag", False):
        return "bool"
    return {int: "int", float: "float", Path: "path", bool: "bool"}.get(annotation, "str")


def discover() -> list[Flag]:
    """Every (command, parameter) of the app."""
    _register()
    found = []

    def walk(command, path):
        if hasattr(command, "commands"):
            for name, sub in sorted(command.commands.items()):
                walk(sub, [*path, name])
            return
        for param in command.params:
            positional = param.param_type_name == "argument"
            flag = param.name.upper() if positional else param.opts[0]
            found.append(Flag(" ".join(path), param.name, flag, _kind(param), positional))

    walk(typer.main.get_command(app), [])
    return found


def bad_values(flag: Flag, inputs: dict[str, Path], more: bool) -> list[str]:
    if flag.kind == "int":
        values = ["nan", "-1", "100000000000000000000", "1.5"]
        return values + (["inf", "-9223372036854775809", NAME, "0x10", ""] if more else [])
    if flag.kind == "float":
        values = ["nan", "inf", "-1", "1e400"]
        return values + (["-inf", NAME, "", "1e-400x"] if more else [])
    if flag.kind == "path" and flag.name in OUTPUTS:
        values = [inputs["RUN"] / "new.json", inputs["DS"] / "meta" / "new.json", inputs["JUNK"] / "new.json"]
        return [str(v) for v in values] + ([str(inputs["RUN"] / "episodes" / "x")] if more else [])
    if flag.kind == "path":
        values = [inputs["EMPTY"] / NAME, inputs["EMPTY"], inputs["JUNK"], inputs["RUN"] / "manifest.json"]
        return [str(v) for v in values] + ([str(inputs["DS"] / "meta" / "info.json"), "/dev/null"] if more else [])
    if flag.kind == "str":
        return ["", NAME] + ([" ", ",", "[bold]x[/]", "=", "a" * 300] if more else [])
    return []


def base_line(command: str, inputs: dict[str, Path], out: Path) -> tuple[list[str], dict[str, int]]:
    """The command line with every required parameter and its context flags given valid values, and where in it
    each positional argument is."""
    cli = typer.main.get_command(app)
    for part in command.split():
        cli = cli.commands[part]
    argv, positions = command.split(), {}
    for param in cli.params:
        if not param.required:
            continue
        value = str(out) if param.name in OUTPUTS else REQUIRED[param.name].format(**inputs)
        if param.param_type_name == "argument":
            positions[param.name] = len(argv)
            argv.append(value)
        else:
            argv += [param.opts[0], value]
    return argv + [a.format(**inputs) for a in CONTEXT.get(command, [])], positions


def with_value(base: tuple[list[str], dict[str, int]], flag: Flag, value: str) -> list[str]:
    """The base command line with ``flag`` given ``value`` (replacing the base value if it has one)."""
    argv, positions = list(base[0]), base[1]
    if flag.positional and flag.name in positions:
        argv[positions[flag.name]] = value
    elif flag.positional:
        argv.append(value)
    elif flag.flag in argv:
        argv[argv.index(flag.flag) + 1] = value
    else:
        argv += [flag.flag, value]
    return argv


FLAGS = discover()


@pytest.fixture()
def inputs(tmp_path, monkeypatch):
    """Small inputs of every kind, and the commands' first expensive steps replaced by :class:`WorkStarted`."""
    from handprior.cli import poses as poses_cli

    poses_cli._simulator.cache_clear()
    for module, name in WORK:
        monkeypatch.setattr(importlib.import_module(module), name, _refuse_work(module, name))
    root = tmp_path / "in"
    found = {"RUN": tiny_run_dir(root / "run"), "DS": tiny_dataset(root / "dataset"), "EMPTY": root / "empty",
             "JUNK": root / "junk.bin", "POSES": root / "poses.json"}
    found["EMPTY"].mkdir()
    found["JUNK"].write_bytes(b"\x00\xffnot json")
    assert handprior("poses", "build", "--out", found["POSES"]).code == 0
    monkeypatch.chdir(tmp_path)
    return found


def _refuse_work(module: str, name: str):
    def refuse(*args, **kwargs):
        raise WorkStarted(f"{module}.{name}")
    return refuse


def fuzz(inputs: dict[str, Path], tmp_path: Path, more: bool) -> tuple[int, list[str]]:
    """Run every case; (how many, the findings)."""
    before = digests(tmp_path / "in")
    cases, findings = 0, []
    for command in sorted({f.command for f in FLAGS}):
        flags = [f for f in FLAGS if f.command == command]
        base = base_line(command, inputs, tmp_path / "out" / command.replace(" ", "_") / "x")
        assert _reaches_work_or_succeeds(base[0]), f"the base command line is not valid: {base[0]}"
        for flag in flags:
            for value in bad_values(flag, inputs, more):
                cases += 1
                problem = _case(with_value(base, flag, value), value)
                if problem and (command, flag.flag) not in ALLOWED:
                    findings.append(f"{command} {flag.flag} {value!r}: {problem}")
                now = digests(tmp_path / "in")
                if now != before:
                    changed = sorted(p for p in set(now) | set(before) if now.get(p) != before.get(p))
                    findings.append(f"{command} {flag.flag} {value!r}: changed {', '.join(changed)}")
                    before = now
    return cases, findings


def _reaches_work_or_succeeds(argv: list[str]) -> bool:
    try:
        return handprior(*argv).code == 0
    except WorkStarted:
        return True


def _case(argv: list[str], value: str) -> str | None:
    """What is wrong with how ``argv`` ended, or ``None``."""
    try:
        ran = handprior(*argv)
    except WorkStarted as exc:
        return f"accepted: reached {exc}"
    except Exception as exc:  # a bug: the command let an exception escape (a traceback for the user)
        return f"traceback: {type(exc).__name__}: {exc}"
    if ran.code not in (1, 2):
        return f"exit {ran.code}"
    if len(ran.lines) != 1:
        return f"{len(ran.lines)} lines on stderr: {ran.stderr[:300]!r}"
    if "$x %y" in ran.stderr and "[v2] $x %y" not in ran.stderr:
        return f"the value was not printed literally: {ran.stderr!r}"
    return None


def test_every_flag_refuses_bad_values_with_one_line_and_touches_no_input(inputs, tmp_path):
    cases, findings = fuzz(inputs, tmp_path, more=False)
    print(f"{cases} (command, flag, value) cases over {len(FLAGS)} parameters")
    assert cases > 500
    assert not findings, f"{len(findings)} of {cases} cases:\n" + "\n".join(findings)


@pytest.mark.slow
def test_every_flag_refuses_more_bad_values(inputs, tmp_path):
    cases, findings = fuzz(inputs, tmp_path, more=True)
    print(f"{cases} (command, flag, value) cases over {len(FLAGS)} parameters")
    assert not findings, f"{len(findings)} of {cases} cases:\n" + "\n".join(findings)
