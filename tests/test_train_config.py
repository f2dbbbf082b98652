"""``TrainConfig`` nests the policy's ``BuiltinConfig``: both torch-free, one home for each default, and training
states saved before the nesting still resume."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch
from test_train import config, weights, write_dataset

from handprior.errors import HandpriorError
from handprior.policies.builtin import CNN_ACTIVATIONS
from handprior.policies.builtin_config import ACTIVATIONS, BuiltinConfig
from handprior.training.train_config import SETTINGS_BEFORE_THEY_EXISTED, TrainConfig
from handprior.training.trainer import TRAINING_STATE_FILE, SettingsMismatch, load_mixture, train

SAVED_BEFORE_THE_NESTING = ("datasets", "out", "sim_ratio", "steps", "batch_size", "lr", "chunk", "steps_per_query",
                            "temporal_ensemble", "image_size", "shift", "seed", "seeds", "checkpoint_every",
                            "threads", "device", "precision", "activation", "configuration")
"""The settings a training state held before TrainConfig nested BuiltinConfig (read from one that ``handprior
train`` wrote then)."""
NESTED_LATER = ("channels", "visual_dim", "token_dim", "layers", "heads")
"""Policy settings a training state records since TrainConfig nests BuiltinConfig."""


@pytest.fixture(scope="module")
def wrist_dataset(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("data") / "wrist")


def test_the_cli_and_both_configs_load_no_torch() -> None:
    code = ("import sys; import handprior.cli as cli; cli._register(); "
            "import handprior.training.train_config, handprior.policies.builtin_config; "
            "assert 'torch' not in sys.modules, 'torch loaded'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_every_activation_name_has_its_module() -> None:
    assert set(CNN_ACTIVATIONS) == set(ACTIVATIONS)
    with pytest.raises(HandpriorError, match="activation 'tanh': use one of relu, gelu"):
        BuiltinConfig(activation="tanh")


def test_the_datasets_decide_the_cameras_not_the_policy_setting(tmp_path: Path) -> None:
    with pytest.raises(HandpriorError, match=r"TrainConfig.policy.cameras: the datasets decide it"):
        TrainConfig(datasets=(), out=tmp_path, policy=BuiltinConfig(cameras=("cam_high", "cam_left_wrist")))


def test_the_layer_sizes_old_states_lack_are_the_defaults_they_ran_with() -> None:
    default = BuiltinConfig()
    assert {name: getattr(default, name) for name in NESTED_LATER} == {n: SETTINGS_BEFORE_THEY_EXISTED[n]
                                                                        for n in NESTED_LATER}


def test_a_state_saved_before_the_nesting_resumes_to_the_uninterrupted_weights(
    wrist_dataset: Path, tmp_path: Path
) -> None:
    whole = config(tmp_path / "whole", str(wrist_dataset), steps=3, precision="fp32")
    train(whole, *load_mixture(whole))
    part = config(tmp_path / "part", str(wrist_dataset), steps=3, precision="fp32")
    train(part, *load_mixture(part), stop_after=2)
    state = torch.load(part.out / TRAINING_STATE_FILE, weights_only=True)
    assert set(state["settings"]) == {*SAVED_BEFORE_THE_NESTING, *NESTED_LATER}  # flat: one name per setting
    assert state["settings"]["chunk"] == 4 and state["settings"]["heads"] == 4
    for name in NESTED_LATER:  # now it is a state written before TrainConfig nested the policy
        del state["settings"][name]
    torch.save(state, part.out / TRAINING_STATE_FILE)
    assert train(part, *load_mixture(part)).start_step == 2
    a, b = weights(whole.out), weights(part.out)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(SettingsMismatch, match="heads = 4, not 2"):
        other = config(tmp_path / "part", str(wrist_dataset), steps=4, precision="fp32", heads=2)
        train(other, *load_mixture(other))
