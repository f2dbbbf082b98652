"""``handprior.training`` and ``handprior train`` on tiny datasets written here with ``DatasetWriter``."""

from __future__ import annotations

import copy
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.data.mixture import DatasetEntry, MixtureSampler, parse_dataset_args
from handprior.data.writer import DEFAULT_TASK, DatasetWriter
from handprior.embodiment import DOF
from handprior.numerics import (
    NUMERICS_FILE, PRECISIONS, checkpoint_numerics, choose_precision, current_numerics, parse_numerics,
)
from handprior.policies.builtin import (
    MIXTURE_FILE,
    WEIGHTS_FILE,
    BuiltinModel,
    load_checkpoint,
)
from handprior.policies.builtin_config import BuiltinConfig
from handprior.training.data import (
    BatchMaker,
    fit_normalization,
    load_dataset,
    random_shift,
)
from handprior.training.step import ShardedStep, shard_bounds
from handprior.training.train_config import TrainConfig
from handprior.training.trainer import (
    TRAINING_STATE_FILE,
    SettingsMismatch,
    load_mixture,
    train,
)

IMAGE = 32
LENGTHS = (12, 9, 15)


def write_dataset(
    root: Path, cameras: str = "high,wrist", lengths=LENGTHS, seed: int = 0, task: str = DEFAULT_TASK
) -> Path:
    """Episodes whose state/action ramp and whose cameras show moving coloured squares (wrists differ)."""
    rng = np.random.default_rng(seed)
    with DatasetWriter(root, fps=20.0, cameras=cameras, image_size=(IMAGE, IMAGE), task=task) as writer:
        for k, n in enumerate(lengths):
            base = rng.normal(0.0, 0.3, DOF)
            states = (base + np.linspace(0, 1, n)[:, None] * rng.normal(0, 0.2, DOF)).astype(np.float32)
            actions = states + 0.05
            images = {}
            for c, camera in enumerate(writer.spec.cameras):
                frames = np.full((n, IMAGE, IMAGE, 3), 40 * c, np.uint8)
                for t in range(n):
                    y = (2 * t + 5 * c) % (IMAGE - 8)
                    frames[t, y : y + 8, 4 : 12 + 4 * c] = (200, 60 + 50 * c, 30)
                images[camera] = frames
            meta = dict(policy="expert", pose=f"p{k}", pose_values=states[0].tolist(), apple_location="left",
                        success=True, hand="left", seed=k)
            writer.add_episode(states, actions, images, meta)
    return root


@pytest.fixture(scope="module")
def wrist_dataset(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("data") / "wrist")


@pytest.fixture(scope="module")
def high_dataset(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("data") / "high", cameras="high", lengths=(10, 11), seed=1)


POLICY_FIELDS = {f.name for f in dataclasses.fields(BuiltinConfig)}


def config(out: Path, *specs: str, **overrides) -> TrainConfig:
    """A tiny run; ``overrides`` may name TrainConfig's fields and its policy's (``chunk=…``)."""
    settings = dict(steps=6, batch_size=8, chunk=4, steps_per_query=2, image_size=IMAGE, checkpoint_every=100,
                    threads=1, seed=3)
    settings.update(overrides)
    policy = BuiltinConfig(**{k: settings.pop(k) for k in POLICY_FIELDS & set(settings)})
    return TrainConfig(datasets=tuple(parse_dataset_args(specs)), out=out, policy=policy, **settings)


def weights(out: Path) -> dict[str, torch.Tensor]:
    return load_file(str(out / WEIGHTS_FILE))


def test_loaded_dataset_keeps_frames_and_formats(wrist_dataset: Path) -> None:
    w = load_dataset(DatasetEntry(wrist_dataset, "W", True), IMAGE)
    assert w.episode_lengths == list(LENGTHS) and w.states.shape == (sum(LENGTHS), DOF)
    assert sorted(w.images) == ["cam_high", "cam_left_wrist", "cam_right_wrist"]
    assert w.images["cam_high"].shape == (sum(LENGTHS), IMAGE, IMAGE, 3)
    z = load_dataset(DatasetEntry(wrist_dataset, "Z", True), 16)  # Z loads no wrist video; resized to 16 px
    assert list(z.images) == ["cam_high"] and z.images["cam_high"].shape[1:] == (16, 16, 3)


