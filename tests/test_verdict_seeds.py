"""Replicated training (issue 27): a hand-written store (tests/stores.py) with 3 checkpoints per configuration and a
study.json naming them as seeds gives recipe verdicts whose unit is the checkpoint, through ``handprior report``;
the study file's seeds / sham / selection keys are checked with errors that name the file and the field."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from stores import StoreWorld, findings_by_id, report, write_world

from handprior.metrics.replicates import checkpoint_contrast, permutation_floor
from handprior.report.calibration import recipe_test_level
from handprior.report.study import StudyError, load_study
from handprior.report.verdicts import SUPPORTED


def _success(policy: str, pose: str, condition: str) -> float:
    """A (before) 20 %, B 80 %, C 80 %: diversification A → B is large, the wrist benefit B → C is nil."""
    return {"A": 0.2}.get(policy, 0.8)


def test_seeds_make_the_checkpoint_the_unit_of_the_recipe_findings(tmp_path):
    world = StoreWorld(success=_success, seeds=3, checkpoint_sd=0.04, main=6, confirmation=8)
    run, study = write_world(tmp_path, world, np.random.default_rng(5))
    doc = report(run, study, tmp_path / "report.html")
    by_id = findings_by_id(doc)
    diversification = by_id["diversification"][0]
    assert diversification["subject"] == "A → B"
    assert diversification["scope"] == "recipe" and diversification["test_unit"] == "checkpoint"
    assert diversification["verdict"] == SUPPORTED, diversification["text"]
    assert diversification["n"] == 6, "n counts the checkpoints"
    recipe = diversification["recipe"]
    assert [g["checkpoints"] for g in recipe["groups"]] == [[f"A@seed{s}" for s in range(3)],
                                                             [f"B@seed{s}" for s in range(3)]]
    assert len(recipe["seeds"]) == 3 and recipe["k"] == 3
    assert recipe["prediction95"][0] < diversification["ci95"][0] <= diversification["ci95"][1] < \
        recipe["prediction95"][1], "a new run varies more than the pooled mean"
    assert "Unit: the checkpoint (3 + 3 checkpoints)" in diversification["text"]
    wrist = by_id["wrist_benefit"][0]
    assert wrist["test_unit"] == "checkpoint" and wrist["verdict"] != SUPPORTED
    for f in by_id["teleop_default_bias"]:
        assert f["scope"] == "recipe" and f["test_unit"] == "checkpoint" and f["subject"] in ("A", "B", "C")
    for f in by_id["swap_intervention"]:
        assert f["scope"] == "checkpoint" and f["subject"].startswith("C@seed0")
    rows = {(r["id"], r["subject"]): r for r in doc["sections"]["glance"]["rows"]}
    assert rows[("diversification", "A → B")]["test_unit"] == "checkpoint"
    assert rows[("diversification", "A → B")]["policies"] == [*(f"A@seed{s}" for s in range(3)),
                                                              *(f"B@seed{s}" for s in range(3))], \
        "the glance's policy filter finds a recipe finding by any checkpoint it compared"
    seeds = doc["sections"]["seeds"]
    assert seeds["available"] and {r["id"] for r in seeds["findings"]} >= {"diversification", "wrist_benefit"}
    page = (tmp_path / "report.html").read_text()
    assert "recipe · K = 3 checkpoints" in page and 'alt="forest plot of diversification"' in page


def test_the_checkpoint_contrast_agrees_with_its_interval_and_predicts_a_new_run():
    rng = np.random.default_rng(0)
    for _ in range(200):
        a, b = rng.normal(0.6, 0.05, 3), rng.normal(0.5, 0.05, 3)
        result = checkpoint_contrast([a, b], [1.0, -1.0])
        lo, hi = result.test.ci95
        assert (lo > 0 or hi < 0) == (result.test.p_value < 0.05)
        assert result.prediction[0] < lo and hi < result.prediction[1]
    one_side = checkpoint_contrast([np.array([0.6]), np.array([0.5, 0.52, 0.48])], [1.0, -1.0])
    assert one_side.test.df == 2 and "pooled variance" in one_side.method
    assert permutation_floor(3, 3) == pytest.approx(0.1) and permutation_floor(2, 2) == pytest.approx(1 / 3)


def test_the_checkpoint_contrast_keeps_its_level_on_binomial_checkpoint_means():
    """The augmentation's sizes (5 + 5 checkpoints, 15 shared episodes each, success ½): discrete, bounded means,
    where a t test could drift. 20,000 null runs: the claim rate is within 3.2 SEs of 5 % (the full check, 200,000
    runs, is benchmarks/verdict_calibration.py's ``recipe_level_check``: 5.0 %)."""
    runs = 20_000
    claimed = recipe_test_level(checkpoints=5, episodes=15, runs=runs, seed=11)["claimed"]
    assert abs(claimed - 0.05) < 3.2 * math.sqrt(0.05 * 0.95 / runs), claimed


def _study(tmp_path, **doc) -> str:
    path = tmp_path / "study.json"
    path.write_text(json.dumps(doc))
    return str(path)


def test_the_study_file_checks_seeds_sham_and_selection(tmp_path):
    seeds = {"H": ["H@seed0", "H@seed1", "H@seed2"], "aug": ["aug@seed0", "aug@seed1"], "sham": ["sham@seed0"]}
    study = load_study(_study(tmp_path, seeds=seeds, augmentation={
        "pose": "p", "before": "H", "after": "aug", "sham": "sham", "selection_policies": ["H@seed0"]}))
    assert study.checkpoints("H") == ("H@seed0", "H@seed1", "H@seed2") and study.checkpoints("X") == ("X",)
    assert study.verdict_checkpoints("H") == ("H@seed1", "H@seed2") and study.recipe_of("aug@seed1") == "aug"
    bad = [({"seeds": {"H": []}}, "seeds.H"),
           ({"seeds": {"H": ["a"], "G": ["a"]}}, "also listed under seeds.H"),
           ({"seeds": {"H": ["a", "a"]}}, "twice"),
           ({"seeds": seeds, "swap": {"intervention": "x", "policy": "H"}}, "swap.policy"),
           ({"seeds": seeds, "augmentation": {"pose": "p", "before": "H", "after": "aug",
                                              "selection_policies": ["aug@seed0"]}}, "augmentation.after"),
           ({"seeds": seeds, "augmentation": {"pose": "p", "before": "H", "after": "aug",
                                              "selection_policies": list(seeds["H"])}}, "augmentation.before")]
    for doc, words in bad:
        with pytest.raises(StudyError, match=words) as error:
            load_study(_study(tmp_path, **doc))
        assert "study.json" in str(error.value)


def test_plan_trades_seeds_against_episodes_and_simulation_agrees():
    from typer.testing import CliRunner

    from handprior.cli import _register, app

    _register()
    result = CliRunner().invoke(app, ["plan", "--success-difference", "0.153", "--baseline", "0.615", "--seeds", "5",
                                      "--poses", "17", "--json"])
    assert result.exit_code == 0, result.output
    rows = {r["checkpoints"]: r for r in json.loads(result.stdout)["rows"]}
    assert rows[1]["episodes_per_checkpoint"] is None and rows[3]["episodes_per_checkpoint"] is None
    episodes = rows[4]["episodes_per_checkpoint"]
    assert rows[5]["episodes_per_checkpoint"] < episodes
    # The recipe test at the recommended size, simulated with between-checkpoint SD 5 points and 10 per pose over
    # 17 poses (the plan's defaults): ≈ 80 % power.
    rng = np.random.default_rng(3)
    hits = 0

    def checkpoint_means(rate: float) -> np.ndarray:
        offsets = rng.normal(0, 0.05, 4) + rng.normal(0, 0.10, (4, 17)).mean(axis=1)
        return rng.binomial(episodes, np.clip(rate + offsets, 0, 1)) / episodes

    for _ in range(1500):
        after, before = checkpoint_means(0.768), checkpoint_means(0.615)
        hits += checkpoint_contrast([after, before], [1.0, -1.0]).test.p_value < 0.05
    assert 0.75 <= hits / 1500 <= 0.86


def test_the_calibrations_demo_design_has_k_checkpoints_per_recipe_as_the_demo_trains_them():
    """The demo design at K = 3 (the full demo: ``FULL.seeds``, ``verdict_calibration.py``): the demo's checkpoints and study
    keys, the recipe findings over K checkpoints, every interval agreeing with its p."""
    from handprior.demo import FULL, QUICK
    from handprior.demo.design import augmentation_split, study_recipes
    from handprior.report.calibration import SimulationSizes, calibrate, design_checkpoints, simulate_study
    from handprior.report.findings import study_findings

    for sizes in (FULL, QUICK, FULL.with_seeds(1), FULL.with_seeds(3)):
        demo = {name: recipe.checkpoints for name, recipe in study_recipes(sizes).items()}
        assert design_checkpoints(sizes.seeds) == demo, sizes.seeds
    labels, h, study = simulate_study(SimulationSizes(main=3, probe=6, augment=4, checkpoints=3), "planted",
                                      np.random.default_rng(2))
    recipes = study_recipes(FULL.with_seeds(3))
    selected, compared = augmentation_split(recipes)
    assert study.augmentation.selection_policies == selected and study.augmentation.sham == "sham_H"
    assert study.swap.policy == "diversified_W@seed0" and dict(study.seeds) == {
        name: recipe.checkpoints for name, recipe in recipes.items()}
    at_weak = np.isin(labels.policy, compared) & (labels.pose == study.augmentation.pose) & (labels.episode_index >= 3)
    assert set(labels.policy[at_weak].tolist()) == set(compared), "the augmentation's comparison: seeds 1..K"
    by_id = {}
    for f in study_findings(labels, h, study, with_mde=False):
        by_id.setdefault(f.id, []).append(f)
    assert len(by_id["pose_dependence"]) == 4 * 3 + 1, "one instance per main checkpoint (diversified_H: K + 1)"
    assert all(f.recipe.k == 3 for f in by_id["wrist_benefit"] + by_id["augmentation"])
    result = calibrate(SimulationSizes(main=3, probe=6, augment=4, checkpoints=3), 4, 4, seed=4)
    for world, entry in result["worlds"].items():
        assert not any(entry["disagreements"].values()), (world, entry["disagreements"])
    assert result["worlds"]["checkpoint"]["effects"] == ["pose_dependence", "pose_policy_interaction",
                                                         "residual_bias", "auxiliary_natural_ratio",
                                                         "sim_ratio_reweighting", "wrist_zero_fill"]
    assert result["planted"]["diversification"] == 1.0  # 5.8 → 63 %: every planted study


def test_one_checkpoint_on_either_side_makes_a_one_checkpoint_comparison(tmp_path):
    """The quick demo trains diversified_H twice (the augmentation's selection split) and the rest once: with one
    checkpoint on a side no t test on checkpoint means is made (it would have one df and an interval beyond ±100
    points); the finding compares the first checkpoint of each recipe and says it describes one checkpoint."""
    world = StoreWorld(success=_success, seeds=2, main=6, confirmation=8)
    run, study = write_world(tmp_path, world, np.random.default_rng(2))
    doc = json.loads(study.read_text())
    doc["seeds"]["A"] = ["A@seed0"]
    study.write_text(json.dumps(doc))
    diversification = findings_by_id(report(run, study, tmp_path / "report.html"))["diversification"][0]
    assert diversification["test_unit"] == "episode" and diversification["recipe"]["k"] == 1
    assert -1 <= diversification["ci95"][0] <= diversification["ci95"][1] <= 1
    assert "B@seed1: not in a one-checkpoint comparison" in diversification["text"]
    assert "describes one checkpoint per recipe" in diversification["text"]


def test_seed_pairs_never_put_a_checkpoint_in_two_pairs_unless_its_recipe_has_one():
    from handprior.report.recipes import seed_pairs

    h = tuple(f"H@seed{s}" for s in range(6))  # the full demo's diversified_H: K + 1
    w = tuple(f"W@seed{s}" for s in range(5))
    assert seed_pairs(h, w) == [(f"H@seed{s}", f"W@seed{s}") for s in range(5)]
    assert seed_pairs(("C",), w) == [("C", x) for x in w], "one checkpoint against each of the other's"


def test_a_claim_states_its_size_as_a_positive_fraction_of_the_papers_in_the_papers_direction():
    from handprior.report.findings import _size_text
    from handprior.report.verdicts import CONTRADICTED, FINDINGS

    swap = FINDINGS["swap_intervention"]  # the paper's 7/8 → 0/4: a negative effect
    assert swap.direction < 0
    assert f"The effect is {-1.0 / -abs(swap.paper_effect):.0%} of the paper's" in _size_text(SUPPORTED, swap, -1.0)
    assert "in the other direction" in _size_text(CONTRADICTED, swap, 0.5)
    assert "The effect is 50% of the paper's" in _size_text(SUPPORTED, FINDINGS["augmentation"],
                                                              0.5 * FINDINGS["augmentation"].paper_effect)
