"""The controls as demo steps (commands and study key, no training run) and the report's Controls section on a
hand-written store whose priors are known."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from stores import HandWrittenStore, findings_by_id, report

from handprior.demo.controls import ControlsSizes, ControlsStudy, prior_policy, right_count
from handprior.demo_steps import check_args
from handprior.errors import InputError
from handprior.report.study import StudyError, load_study

SHIPPED = Path(__file__).resolve().parents[1] / "src" / "handprior" / "poses" / "default_poses.json"
SWAP = "teleop_default+swap[R3,R5]<-right_sim"
CONTROL = "teleop_default+swap[R0,R6]<-right_sim"
REVERSE = "right_sim+swap[R3,R5]<-teleop_default"
REVERSE_CONTROL = "right_sim+swap[R0,R6]<-teleop_default"


def _study(tmp_path: Path, **sizes) -> ControlsStudy:
    demo = tmp_path / "demo"
    return ControlsStudy(out=demo, poses=demo / "poses" / "poses.json", diversified=demo / "data" / "diversified",
                         policies=demo / "policies", runs=demo / "runs",
                         sizes=ControlsSizes(**{"teleop_episodes": 4, "train_steps": 600, "episodes": 3, **sizes}))


def test_the_steps_plant_each_share_and_evaluate_into_the_controls_store(tmp_path):
    study = _study(tmp_path)
    ran = []
    assert study.run(lambda name, args: ran.append((name, [str(a) for a in args]))) == study.runs / "controls"
    names = [name for name, _ in ran]
    assert names == ["controls_swap_poses", "controls_collect_apple_4", "controls_collect_right_1",
                     "controls_collect_apple_3", "controls_collect_right_2", "controls_collect_apple_2",
                     "controls_collect_right_4", "train_prior_000", "train_prior_025", "train_prior_050",
                     "train_prior_100", "eval_controls_scripted", "eval_controls_learned"]
    for _, args in ran:
        check_args(args)  # every flag is one its command has
    steps = dict(ran)
    right = steps["controls_collect_right_2"]
    assert right[right.index("--hand") + 1] == "right" and right[right.index("--select") + 1] == "teleop_default"
    assert right[right.index("--locations") + 1] == "left" and right[right.index("--episodes") + 1] == "2"
    apple = steps["controls_collect_apple_2"]
    assert apple[apple.index("--hand") + 1] == "auto" and apple[apple.index("--seed") + 1] != right[right.index(
        "--seed") + 1]
    datasets = [a for i, a in enumerate(steps["train_prior_050"]) if steps["train_prior_050"][i - 1] == "--dataset"]
    assert datasets == [f"{study.diversified}:W", f"{study.dataset('right', 2)}:W", f"{study.dataset('apple', 2)}:W"]
    assert [a for i, a in enumerate(steps["train_prior_000"]) if steps["train_prior_000"][i - 1] == "--dataset"] == [
        f"{study.diversified}:W", f"{study.dataset('apple', 4)}:W"]
    for name in ("eval_controls_scripted", "eval_controls_learned"):
        args = steps[name]
        assert args[args.index("--out") + 1] == str(study.runs / "controls")  # never the A-group's store
        assert args[args.index("--interventions") + 1] == str(study.swaps)
    learned = steps["eval_controls_learned"]
    assert [learned[i + 1] for i, a in enumerate(learned) if a == "--policy"] == [
        f"{prior_policy(p)}=builtin:{study.policies / prior_policy(p)}" for p in (0.0, 0.25, 0.5, 1.0)]
    scripted = steps["eval_controls_scripted"]
    specs = [scripted[i + 1] for i, a in enumerate(scripted) if a == "--policy"]
    keyed = [s for s in specs if ":KeyedHandPrior" in s]
    assert len(keyed) == 3 and all(f"poses={study.poses}" in s for s in keyed)  # the demo's own teleop_default
    assert specs[3] == "ctl_apple=python:handprior.policies.controls:AppleOnly"  # it takes no pose file
    from handprior.policies.registry import make_policy, parse_policy_spec

    for spec in specs:  # each builds as written (the pose file here is the shipped one)
        make_policy(parse_policy_spec(spec.replace(f"poses={study.poses}", f"poses={SHIPPED}")))


def test_shares_round_half_up_and_bad_sizes_are_refused(tmp_path):
    assert [right_count(p, 6) for p in (0.0, 0.25, 0.5, 1.0)] == [0, 2, 3, 6]
    assert prior_policy(0.25) == "prior_025"
    scripted_off = _study(tmp_path, scripted=False).steps()
    assert "eval_controls_scripted" not in dict(scripted_off)
    with pytest.raises(InputError, match="shares"):
        ControlsSizes(teleop_episodes=4, train_steps=10, episodes=2, shares=(0.5, 1.5))
    with pytest.raises(InputError, match="teleop_episodes"):
        ControlsSizes(teleop_episodes=0, train_steps=10, episodes=2)


def test_the_study_entry_names_the_swap_poses_swap_wrote(tmp_path):
    from typer.testing import CliRunner

    from handprior.cli import _register, app

    _register()
    study = _study(tmp_path)
    name, args = study.steps()[0]
    args = [str(SHIPPED) if a == study.poses else str(a) for a in args]
    result = CliRunner().invoke(app, args, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    entry = study.study_entry()
    assert entry["swap"] == {"base": "teleop_default", "source": "right_sim", "intervention": SWAP,
                             "control": CONTROL, "reverse": REVERSE, "reverse_control": REVERSE_CONTROL}
    assert entry["learned_prior"] == {"prior_000": 0.0, "prior_025": 0.25, "prior_050": 0.5, "prior_100": 1.0}
    path = tmp_path / "study.json"
    path.write_text(json.dumps({"controls": entry}))
    loaded = load_study(path)
    assert loaded.controls.swap.intervention == SWAP and loaded.controls.swap.policy is None
    assert loaded.control_policies == {"ctl_r35", "ctl_r35_soft", "ctl_r06", "ctl_apple", *entry["learned_prior"]}


@pytest.mark.parametrize("controls, field", [
    ({"learned_prior": {"p": 1.5}, "swap": {"base": "b", "intervention": "x"}}, "learned_prior: p"),
    ({"learned_prior": {"p": True}, "swap": {"base": "b", "intervention": "x"}}, "learned_prior: p"),
    ({"scripted": {"p": "x"}, "learned_prior": {"p": 1}, "swap": {"base": "b", "intervention": "x"}}, "both"),
    ({"scripted": {"p": 3}, "swap": {"base": "b", "intervention": "x"}}, "scripted"),
    ({"scripted": {"p": "x"}}, "'swap' is required"),
    ({"scripted": {"p": "x"}, "swap": {"intervention": "x"}}, "controls: swap: 'base' is required"),
    ({"scripted": {"p": "x"}, "swap": {"base": "b", "intervention": "x", "policy": "p"}}, "unknown key"),
    ({"scripted": {}, "swap": {"base": "b", "intervention": "x"}, "extra": 1}, "controls: unknown key"),
])
def test_bad_controls_keys_name_file_and_field(tmp_path, controls, field):
    path = tmp_path / "study.json"
    path.write_text(json.dumps({"controls": controls}))
    with pytest.raises(StudyError, match=f"{path}.*{field}"):
        load_study(path)


def _write_controls_store(root: Path) -> Path:
    """teleop_default and right_sim × their swaps, apple left, 12 episodes each: ``ctl_r35`` (right hand at
    teleop_default and wherever its R3,R5 go), ``ctl_apple`` (always the left hand), ``prior_000`` (left),
    ``prior_100`` (right at teleop_default, kept by the R3,R5 swap: a prior the swap does not move), and an
    A-group policy ``A`` at teleop_default that carries the study's own findings."""
    store = HandWrittenStore(root / "run", np.random.default_rng(5))
    right_at = {"ctl_r35": {"teleop_default|none", f"teleop_default|{CONTROL}", f"right_sim|{REVERSE}"},
                "ctl_apple": set(), "prior_000": set(),
                "prior_100": {"teleop_default|none", f"teleop_default|{SWAP}", f"teleop_default|{CONTROL}"}}
    cells = [("teleop_default", c) for c in ("none", SWAP, CONTROL)]
    cells += [("right_sim", c) for c in ("none", REVERSE, REVERSE_CONTROL)]
    for policy, right in right_at.items():
        for pose, condition in cells:
            for k in range(12):
                hand = "right" if f"{pose}|{condition}" in right else "left"
                store.episode(policy, pose, condition, "left", k, True, hand, hand_mode=hand)
    for location in ("left", "right"):
        for k in range(12):
            hand = "right" if k % 2 else location
            store.episode("A", "teleop_default", "none", location, k, True, hand, hand_mode=hand)
    return root / "run"