def test_batch_chunks_pad_with_the_last_action_and_zero_missing_cameras(wrist_dataset: Path) -> None:
    data = load_dataset(DatasetEntry(wrist_dataset, "Z", True), IMAGE)
    norm = fit_normalization([data])
    maker = BatchMaker([data], ("cam_high", "cam_left_wrist", "cam_right_wrist"), 5, norm, IMAGE, shift=0)
    first_len = LENGTHS[0]
    draws = np.array([[0, 0, first_len - 2], [0, 1, 0]])
    batch = maker.make(draws, np.random.default_rng(0))
    target = batch.target.numpy() * norm.action_std + norm.action_mean
    actions = data.actions
    np.testing.assert_allclose(target[0], actions[[10, 11, 11, 11, 11]], atol=1e-5)  # padded at the end
    np.testing.assert_allclose(target[1], actions[first_len : first_len + 5], atol=1e-5)
    state = batch.state.numpy()[1] * norm.state_std + norm.state_mean
    np.testing.assert_allclose(state, data.states[first_len], atol=1e-5)
    assert not batch.images["cam_left_wrist"].any() and batch.images["cam_high"].any()
    assert torch.equal(batch.images["cam_high"][1], torch.from_numpy(data.images["cam_high"][first_len]))


def test_random_shift_moves_images_by_at_most_pad() -> None:
    image = np.zeros((1, 16, 16, 3), np.uint8)
    image[0, 8, 8] = 255
    seen = set()
    for seed in range(40):
        shifted = random_shift(image, 2, np.random.default_rng(seed))
        y, x = np.argwhere(shifted[0, :, :, 0] == 255)[0]
        seen.add((int(y) - 8, int(x) - 8))
    assert seen <= {(dy, dx) for dy in range(-2, 3) for dx in range(-2, 3)} and len(seen) > 10


def test_training_lowers_the_loss_and_writes_a_checkpoint(wrist_dataset: Path, tmp_path: Path) -> None:
    cfg = config(tmp_path / "ck", str(wrist_dataset), steps=40, lr=2e-3)
    datasets, mixture = load_mixture(cfg)
    result = train(cfg, datasets, mixture)
    assert np.mean(result.losses[-5:]) < 0.6 * np.mean(result.losses[:5])
    assert result.samples_per_second > 0 and result.steps == 40
    names = {p.name for p in (tmp_path / "ck").iterdir()}
    assert names == {"model.safetensors", "config.json", "normalization.json", "mixture.json", NUMERICS_FILE,
                     TRAINING_STATE_FILE}
    numerics = parse_numerics(checkpoint_numerics(tmp_path / "ck"))  # which numerics made these weights
    assert numerics == current_numerics(choose_precision(cfg.precision))
    assert numerics.precision in PRECISIONS and numerics.precision_reason and numerics.torch_cpu_capability
    mixture_json = json.loads((tmp_path / "ck" / MIXTURE_FILE).read_text())
    assert mixture_json["datasets"][0]["camera_format"] == "W" and mixture_json["datasets"][0]["weight"] == 1.0
    assert mixture_json["cameras"] == ["cam_high", "cam_left_wrist", "cam_right_wrist"]


def test_resume_after_interruption_equals_uninterrupted(
    wrist_dataset: Path, high_dataset: Path, tmp_path: Path
) -> None:
    specs = (f"{wrist_dataset}:W", f"{high_dataset}:Z")
    whole = config(tmp_path / "whole", *specs, sim_ratio=0.6, checkpoint_every=2)
    datasets, mixture = load_mixture(whole)
    train(whole, datasets, mixture)
    part = config(tmp_path / "part", *specs, sim_ratio=0.6, checkpoint_every=2)
    first = train(part, datasets, mixture, stop_after=3)  # interrupted after step 3
    assert first.steps == 3
    resumed = train(part, *load_mixture(part))  # a new process would reload everything
    assert resumed.start_step == 3 and resumed.steps == 6
    a, b = weights(tmp_path / "whole"), weights(tmp_path / "part")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    other_seed = config(tmp_path / "seed", *specs, sim_ratio=0.6, seed=4)
    train(other_seed, datasets, mixture)
    c = weights(tmp_path / "seed")
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_resume_refuses_other_settings(wrist_dataset: Path, tmp_path: Path) -> None:
    cfg = config(tmp_path / "ck", str(wrist_dataset), steps=2)
    datasets, mixture = load_mixture(cfg)
    train(cfg, datasets, mixture)
    with pytest.raises(SettingsMismatch, match="chunk"):
        changed = config(tmp_path / "ck", str(wrist_dataset), steps=2, chunk=6)
        train(changed, *load_mixture(changed))


