"""``handprior plan``: sample sizes from the report's own tests, checked against simulation of that design."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.metrics.power import (
    mcnemar_power,
    paired_mde,
    paired_power,
    plan_h,
    plan_success,
)
from handprior.metrics.significance import paired_proportions

_register()


def plan(*args: str):
    return CliRunner().invoke(app, ["plan", *args])


def test_plan_prints_the_pairs_and_the_episodes_per_pose_and_side():
    result = plan("--success-difference", "0.30", "--baseline", "0.35", "--poses", "2")
    assert result.exit_code == 0, result.output
    assert "51 pairs" in result.stdout and "13 episodes per pose × apple side" in result.stdout
    doc = json.loads(plan("--success-difference", "0.30", "--baseline", "0.35", "--json").stdout)
    assert doc["schema"] == "handprior.plan/1" and doc["needed"] == 51 and doc["power"] >= 0.8
    unpaired = json.loads(plan("--success-difference", "0.30", "--baseline", "0.35", "--unpaired", "--json").stdout)
    assert unpaired["needed"] == 43 and "per group" in unpaired["units"]


def test_plan_for_h_and_families():
    single = json.loads(plan("--h-difference", "0.25", "--against-zero", "--json").stdout)
    family = json.loads(plan("--h-difference", "0.25", "--against-zero", "--family", "3", "--json").stdout)
    assert family["needed"] > single["needed"], "Holm over 3 tests needs α/3 at its first step"
    assert plan_h(0.25, 0.38).needed > plan_h(0.25, 0.38, against_zero=True).needed


def test_plan_usage_and_bad_input():
    assert plan().exit_code == 2
    assert plan("--success-difference", "0.3", "--h-difference", "0.1").exit_code == 2
    result = plan("--success-difference", "0.8", "--baseline", "0.5")
    assert result.exit_code == 1 and "must be rates in [0, 1]" in result.output


def test_the_recommended_n_detects_the_effect_at_the_planned_power_in_simulation():
    """The acceptance check in small: 0.30 paired at the plan's n is detected in 0.75–0.90 of simulated runs."""
    p = plan_success(0.30, 0.35)
    rng = np.random.default_rng(11)
    before = rng.random((600, p.needed)) < 0.35
    after = rng.random((600, p.needed)) < 0.65
    detected = np.mean([paired_proportions(b, a).p_value < 0.05 for b, a in zip(before, after)])
    assert 0.75 <= detected <= 0.90
    assert detected == pytest.approx(p.power, abs=0.05)


def test_exact_mcnemar_power_and_mde():
    assert mcnemar_power(10, 0.0, 0.0) == 0.0
    # 5 discordant pairs all one way: p = 2 / 32 = 0.0625 > 0.05; 6: 0.031 rejects.
    assert mcnemar_power(6, 0.0, 1.0) == pytest.approx(1.0)
    assert mcnemar_power(5, 0.0, 1.0) == 0.0
    mde = paired_mde(60, 0.5, 1)
    assert paired_power(60, 0.5, mde) >= 0.8 > paired_power(60, 0.5, mde - 0.02)
    assert paired_mde(5, 0.1, -1) is None, "no drop from 10 % is detectable with 5 pairs"