def test_the_controls_section_judges_each_control_apart_from_the_study(tmp_path):
    run = _write_controls_store(tmp_path)
    study = {"controls": {"scripted": {"ctl_r35": "swap supported", "ctl_apple": "nothing supported"},
                          "learned_prior": {"prior_000": 0.0, "prior_100": 1.0},
                          "swap": {"base": "teleop_default", "source": "right_sim", "intervention": SWAP,
                                   "control": CONTROL, "reverse": REVERSE, "reverse_control": REVERSE_CONTROL}}}
    (tmp_path / "study.json").write_text(json.dumps(study))
    out = report(run, tmp_path / "study.json", tmp_path / "report.html")
    section = out["sections"]["controls"]
    verdicts = {r["policy"]: {i: f["verdict"] for i, f in r["findings"].items()} for r in section["controls"]}
    assert [r["policy"] for r in section["controls"]] == ["ctl_r35", "ctl_apple", "prior_000", "prior_100"]
    assert verdicts["ctl_r35"] == {"swap_intervention": "supported", "swap_reverse": "supported",
                                   "swap_contrast": "supported"}
    assert set(verdicts["ctl_apple"].values()) == {"not_testable"}  # no right hand at the base: nothing to remove
    assert verdicts["prior_100"]["swap_intervention"] != "supported"
    rates = {r["policy"]: (r["base_rate"]["k"], r["base_rate"]["n"]) for r in section["controls"]}
    assert rates == {"ctl_r35": (12, 12), "ctl_apple": (0, 12), "prior_000": (0, 12), "prior_100": (12, 12)}
    assert "cannot see a learned prior here" in section["dose_response_conclusion"]
    assert "Training did plant it" in section["dose_response_conclusion"]  # by the early mode, 12/12
    early = {r["policy"]: {arm: (v["k"], v["n"]) for arm, v in r["early_right_mode"].items()}
             for r in section["controls"]}
    assert early["ctl_r35"] == {"base": (12, 12), "swap": (0, 12), "control": (12, 12), "source": (0, 12),
                                "reverse": (12, 12)}
    assert early["prior_100"]["swap"] == (12, 12)
    page = (tmp_path / "report.html").read_text()
    assert "Learned prior: dose–response" in page and "Controls, not findings" in page
    # Controls never enter the study's findings: every subject there is the A-group policy's.
    subjects = [f["subject"] for fs in findings_by_id(out).values() for f in fs if f["subject"]]
    assert subjects and not [s for s in subjects if any(p in s for p in ("ctl_", "prior_"))]


