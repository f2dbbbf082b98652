"""The built-in policy adapter: representations, camera formats, de-normalization, checkpoints, registry."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from test_train import IMAGE, config, write_dataset

from handprior.embodiment import DOF
from handprior.policies.base import RepresentationPolicy
from handprior.policies.builtin import (
    CONFIG_FILE,
    BuiltinModel,
    BuiltinPolicy,
    Normalization,
    load_checkpoint,
    resize_images,
    save_checkpoint,
)
from handprior.policies.builtin_config import BuiltinConfig
from handprior.policies.registry import make_policy, parse_policy_spec
from handprior.training.trainer import load_mixture, train

WRISTS = ("cam_left_wrist", "cam_right_wrist")
ALL = ("cam_high", *WRISTS)


def observation(seed: int = 0, size: int = IMAGE, cameras=ALL) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "agent_pos": rng.normal(0, 0.3, DOF).astype(np.float32),
        "pixels": {c: rng.integers(0, 256, (size, size, 3), dtype=np.uint8) for c in cameras},
        "task": "pick up the apple and place it on the plate",
    }


def zero_wrists(obs: dict) -> dict:
    pixels = {c: (np.zeros_like(x) if c in WRISTS else x) for c, x in obs["pixels"].items()}
    return {**obs, "pixels": pixels}


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> dict[str, Path]:
    """Checkpoints trained for a few steps on a tiny dataset: H, W and Z formats of the same data."""
    root = tmp_path_factory.mktemp("policy")
    data = write_dataset(root / "data")
    out = {}
    for fmt in ("H", "W", "Z"):
        cfg = config(root / fmt, f"{data}:{fmt}", steps=3)
        train(cfg, *load_mixture(cfg))
        out[fmt] = root / fmt
    return out


def random_policy(tmp_path: Path, **overrides) -> BuiltinPolicy:
    torch.manual_seed(0)
    settings = dict(cameras=ALL, image_size=IMAGE, chunk=4, steps_per_query=2)
    settings.update(overrides)
    rng = np.random.default_rng(1)
    mean, std = (lambda: rng.normal(0, 0.2, DOF)), (lambda: rng.uniform(0.1, 1, DOF))
    norm = Normalization(mean(), std(), mean(), std())
    save_checkpoint(tmp_path, BuiltinModel(BuiltinConfig(**settings)), norm, {"datasets": []})
    return BuiltinPolicy.load(tmp_path)


def test_representations_have_the_documented_shapes(trained) -> None:
    for fmt, n_cameras in (("H", 1), ("W", 3), ("Z", 3)):
        policy = BuiltinPolicy.load(trained[fmt])
        cfg = policy.config
        reps = policy.representations(observation())
        assert {k: v.shape for k, v in reps.items()} == {
            "visual": (n_cameras * cfg.visual_dim,),
            "token": (cfg.token_dim,),
            "action": (cfg.chunk * DOF,),
            "action_delta": (cfg.chunk * DOF,),
        }
        assert all(v.dtype == np.float32 and np.all(np.isfinite(v)) for v in reps.values())


def test_zeroing_wrists_changes_w_features_but_not_h(trained) -> None:
    obs = observation(3)
    w = BuiltinPolicy.load(trained["W"])
    full, masked = w.representations(obs), w.representations(zero_wrists(obs))
    d = w.config.visual_dim
    np.testing.assert_array_equal(full["visual"][:d], masked["visual"][:d])  # the head camera's part
    assert np.abs(full["visual"][d:] - masked["visual"][d:]).max() > 1e-3
    assert not np.array_equal(full["action"], masked["action"])
    h = BuiltinPolicy.load(trained["H"])
    full, masked = h.representations(obs), h.representations(zero_wrists(obs))
    assert all(np.array_equal(full[k], masked[k]) for k in full)


def test_representations_many_is_one_pass_equal_to_one_call_each(trained, tmp_path: Path) -> None:
    w = BuiltinPolicy.load(trained["W"])
    obs = observation(5)
    batch = [obs, zero_wrists(obs), observation(6)]
    many = w.representations_many(batch)
    for one, reps in zip(batch, many, strict=True):
        single = w.representations(one)
        assert reps.keys() == single.keys()
        for name in reps:  # a batched pass differs from a single one only in the last float bits
            np.testing.assert_allclose(reps[name], single[name], rtol=0, atol=1e-5)
    again = w.representations_many([obs, zero_wrists(obs), observation(6)])
    assert all(np.array_equal(a[k], b[k]) for a, b in zip(many, again) for k in a)  # deterministic
    instructions = ("pick up the apple and place it on the plate", "push the red block")
    conditioned = random_policy(
        tmp_path, vocabulary=tuple(sorted({w for t in instructions for w in t.split()})), instructions=instructions
    )
    torch.nn.init.normal_(conditioned.model.task_embedding.weight)
    mixed = [{**obs, "task": instructions[0]}, {**obs, "task": instructions[1]}]  # ids of different lengths
    for one, reps in zip(mixed, conditioned.representations_many(mixed), strict=True):
        np.testing.assert_allclose(reps["token"], conditioned.representations(one)["token"], rtol=0, atol=1e-5)


def test_camera_requirements_per_format(trained) -> None:
    head_only = observation(4, cameras=("cam_high",))
    h = BuiltinPolicy.load(trained["H"])
    assert h.cameras == ("cam_high",) and h.act(head_only).shape == (2, DOF)
    z = BuiltinPolicy.load(trained["Z"])  # missing wrists are zero-filled: same as explicit zeros
    zeros = {c: np.zeros((IMAGE, IMAGE, 3), np.uint8) for c in WRISTS}
    explicit = {**head_only, "pixels": {**head_only["pixels"], **zeros}}
    np.testing.assert_array_equal(z.representations(head_only)["token"], z.representations(explicit)["token"])
    w = BuiltinPolicy.load(trained["W"])
    with pytest.raises(ValueError, match="cam_left_wrist"):
        w.act(head_only)
    with pytest.raises(ValueError, match="cam_high"):
        z.act({**head_only, "pixels": {}})


def test_act_denormalizes_the_predicted_chunk(tmp_path: Path) -> None:
    policy = random_policy(tmp_path, chunk=4, steps_per_query=3)
    normalized = torch.linspace(-2, 2, 4 * DOF)
    last = policy.model.head[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(normalized)
    n = policy.normalization
    expected = normalized.numpy().reshape(4, DOF) * n.action_std + n.action_mean
    obs = observation(5)
    np.testing.assert_allclose(policy.act(obs), expected[:3], rtol=1e-5, atol=1e-5)
    reps = policy.representations(obs)
    np.testing.assert_allclose(reps["action"], expected.reshape(-1), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(reps["action_delta"], (expected - obs["agent_pos"]).reshape(-1), rtol=1e-5, atol=1e-5)


def test_state_is_normalized_before_the_model(tmp_path: Path) -> None:
    policy = random_policy(tmp_path)
    seen = []
    policy.model.state_token.register_forward_hook(lambda module, args, output: seen.append(args[0].clone()))
    obs = observation(6)
    policy.act(obs)
    n = policy.normalization
    expected = (obs["agent_pos"] - n.state_mean) / n.state_std
    np.testing.assert_allclose(seen[0][0].numpy(), expected, rtol=1e-5, atol=1e-5)


def test_temporal_ensemble_averages_overlapping_rows(tmp_path: Path) -> None:
    policy = random_policy(tmp_path, chunk=4, steps_per_query=2, temporal_ensemble=True)
    first, second = observation(7), observation(8)
    chunk1 = policy.representations(first)["action"].reshape(4, DOF)
    chunk2 = policy.representations(second)["action"].reshape(4, DOF)
    np.testing.assert_allclose(policy.act(first), chunk1[:2], atol=1e-6)
    np.testing.assert_allclose(policy.act(second), 0.5 * (chunk2[:2] + chunk1[2:4]), atol=1e-6)
    policy.reset()
    np.testing.assert_allclose(policy.act(second), chunk2[:2], atol=1e-6)


def test_representations_do_not_change_the_policy_state(tmp_path: Path) -> None:
    a = random_policy(tmp_path / "a", temporal_ensemble=True)
    b = random_policy(tmp_path / "b", temporal_ensemble=True)
    obs1, obs2 = observation(9), observation(10)
    a.act(obs1)
    b.act(obs1)
    b.representations(zero_wrists(obs2))
    np.testing.assert_array_equal(a.act(obs2), b.act(obs2))


def test_images_of_another_size_are_resized(tmp_path: Path) -> None:
    policy = random_policy(tmp_path)
    big = observation(11, size=2 * IMAGE)
    resized = {c: resize_images(torch.from_numpy(x)[None], IMAGE)[0].numpy() for c, x in big["pixels"].items()}
    small = {**big, "pixels": resized}
    np.testing.assert_array_equal(policy.act(big), policy.act(small))
    with pytest.raises(ValueError, match="uint8"):
        policy.act({**big, "pixels": {c: x.astype(np.float32) for c, x in big["pixels"].items()}})


def test_checkpoint_round_trip(trained, tmp_path: Path) -> None:
    model, norm, mixture = load_checkpoint(trained["W"])
    save_checkpoint(tmp_path, model, norm, mixture)
    again, norm2, mixture2 = load_checkpoint(tmp_path)
    assert again.config == model.config and mixture2 == mixture
    np.testing.assert_array_equal(norm2.action_std, norm.action_std)
    obs = observation(12)
    np.testing.assert_array_equal(BuiltinPolicy(model, norm).act(obs), BuiltinPolicy(again, norm2).act(obs))
    cfg = json.loads((tmp_path / CONFIG_FILE).read_text())
    assert cfg["cameras"] == list(ALL) and cfg["image_size"] == IMAGE and cfg["steps_per_query"] == 2


def test_bad_checkpoints_are_refused(trained, tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="config.json"):
        load_checkpoint(tmp_path)
    model, norm, mixture = load_checkpoint(trained["H"])
    save_checkpoint(tmp_path, model, norm, mixture)
    cfg = json.loads((tmp_path / CONFIG_FILE).read_text())
    (tmp_path / CONFIG_FILE).write_text(json.dumps({**cfg, "token_dim": 64}))
    with pytest.raises(ValueError, match="do not match"):
        load_checkpoint(tmp_path)


def test_registry_builds_it(trained) -> None:
    spec = parse_policy_spec(f"builtin:{trained['W']}")
    policy = make_policy(spec, seed=0)
    assert isinstance(policy, BuiltinPolicy) and isinstance(policy, RepresentationPolicy)
    assert spec.name == "W" and policy.image_size == (IMAGE, IMAGE) and policy.steps_per_query == 2


def test_the_runs_steps_per_query_sets_the_rows_returned(trained) -> None:
    policy = make_policy(parse_policy_spec(f"builtin:{trained['W']}"), chunk=4)
    assert policy.steps_per_query == 4 and policy.act(observation()).shape == (4, DOF)
    with pytest.raises(ValueError, match="steps_per_query"):
        make_policy(parse_policy_spec(f"builtin:{trained['W']}"), chunk=5)  # the checkpoint predicts 4 rows


def test_checkpoints_without_task_conditioning_still_load(trained, tmp_path: Path) -> None:
    model, norm, mixture = load_checkpoint(trained["W"])
    save_checkpoint(tmp_path, model, norm, mixture)
    cfg = json.loads((tmp_path / CONFIG_FILE).read_text())
    old = {k: v for k, v in cfg.items() if k not in ("vocabulary", "instructions")}  # written before they existed
    (tmp_path / CONFIG_FILE).write_text(json.dumps(old))
    policy = BuiltinPolicy.load(tmp_path)
    assert not policy.config.task_conditioned
    obs = observation(13)
    without_task = {k: v for k, v in obs.items() if k != "task"}
    np.testing.assert_array_equal(policy.act(obs), BuiltinPolicy(model, norm).act(without_task))
    np.testing.assert_array_equal(policy.act({**obs, "task": "anything at all"}), policy.act(obs))


def test_the_instruction_conditions_the_task_conditioned_policy(tmp_path: Path) -> None:
    instructions = ("pick up the apple and place it on the plate", "push the red block to the mark")
    policy = random_policy(
        tmp_path, vocabulary=tuple(sorted({w for t in instructions for w in t.split()})), instructions=instructions
    )
    torch.nn.init.normal_(policy.model.task_embedding.weight)  # untrained ids would otherwise barely differ
    obs = observation(14)
    apple, block = (policy.act({**obs, "task": t}) for t in instructions)
    assert not np.allclose(apple, block)
    reps = policy.representations({**obs, "task": "Push the RED block, to the mark!"})  # same words
    assert {k: v.shape for k, v in reps.items()} == {"visual": (3 * 128,), "token": (128,), "action": (4 * DOF,),
                                                    "action_delta": (4 * DOF,)}
    np.testing.assert_allclose(reps["action"], policy.representations({**obs, "task": instructions[1]})["action"])
    with pytest.raises(ValueError, match="unknown word.*drawer.*knows the instructions: pick up"):
        policy.act({**obs, "task": "open the drawer"})
    with pytest.raises(ValueError, match="needs 'task'"):
        policy.act({k: v for k, v in obs.items() if k != "task"})
    with pytest.raises(ValueError, match="sorted"):
        BuiltinConfig(vocabulary=("b", "a"))