def test_mixture_sampler_fast_forward_matches_one_stream() -> None:
    # resume relies on this: skipping n draws and drawing on equals drawing everything at once
    lengths, weights_ = [[5, 7], [3]], [0.7, 0.3]
    whole = MixtureSampler(lengths, weights_, 9).draw(50)
    part = MixtureSampler(lengths, weights_, 9)
    part.draw(32)
    assert np.array_equal(part.draw(18), whole[32:])


def test_camera_formats_decide_the_model_cameras(wrist_dataset: Path, high_dataset: Path, tmp_path: Path) -> None:
    for spec, cameras, zero_ok in (
        (f"{wrist_dataset}:H", ["cam_high"], False),
        (f"{wrist_dataset}:W", ["cam_high", "cam_left_wrist", "cam_right_wrist"], False),
        (f"{high_dataset}:Z", ["cam_high", "cam_left_wrist", "cam_right_wrist"], True),
    ):
        out = tmp_path / spec.rsplit(":", 1)[1]
        cfg = config(out, spec, steps=1)
        train(cfg, *load_mixture(cfg))
        model, _, _ = load_checkpoint(out)
        assert list(model.config.cameras) == cameras and model.config.zero_wrist_ok is zero_ok


def _cli(args: list[str]):
    _register()
    return CliRunner().invoke(app, args, env={"COLUMNS": "200"})


def test_cli_help() -> None:
    result = _cli(["train", "--help"])
    assert result.exit_code == 0
    for flag in ("--dataset", "--sim-ratio", "--out", "--steps", "--batch-size", "--lr", "--chunk", "--image-size",
                 "--seed", "--threads", "--checkpoint-every", "--device"):
        assert flag in result.output