def test_the_trainings_can_go_to_the_demos_side_by_side_runner(tmp_path):
    study, ran, batches = _study(tmp_path), [], []
    study.run(lambda name, args: ran.append(name), batches.append)
    assert [[name for name, _ in batch] for batch in batches] == [[f"train_{prior_policy(p)}"
                                                                   for p in (0.0, 0.25, 0.5, 1.0)]]
    assert not [name for name in ran if name.startswith("train_")] and ran[-1] == "eval_controls_learned"


def test_a_control_the_runs_lack_is_named(tmp_path):
    from typer.testing import CliRunner

    from handprior.cli import _register, app

    _register()
    run = _write_controls_store(tmp_path)
    study = {"controls": {"learned_prior": {"prior_050": 0.5},
                          "swap": {"base": "teleop_default", "intervention": SWAP}}}
    (tmp_path / "study.json").write_text(json.dumps(study))
    result = CliRunner().invoke(app, ["report", str(run), "--study", str(tmp_path / "study.json"), "--out",
                                      str(tmp_path / "r.html")])
    assert result.exit_code == 1 and "controls.learned_prior.prior_050 names policy 'prior_050'" in result.output


def test_the_early_modes_follow_the_labels_order_not_the_files(tmp_path):
    """The report's labels are in compute_metrics' canonical order (policy first); episode files list ``ctl_a_…``
    before ``ctl_teleop…``, the canonical order ``ctl`` before ``ctl_a``: each policy must keep its own modes."""
    store = HandWrittenStore(tmp_path / "run", np.random.default_rng(2))
    for policy, hand in (("ctl", "right"), ("ctl_a", "left")):
        for condition in ("none", SWAP):
            for k in range(6):
                store.episode(policy, "teleop_default", condition, "left", k, True, hand, hand_mode=hand)
    study = {"controls": {"scripted": {"ctl": "right", "ctl_a": "left"},
                          "swap": {"base": "teleop_default", "intervention": SWAP}}}
    (tmp_path / "study.json").write_text(json.dumps(study))
    out = report(tmp_path / "run", tmp_path / "study.json", tmp_path / "report.html")
    early = {r["policy"]: r["early_right_mode"]["base"]["k"] for r in out["sections"]["controls"]["controls"]}
    assert early == {"ctl": 6, "ctl_a": 0}


def test_an_infeasible_swap_skips_the_controls_once(tmp_path):
    from handprior.demo_steps import DemoStepFailed

    study, ran = _study(tmp_path), []

    def step(name, args):
        ran.append(name)
        if name == "controls_swap_poses":
            raise DemoStepFailed("no feasible swap")

    assert study.run(step) is None and ran == ["controls_swap_poses"]
    assert study.run(step) is None and ran == ["controls_swap_poses"]  # a resume does not try again
    assert study.study_entry() is None and study.report_runs() == []
