"""``handprior train --seeds K``: K seeds trained as one ensemble equal K single runs (tiny datasets of
``test_train``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from handprior.numerics import NUMERICS_FILE
from handprior.policies.builtin import CONFIG_FILE, MIXTURE_FILE, BuiltinPolicy
from handprior.policies.registry import make_policy, parse_policy_spec
from handprior.training.trainer import TRAINING_STATE_FILE, SettingsMismatch, load_mixture, train
from test_train import _cli, config, weights, write_dataset

MEMBER_TOLERANCE = dict(rtol=1e-4, atol=1e-5)
"""Member s of an ensemble against the single run with seed s after a few steps: the same batches through the same
kernels, so the weights agree up to float rounding of the gradient sums (measured 23 Dec: bit-equal, fp32 and bf16,
one worker; not promised, as oneDNN may pick kernels by memory layout)."""


@pytest.fixture(scope="module")
def datasets(tmp_path_factory) -> tuple[str, ...]:
    """A W and a Z dataset of two instructions: the models are task-conditioned (the CLI test trains on the first
    alone: not conditioned)."""
    root = tmp_path_factory.mktemp("data")
    pushing = write_dataset(root / "high", cameras="high", seed=1, task="Push the block.")
    return (f"{write_dataset(root / 'wrist')}:W", f"{pushing}:Z")


def _state(out: Path) -> dict:
    return torch.load(out / TRAINING_STATE_FILE, weights_only=True)


def test_each_member_is_the_single_run_of_its_seed(datasets: tuple[str, ...], tmp_path: Path) -> None:
    ensemble = config(tmp_path / "ens", *datasets, steps=4, seeds=3, precision="fp32", sim_ratio=0.6)
    loaded = load_mixture(ensemble)
    result = train(ensemble, *loaded)
    assert [m.out for m in result.members] == [tmp_path / "ens" / f"seed{s}" for s in (3, 4, 5)]
    assert sorted(p.name for p in (tmp_path / "ens").iterdir()) == ["seed3", "seed4", "seed5", TRAINING_STATE_FILE]
    members = [weights(m.out) for m in result.members]
    for seed, member, member_result in zip((3, 4, 5), members, result.members):
        single = config(tmp_path / f"single{seed}", *datasets, steps=4, seed=seed, precision="fp32", sim_ratio=0.6)
        alone = train(single, *loaded)
        assert member_result.losses == pytest.approx(alone.losses, rel=1e-5)
        reference = weights(single.out)
        assert member.keys() == reference.keys()
        for name in member:
            torch.testing.assert_close(member[name], reference[name], **MEMBER_TOLERANCE, msg=name)
        # the same checkpoint format: the same files, config, mixture, numerics and (but for out) training state
        assert {p.name for p in member_result.out.iterdir()} == {p.name for p in single.out.iterdir()}
        for name in (CONFIG_FILE, MIXTURE_FILE, NUMERICS_FILE):
            assert json.loads((member_result.out / name).read_text()) == json.loads((single.out / name).read_text())
        saved, expected = _state(member_result.out), _state(single.out)
        assert saved["settings"] == {**expected["settings"], "out": str(member_result.out)}
        assert saved["step"] == 4 and saved["optimizer"]["param_groups"] == expected["optimizer"]["param_groups"]
        loaded_member = BuiltinPolicy.load(member_result.out).config
        assert loaded_member == BuiltinPolicy.load(single.out).config and loaded_member.task_conditioned
    assert result.losses == pytest.approx([sum(x) / 3 for x in zip(*(m.losses for m in result.members))])
    for a, b in ((0, 1), (1, 2)):  # own initialisation and data: the members differ
        assert not torch.allclose(members[a]["head.2.weight"], members[b]["head.2.weight"], atol=1e-3)
        assert result.members[a].losses[0] != pytest.approx(result.members[b].losses[0], rel=1e-3)


def test_an_interrupted_ensemble_resumes_to_the_same_weights(datasets: tuple[str, ...], tmp_path: Path) -> None:
    settings = dict(seeds=2, checkpoint_every=2, threads=2)  # two gradient workers: each replica is an ensemble
    whole = config(tmp_path / "whole", *datasets, **settings)
    loaded = load_mixture(whole)
    train(whole, *loaded)
    part = config(tmp_path / "part", *datasets, **settings)
    assert train(part, *loaded, stop_after=3).steps == 3
    assert _state(tmp_path / "part")["step"] == 3 and _state(tmp_path / "part" / "seed4")["step"] == 3
    resumed = train(part, *load_mixture(part))
    assert resumed.start_step == 3 and resumed.steps == 6
    for seed in (3, 4):
        a, b = weights(tmp_path / "whole" / f"seed{seed}"), weights(tmp_path / "part" / f"seed{seed}")
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    for overrides, setting in ((dict(seeds=3), "seeds"), (dict(seed=4), "seed"), (dict(seeds=1), "seeds"),
                               (dict(chunk=6), "chunk")):
        changed = config(tmp_path / "part", *datasets, **{**settings, **overrides, "steps": 8})
        with pytest.raises(SettingsMismatch, match=setting):
            train(changed, *loaded)
    # a member directory is a single run's: training it on alone continues from the ensemble's step
    member = config(tmp_path / "part" / "seed4", *datasets, seed=4, steps=7, threads=2)
    assert train(member, *loaded).start_step == 6
    # a new ensemble does not train over a member directory holding a run with other settings
    clash = config(tmp_path / "clash" / "seed3", *datasets, steps=2, chunk=6)
    train(clash, *loaded)
    with pytest.raises(SettingsMismatch, match="seed3.*chunk"):
        train(config(tmp_path / "clash", *datasets, seeds=2), *loaded)


def test_cli_seeds_writes_one_loadable_checkpoint_per_seed(datasets: tuple[str, ...], tmp_path: Path) -> None:
    out = tmp_path / "ck"
    args = ["train", "--dataset", datasets[0], "--out", str(out), "--steps", "2", "--batch-size", "4", "--chunk", "4",
            "--steps-per-query", "2", "--image-size", "32", "--threads", "1", "--seed", "7", "--seeds", "2"]
    result = _cli(args)
    assert result.exit_code == 0, result.output
    assert f"checkpoint: {out / 'seed7'}\ncheckpoint: {out / 'seed8'}" in result.output
    for seed in (7, 8):
        policy = make_policy(parse_policy_spec(f"builtin:{out / f'seed{seed}'}"))
        assert policy.steps_per_query == 2 and policy.mixture["datasets"][0]["weight"] == 1.0
    again = _cli(args)
    assert again.exit_code == 0 and "complete" in again.output and f"checkpoint: {out / 'seed8'}" in again.output
    refused = _cli([*args[:-1], "0"])
    assert refused.exit_code == 2 and "--seeds" in refused.output
