"""``--policy [NAME=]SPEC`` parsing and the lazy factory registry."""

from __future__ import annotations

import dataclasses
import os
import pickle
import subprocess
import sys

import pytest

from handprior.policies import registry
from handprior.policies.base import SCRIPTED_EXPERT_MODULE
from handprior.policies.registry import PolicySpec, make_policy, parse_policy_spec, parse_policy_specs


@pytest.mark.parametrize(
    "text, expected",
    [
        ("scripted", PolicySpec("scripted", "scripted")),
        ("expert=scripted", PolicySpec("expert", "scripted")),
        ("left=scripted?hand=left", PolicySpec("left", "scripted", "", {"hand": "left"})),
        ("builtin:runs/a2", PolicySpec("a2", "builtin", "runs/a2")),
        ("builtin:runs/a2/", PolicySpec("a2", "builtin", "runs/a2")),
        ("A2=builtin:/ckpt/final", PolicySpec("A2", "builtin", "/ckpt/final")),
        ("v2=builtin:ckpt=v2", PolicySpec("v2", "builtin", "ckpt=v2")),
        ("groot:tcp://gpu-box", PolicySpec("groot@gpu-box:5555", "groot", "tcp://gpu-box:5555")),
        ("groot:tcp://10.0.0.7:6000", PolicySpec("groot@10.0.0.7:6000", "groot", "tcp://10.0.0.7:6000")),
        ("groot:tcp://[::1]:6000", PolicySpec("groot@[::1]:6000", "groot", "tcp://[::1]:6000")),
        (
            "N16=groot:tcp://h:5555?layout=n1.6&timeout=2.5&cameras=cam_high=rs_view,cam_left_wrist=left_wrist",
            PolicySpec(
                "N16",
                "groot",
                "tcp://h:5555",
                {"layout": "n1.6", "timeout": "2.5", "cameras": "cam_high=rs_view,cam_left_wrist=left_wrist"},
            ),
        ),
        ("groot:tcp://h:1?token=a%26b%3Dc", PolicySpec("groot@h:1", "groot", "tcp://h:1", {"token": "a&b=c"})),
    ],
)
def test_parse(text, expected):
    assert parse_policy_spec(text) == expected


def test_builtin_target_expands_home():
    assert parse_policy_spec("builtin:~/ckpt").target == os.path.expanduser("~/ckpt")


@pytest.mark.parametrize(
    "text, problem",
    [
        ("", "unknown policy kind"),
        ("torch:model.pt", "unknown policy kind"),
        ("bad name=scripted", "bad policy name 'bad name'"),
        ("scripted:fast", "takes no target"),
        ("scripted?noise=1", "scripted has no option 'noise'"),
        ("builtin", "needs a target"),
        ("builtin:", "needs a target"),
        ("builtin:ckpt=v2", "give one: NAME=builtin:ckpt=v2"),
        ("groot:http://h:1", r"expected groot:tcp://HOST\[:PORT\]"),
        ("groot:tcp://h:notaport", "bad port"),
        ("groot:tcp://h:1/path", "expected groot:tcp://"),
        ("groot:tcp://h:1?foo=1", "groot has no option 'foo'"),
        ("groot:tcp://h:1?layout", "not OPTION=VALUE"),
        ("groot:tcp://h:1?layout=n1.6&layout=n1.5", "given twice"),
        ("groot:tcp://h:1?layout=n2", "layout must be one of auto, n1.5, n1.5-obs, n1.6"),
        ("groot:tcp://h:1?timeout=0", "positive number of seconds"),
        ("groot:tcp://h:1?timeout=soon", "timeout must be seconds"),
        ("groot:tcp://h:1?cameras=cam_top=rs_view", "unknown camera 'cam_top'"),
        ("groot:tcp://h:1?cameras=cam_high", "not HANDPRIOR_CAMERA=SERVER_CAMERA"),
        ("groot:tcp://h:1?cameras=cam_high=a,cam_left_wrist=a", "same server camera"),
        ("groot:tcp://h:1?token=", "token is empty"),
        ("groot:tcp://h:1?token=a&token_env=B", "not both"),
        ("groot:tcp://h:1?token_env=HANDPRIOR_TEST_UNSET_VARIABLE", "is not set"),
    ],
)
def test_bad_spec_is_named_in_the_error(text, problem):
    with pytest.raises(ValueError) as excinfo:
        parse_policy_spec(text)
    message = str(excinfo.value)
    assert f"bad --policy {text!r}" in message
    assert __import__("re").search(problem, message), message


def test_specs_survive_pickling():
    for text in ("scripted", "A2=builtin:runs/a2", "groot:tcp://h:1?layout=n1.6&cameras=cam_high=rs_view"):
        spec = parse_policy_spec(text)
        assert pickle.loads(pickle.dumps(spec)) == spec
        assert hash(pickle.loads(pickle.dumps(spec))) == hash(spec)


def test_str_is_canonical_and_hides_the_token():
    spec = parse_policy_spec("G=groot:tcp://h?token=s3cret&layout=n1.6")
    assert str(spec) == "G=groot:tcp://h:5555?token=***&layout=n1.6"
    assert "s3cret" not in repr(spec)
    spec = parse_policy_spec("groot:tcp://h:1?cameras=cam_high=rs_view&timeout=2")
    assert parse_policy_spec(str(spec)) == spec


def test_repeated_policies_need_distinct_names():
    specs = parse_policy_specs(["scripted", "A1=builtin:runs/a1", "builtin:runs/a2"])
    assert [s.name for s in specs] == ["scripted", "A1", "a2"]
    with pytest.raises(ValueError, match="share the name 'final'"):
        parse_policy_specs(["builtin:a/final", "builtin:b/final"])


def test_make_policy_builds_a_groot_client_without_network():
    policy = make_policy(parse_policy_spec("groot:tcp://127.0.0.1:1?timeout=1"), seed=3)
    try:
        assert policy.config.address == "tcp://127.0.0.1:1" and policy.config.timeout_s == 1.0
    finally:
        policy.close()


def test_make_policy_reports_missing_implementation(monkeypatch):
    missing = dataclasses.replace(registry.POLICY_KINDS["builtin"], factory="handprior.policies.no_such_module:X")
    monkeypatch.setitem(registry.POLICY_KINDS, "builtin", missing)
    with pytest.raises(ImportError, match="handprior.policies.no_such_module"):
        make_policy(parse_policy_spec("builtin:runs/a2"))
    with pytest.raises(ValueError, match="unknown kind 'nope'"):
        make_policy(PolicySpec("x", "nope"))


def test_parsing_imports_no_policy_implementation():
    code = (
        "import sys; from handprior.policies.registry import parse_policy_spec; "
        "parse_policy_spec('scripted'); parse_policy_spec('builtin:runs/a2'); "
        f"loaded = [m for m in ('handprior.policies.builtin', {SCRIPTED_EXPERT_MODULE!r}, 'torch') if m in sys.modules]; "
        "assert not loaded, loaded"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_the_scripted_kind_builds_the_expert_of_the_one_named_module():
    import importlib

    expert = importlib.import_module(SCRIPTED_EXPERT_MODULE)
    policy = make_policy(parse_policy_spec("scripted?hand=left&chunk=4"))
    assert type(policy) is expert.ScriptedExpert
    assert registry.POLICY_KINDS["scripted"].factory.startswith(SCRIPTED_EXPERT_MODULE + ":")
