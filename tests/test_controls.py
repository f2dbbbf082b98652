"""Controls with a known hand prior choose the hand their rule says, through the policy spec a user writes."""

from __future__ import annotations

import numpy as np
import pytest

from handprior.embodiment import joint_index
from handprior.policies.controls import NEAR_REFERENCE, AppleOnly, KeyedHandPrior, reference_values
from handprior.policies.registry import make_policy, parse_policy_spec
from handprior.sim.scene import APPLE_REST_Z

TELEOP = reference_values("teleop_default")
RIGHT_SIM = reference_values("right_sim")
LEFT_APPLE = np.array([0.30, 0.15, APPLE_REST_Z])
RIGHT_APPLE = np.array([0.30, -0.15, APPLE_REST_Z])


def swapped(base: np.ndarray, source: np.ndarray, joints: str) -> np.ndarray:
    """``base`` with ``joints`` taken from ``source`` (what ``handprior poses swap`` builds)."""
    q = base.copy()
    for name in joints.split(","):
        q[joint_index(name)] = source[joint_index(name)]
    return q


@pytest.fixture(scope="module")
def hard():
    return make_policy(parse_policy_spec("ctl=python:handprior.policies.controls:KeyedHandPrior"))


def test_the_r3_r5_prior_follows_r3_and_r5(hard):
    assert isinstance(hard, KeyedHandPrior)
    assert hard.choose(TELEOP, LEFT_APPLE) == "right"
    assert hard.choose(swapped(TELEOP, RIGHT_SIM, "R3,R5"), LEFT_APPLE) == "left"  # the swap suppresses it
    assert hard.choose(swapped(TELEOP, RIGHT_SIM, "R0,R6"), LEFT_APPLE) == "right"  # the control swap does not
    assert hard.choose(RIGHT_SIM, LEFT_APPLE) == "left"
    assert hard.choose(swapped(RIGHT_SIM, TELEOP, "R3,R5"), LEFT_APPLE) == "right"  # the reverse swap induces it
    assert hard.choose(RIGHT_SIM, RIGHT_APPLE) == "right"


def test_the_prior_drives_the_expert_in_act(hard):
    hard.reset(seed=3)
    chunk = hard.act({"agent_pos": TELEOP.astype(np.float32), "environment_state": LEFT_APPLE.astype(np.float32)})
    assert chunk.shape[1] == 28
    assert hard.chosen_hand == "right"
    hard.reset(seed=3)
    hard.act({"agent_pos": RIGHT_SIM.astype(np.float32), "environment_state": LEFT_APPLE.astype(np.float32)})
    assert hard.chosen_hand == "left"


def test_the_r0_r6_prior_follows_r0_and_r6():
    ctl = make_policy(parse_policy_spec("c=python:handprior.policies.controls:KeyedHandPrior?joints=R0,R6"))
    gap = np.linalg.norm(TELEOP[[joint_index("R0"), joint_index("R6")]] - RIGHT_SIM[[joint_index("R0"), joint_index("R6")]])
    assert gap > NEAR_REFERENCE  # the control swap moves a start out of the prior's reach
    assert ctl.choose(TELEOP, LEFT_APPLE) == "right"
    assert ctl.choose(swapped(TELEOP, RIGHT_SIM, "R3,R5"), LEFT_APPLE) == "right"
    assert ctl.choose(swapped(TELEOP, RIGHT_SIM, "R0,R6"), LEFT_APPLE) == "left"
    assert ctl.choose(swapped(RIGHT_SIM, TELEOP, "R0,R6"), LEFT_APPLE) == "right"


def test_the_soft_prior_takes_the_right_hand_at_its_strength_and_repeats_per_seed():
    soft = make_policy(parse_policy_spec("s=python:handprior.policies.controls:KeyedHandPrior?strength=0.8"))
    hands = []
    for seed in range(300):
        soft.reset(seed=seed)
        hands.append(soft.choose(TELEOP, LEFT_APPLE))
    share = hands.count("right") / len(hands)
    assert 0.72 < share < 0.88  # 0.8 ± 3.5 binomial sd
    soft.reset(seed=7)
    first = soft.choose(TELEOP, LEFT_APPLE)
    soft.reset(seed=7)
    assert soft.choose(TELEOP, LEFT_APPLE) == first
    soft.reset(seed=7)
    assert soft.choose(RIGHT_SIM, LEFT_APPLE) == "left"  # away from teleop_default the rule never takes the right


def test_the_apple_only_rule_ignores_the_pose():
    ctl = make_policy(parse_policy_spec("a=python:handprior.policies.controls:AppleOnly"))
    assert isinstance(ctl, AppleOnly)
    for q in (TELEOP, RIGHT_SIM, swapped(RIGHT_SIM, TELEOP, "R3,R5")):
        assert ctl.choose(q, LEFT_APPLE) == "left"
        assert ctl.choose(q, RIGHT_APPLE) == "right"


def test_bad_options_name_what_is_wrong():
    with pytest.raises(ValueError, match="strength"):
        KeyedHandPrior(strength="1.5")
    with pytest.raises(KeyError, match="R9"):
        KeyedHandPrior(joints="R9")
    with pytest.raises(ValueError, match="no pose named"):
        reference_values("nowhere")


SWAP_STUDY = {"base": "teleop_default", "source": "right_sim",
              "intervention": "teleop_default+swap[R3,R5]<-right_sim", "control": "teleop_default+swap[R0,R6]<-right_sim",
              "reverse": "right_sim+swap[R3,R5]<-teleop_default", "reverse_control": "right_sim+swap[R0,R6]<-teleop_default"}
"""The study's swap: the paper's Table III rows, as ``handprior poses swap --joints R3,R5 --control
--both-directions`` names them."""


@pytest.mark.slow
def test_the_r3_r5_control_is_found_by_eval_and_report(tmp_path):
    """A user's run of the hard R3,R5 control: the swap, its reverse and its contrast with R0,R6 are supported."""
    import json

    from typer.testing import CliRunner

    from handprior.cli import _register, app

    _register()

    def cli(*args):
        result = CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)
        assert result.exit_code == 0, result.output

    poses, swaps, run = tmp_path / "poses.json", tmp_path / "swaps.json", tmp_path / "run"
    cli("poses", "build", "--out", poses)
    cli("poses", "swap", "--base", "teleop_default", "--source", "right_sim", "--joints", "R3,R5", "--control",
        "--both-directions", "--poses", poses, "--out", swaps)
    cli("eval", "--policy", "ctl=python:handprior.policies.controls:KeyedHandPrior", "--poses", poses,
        "--select", "teleop_default,right_sim", "--interventions", swaps, "--locations", "left,right",
        "--episodes", "8", "--workers", "2", "--no-representations", "--out", run)
    (tmp_path / "study.json").write_text(json.dumps({"swap": {"policy": "ctl", **SWAP_STUDY}}))
    cli("report", run, "--study", tmp_path / "study.json", "--out", tmp_path / "report.html")
    findings = json.loads((tmp_path / "report.json").read_text())["sections"]["findings"]["findings"]
    verdicts = {f["id"]: f["verdict"] for f in findings if f["id"].startswith("swap_")}
    assert verdicts == {"swap_intervention": "supported", "swap_reverse": "supported", "swap_contrast": "supported"}