def test_cli_tiny_run_resumes_and_reports(wrist_dataset: Path, high_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "ck"
    argv = [sys.executable, "-m", "handprior", "train", "--dataset", f"{wrist_dataset}:W", "--dataset",
            f"{high_dataset}:Z", "--sim-ratio", "0.5", "--out", str(out), "--steps", "3", "--batch-size", "4",
            "--chunk", "4", "--steps-per-query", "2", "--image-size", str(IMAGE), "--threads", "1"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"checkpoint: {out}" in done.stdout
    assert "50.00%" in done.stderr and "target-task share" in done.stderr  # the effective mixture weights
    choice = choose_precision()
    assert f"precision {choice.precision}: {choice.reason}" in done.stderr  # which numerics, and why
    again = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and "complete" in again.stderr
    bad = _cli(["train", "--dataset", f"{high_dataset}:W", "--out", str(tmp_path / "x"), "--steps", "1"])
    assert bad.exit_code == 1 and "wrist" in bad.output
    changed = _cli([*argv[3:], "--chunk", "6"])  # the last --chunk wins
    assert changed.exit_code == 1 and "chunk" in changed.output
    for flags, message in (
        (["--image-size", "40"], "multiple of 16"),
        (["--steps-per-query", "9", "--chunk", "8"], "steps_per_query"),
        (["--device", "tpu"], "cpu or cuda"),
    ):
        refused = _cli(["train", "--dataset", str(wrist_dataset), "--out", str(tmp_path / "y"), *flags])
        assert refused.exit_code == 1 and message in refused.output and not (tmp_path / "y").exists()


def test_two_workers_give_the_one_worker_gradient(wrist_dataset: Path, high_dataset: Path) -> None:
    cfg = config(Path("unused"), f"{wrist_dataset}:W", f"{high_dataset}:Z")
    datasets, _ = load_mixture(cfg)
    maker = BatchMaker(datasets, cfg.model_config().cameras, cfg.policy.chunk, fit_normalization(datasets), IMAGE, 2)
    # Two steps: the second reuses the worker's shared input buffers, so it must see the second batch.
    batches = [maker.make(np.array([[d, 0, t] for d in (0, 1) for t in frames]), np.random.default_rng(0))
               for frames in (range(5), range(5, 10))]
    torch.manual_seed(0)
    model = BuiltinModel(cfg.model_config())
    twin = copy.deepcopy(model)
    runs = []
    for net, workers in ((model, 1), (twin, 2)):
        with ShardedStep(net, workers, "fp32") as step:
            runs.append([(step(batch), {n: p.grad.clone() for n, p in net.named_parameters()}) for batch in batches])
    for (loss1, g1), (loss2, g2) in zip(*runs):
        assert loss1 == pytest.approx(loss2, rel=1e-5)
        for name in g1:
            torch.testing.assert_close(g1[name], g2[name], rtol=1e-4, atol=1e-6, msg=name)
    assert runs[0][0][0] != pytest.approx(runs[0][1][0], rel=1e-3), "the two batches differ"
    assert shard_bounds(10, 2) == [(0, 5), (5, 10)] and shard_bounds(3, 4) == [(0, 1), (1, 2), (2, 3)]


def test_a_dead_gradient_worker_stops_the_step_naming_it(wrist_dataset: Path) -> None:
    cfg = config(Path("unused"), str(wrist_dataset))
    datasets, _ = load_mixture(cfg)
    maker = BatchMaker(datasets, cfg.model_config().cameras, cfg.policy.chunk, fit_normalization(datasets), IMAGE, 2)
    batch = maker.make(np.array([[0, 0, t] for t in range(6)]), np.random.default_rng(0))
    with ShardedStep(BuiltinModel(cfg.model_config()), 2, "fp32") as step:
        step(batch)
        worker = step._processes[0].process
        worker.kill()
        worker.join()
        with pytest.raises(RuntimeError, match=r"training worker 1 died \(exit code -9\).*resume"):
            step(batch)


def run_saved_before(setting: str, cfg: TrainConfig) -> None:
    """Train ``cfg`` and remove ``setting`` from its saved state, as a run saved before the setting existed."""
    train(cfg, *load_mixture(cfg))
    state = torch.load(cfg.out / TRAINING_STATE_FILE, weights_only=True)
    del state["settings"][setting]
    torch.save(state, cfg.out / TRAINING_STATE_FILE)


def test_precision_is_a_setting_old_runs_resume_as_fp32(wrist_dataset: Path, tmp_path: Path) -> None:
    run_saved_before("precision", config(tmp_path / "ck", str(wrist_dataset), steps=2, precision="fp32"))
    resumed = config(tmp_path / "ck", str(wrist_dataset), steps=3, precision="fp32")
    assert train(resumed, *load_mixture(resumed)).start_step == 2
    with pytest.raises(SettingsMismatch, match="precision"):
        other = config(tmp_path / "ck", str(wrist_dataset), steps=4, precision="bf16")
        train(other, *load_mixture(other))
    with pytest.raises(ValueError, match="precision"):
        config(tmp_path / "x", str(wrist_dataset), precision="fp16")


def test_two_instructions_make_a_task_conditioned_checkpoint(wrist_dataset: Path, tmp_path: Path) -> None:
    pushing = write_dataset(tmp_path / "push", cameras="high", lengths=(10, 11), seed=1, task="Push the block.")
    cfg = config(tmp_path / "ck", str(wrist_dataset), f"{pushing}:Z", steps=3)
    datasets, mixture = load_mixture(cfg)
    assert datasets[1].instructions == ("Push the block.",) and len(datasets[1].frame_instruction) == 21
    train(cfg, datasets, mixture)
    model, _, _ = load_checkpoint(tmp_path / "ck")
    assert set(model.config.instructions) == {DEFAULT_TASK, "Push the block."}
    assert "push" in model.config.vocabulary and hasattr(model, "task_embedding")
    single = config(tmp_path / "one", str(wrist_dataset), steps=1)  # one instruction: not conditioned
    train(single, *load_mixture(single))
    assert not load_checkpoint(tmp_path / "one")[0].config.task_conditioned


def _groups(root: Path, wrist_dataset: Path, high_dataset: Path) -> Path:
    """A groups directory: P_sim is a dataset, P_real a link to one, 7-task a directory of one dataset of each of
    the seven pick tasks (a group must hold its tasks, each once)."""
    from handprior.sim.tasks import TASKS, task_names

    (root / "7-task").mkdir(parents=True)
    (root / "P_sim").symlink_to(wrist_dataset)
    (root / "P_real").symlink_to(high_dataset)
    for k, name in enumerate(task_names("pick", auxiliary=True)):
        write_dataset(root / "7-task" / name, cameras="high", lengths=(8,), seed=5 + k, task=TASKS[name].instruction)
    return root


def test_table_ii_configurations_train_by_name(wrist_dataset: Path, high_dataset: Path, tmp_path: Path) -> None:
    groups = _groups(tmp_path / "groups", wrist_dataset, high_dataset)
    common = ["--steps", "2", "--batch-size", "4", "--chunk", "4", "--steps-per-query", "2",
              "--image-size", str(IMAGE), "--threads", "1"]
    result = _cli(["train", "--config", "e", "--groups", str(groups), "--out", str(tmp_path / "E"), *common])
    assert result.exit_code == 0, result.output
    mixture = json.loads((tmp_path / "E" / MIXTURE_FILE).read_text())
    assert mixture["configuration"]["name"] == "E" and mixture["sim_ratio"] == 0.455
    assert mixture["target_share"] == pytest.approx(0.455)
    frames = [d["frames"] for d in mixture["datasets"]]
    assert mixture["natural_target_share"] == pytest.approx(frames[0] / sum(frames))
    seven = sorted(p.name for p in (groups / "7-task").iterdir())
    assert [(Path(d["path"]).name, d["camera_format"], d["target_task"]) for d in mixture["datasets"]] == [
        ("P_sim", "W", True), *((name, "Z", False) for name in seven)]
    assert len(load_checkpoint(tmp_path / "E")[0].config.instructions) == 8
    study = tmp_path / "study.json"
    study.write_text(json.dumps({"P_sim": str(wrist_dataset), "P_real": [str(high_dataset)]}))
    result = _cli(["train", "--config", "C1", "--groups", str(study), "--out", str(tmp_path / "C1"), *common])
    assert result.exit_code == 0, result.output
    mixture = json.loads((tmp_path / "C1" / MIXTURE_FILE).read_text())
    assert mixture["mode"] == "natural" and mixture["target_share"] == mixture["natural_target_share"]
    assert [d["camera_format"] for d in mixture["datasets"]] == ["W", "Z"]
    for argv, code, message in (
        (["--config", "B3", "--groups", str(groups)], 1, "13-common"),
        (["--config", "F", "--groups", str(groups)], 1, "A1, A2, B1"),
        (["--config", "B2"], 2, "--groups"),
        (["--config", "B2", "--groups", str(groups), "--dataset", str(wrist_dataset)], 2, "--dataset"),
    ):
        refused = _cli(["train", *argv, "--out", str(tmp_path / "no"), *common])
        assert refused.exit_code == code and message in refused.output, refused.output


def test_configuration_table() -> None:
    from handprior.training.configs import CONFIGURATIONS, configuration

    assert list(CONFIGURATIONS) == ["A1", "A2", "B1", "B2", "B3", "C1", "C2", "D", "E"]
    assert configuration("c2").camera == "P_sim: W, 13-all: W / Z" and configuration("B3").camera == "H"
    assert [c.sim_ratio for c in CONFIGURATIONS.values()].count(0.455) == 2
    assert configuration("D").training_data == "P_sim + 7-task"


def test_activation_is_a_setting_old_runs_and_checkpoints_are_gelu(wrist_dataset: Path, tmp_path: Path) -> None:
    run_saved_before("activation", config(tmp_path / "ck", str(wrist_dataset), steps=2, activation="gelu"))
    with pytest.raises(SettingsMismatch, match="activation = 'gelu', not 'relu'"):
        relu = config(tmp_path / "ck", str(wrist_dataset), steps=3)
        train(relu, *load_mixture(relu))
    resumed = config(tmp_path / "ck", str(wrist_dataset), steps=3, activation="gelu")
    assert train(resumed, *load_mixture(resumed)).start_step == 2
    saved = json.loads((tmp_path / "ck" / "config.json").read_text())
    assert saved["activation"] == "gelu"
    del saved["activation"]  # a checkpoint written before the field existed
    assert BuiltinConfig.from_json(saved).activation == "gelu"
    assert isinstance(BuiltinModel(BuiltinConfig.from_json(saved)).encoders["cam_high"].conv[2], torch.nn.GELU)
    assert isinstance(BuiltinModel(BuiltinConfig()).encoders["cam_high"].conv[2], torch.nn.ReLU)
    with pytest.raises(ValueError, match="activation"):
        config(tmp_path / "x", str(wrist_dataset), activation="tanh")
