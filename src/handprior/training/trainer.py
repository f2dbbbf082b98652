"""The training loop of the built-in policy: seeded, checkpointed, resumable.

One run = one checkpoint directory. Every ``checkpoint_every`` steps (and at the end) the directory gets the
policy files of :func:`~handprior.policies.builtin.save_checkpoint` plus ``training_state.pt`` (the step, the
optimizer state and the run's settings). With ``seeds`` K > 1 the run trains K seeds together
(:mod:`handprior.training.ensemble`): each member's directory ``OUT/seed<s>`` is exactly the checkpoint of the single
run with that seed, and ``OUT/training_state.pt`` holds every member's state, the one the ensemble resumes from.

Running the same settings into the same directory again continues
from the last checkpoint; because the sampler stream depends only on the seed, the image shifts of step ``i``
on ``(seed, i)`` and the learning rate on ``i``, an interrupted and resumed run ends with the same weights as
an uninterrupted one.

Objective: L1 between the predicted and the demonstrated normalized action chunk. AdamW, linear warm-up then
cosine decay of the learning rate. A run's settings are a :class:`~handprior.training.train_config.TrainConfig`.
"""

from __future__ import annotations

import math
import pickle
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from handprior.errors import HandpriorError, InputError
from handprior import fileio
from handprior.data.mixture import MixtureSampler, effective_weights
from handprior.numerics import NUMERICS_FILE, Numerics, current_numerics
from handprior.policies.builtin import BuiltinModel, save_checkpoint
from handprior.policies.builtin_config import BuiltinConfig
from handprior.training.configs import configuration
from handprior.training.data import (
    BatchMaker,
    LoadedDataset,
    fit_normalization,
    frame_counts,
    load_dataset,
    mixture_instructions,
)
from handprior.training.ensemble import Ensemble, member_optimizer_state, seeded_model, stack_batches
from handprior.training.step import ShardedStep
from handprior.training.train_config import RESUMABLE_SETTINGS, SETTINGS_BEFORE_THEY_EXISTED, TrainConfig

TRAINING_STATE_FILE = "training_state.pt"
WARMUP_STEPS = 200
WEIGHT_DECAY = 1e-4


@dataclass
class TrainResult:
    """What a run did: ``start_step`` (0, or where it resumed), ``steps`` (the final step), ``seconds`` of
    optimization in this call, ``samples_per_second`` (of every member), ``final_loss`` (mean of the last 50
    steps), ``losses`` (per step; an ensemble's: its members' mean), ``mixture`` (the effective weights), ``out``
    and, for an ensemble, ``members``: each member's result."""

    out: Path
    start_step: int
    steps: int
    seconds: float
    samples_per_second: float
    final_loss: float
    mixture: dict
    losses: list[float] = field(default_factory=list)
    members: tuple[TrainResult, ...] = ()


class SettingsMismatch(HandpriorError, ValueError):
    """``out`` holds a run with other settings."""


def learning_rate(step: int, config: TrainConfig) -> float:
    """Linear warm-up over :data:`WARMUP_STEPS` (at most a tenth of the run), then cosine decay to 0 at
    ``config.steps``."""
    warm = min(1.0, (step + 1) / max(1, min(WARMUP_STEPS, config.steps // 10)))
    return config.lr * warm * 0.5 * (1.0 + math.cos(math.pi * step / config.steps))


def read_training_state(out: Path) -> dict | None:
    path = out / TRAINING_STATE_FILE
    if not path.is_file():
        return None
    try:
        state = torch.load(path, weights_only=True)
    except (RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
        raise InputError(f"{path}: cannot read the training state ({exc}); the checkpoint is damaged: train into "
                         "a new --out") from None
    if not isinstance(state, dict) or not isinstance(state.get("settings"), dict) or "step" not in state:
        raise InputError(f"{path}: not a handprior training state; train into a new --out")
    return state


def check_resumable(state: dict, config: TrainConfig) -> None:
    """Raise :class:`SettingsMismatch` naming the first setting that differs from the saved run."""
    saved, now = state["settings"], config.settings()
    for name, value in now.items():
        before = saved.get(name, SETTINGS_BEFORE_THEY_EXISTED.get(name))
        if name not in RESUMABLE_SETTINGS and before != value:
            raise SettingsMismatch(
                f"{config.out} holds a run with {name} = {before!r}, not {value!r}; use another --out "
                "or the same settings to resume"
            )
    if config.steps < state["step"]:
        raise SettingsMismatch(f"{config.out} is already at step {state['step']} > --steps {config.steps}")


def load_mixture(
    config: TrainConfig, on_episode: Callable[[], None] | None = None
) -> tuple[list[LoadedDataset], dict]:
    """The datasets in memory and the mixture report (:func:`effective_weights`)."""
    datasets = [load_dataset(entry, config.policy.image_size, on_episode) for entry in config.datasets]
    report = effective_weights(config.datasets, frame_counts(datasets), config.sim_ratio)
    return datasets, report


def check_members(config: TrainConfig) -> None:
    """A new ensemble run refuses a member directory holding a run with other settings (as resuming it would)."""
    if config.seeds == 1:
        return
    for member in config.members():
        found = read_training_state(member.out)
        if found is not None:
            check_resumable(found, member)


def train(
    config: TrainConfig,
    datasets: list[LoadedDataset],
    mixture: dict,
    on_step: Callable[[int, float], None] | None = None,
    stop_after: int | None = None,
) -> TrainResult:
    """Train (or resume) the run of ``config`` on the loaded ``datasets``.

    Args:
        on_step: called with (completed step, loss; an ensemble's: its members' mean) after every step.
        stop_after: stop after this many steps of this call (saving a checkpoint), as an interruption would; for
            tests.
    """
    if config.device == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda: no CUDA device is available")
    out = Path(config.out)
    state = read_training_state(out)
    if state is not None:
        check_resumable(state, config)
    else:
        check_members(config)
    model_config = config.model_config(mixture_instructions(datasets))
    normalization = fit_normalization(datasets)
    model, optimizer, start = _model_and_optimizer(config, model_config, state)
    mixture_record = {**mixture, "cameras": list(model_config.cameras)}
    if config.configuration is not None:
        mixture_record["configuration"] = configuration(config.configuration).to_json()
    members = config.members()
    samplers = [MixtureSampler([d.episode_lengths for d in datasets], [d["weight"] for d in mixture["datasets"]],
                               member.seed) for member in members]
    for sampler in samplers:
        sampler.draw(start * config.batch_size)  # the stream is independent of how it is split: skip what was used
    maker = BatchMaker(datasets, model_config.cameras, model_config.chunk, normalization, model_config.image_size,
                       config.shift, model_config)

    end = config.steps if stop_after is None else min(config.steps, start + stop_after)
    losses: list[list[float]] = []
    began = time.perf_counter()
    precision = config.precision_choice()
    numerics = current_numerics(precision)
    with ShardedStep(model, config.workers, precision.precision) as gradient:
        for step in range(start, end):
            for group in optimizer.param_groups:
                group["lr"] = learning_rate(step, config)
            batches = [maker.make(sampler.draw(config.batch_size), np.random.default_rng([member.seed, step]))
                       for sampler, member in zip(samplers, members)]
            batch = batches[0] if len(batches) == 1 else stack_batches(batches)
            losses.append(gradient(batch.to(config.device)))
            optimizer.step()
            done = step + 1
            if done % config.checkpoint_every == 0 or done == end:
                _save(model, normalization, mixture_record, optimizer, done, config, numerics)
            if on_step is not None:
                on_step(done, float(np.mean(losses[-1])))
    return _result(config, start, end, time.perf_counter() - began, mixture_record, losses)


def _model_and_optimizer(
    config: TrainConfig, model_config: BuiltinConfig, state: dict | None
) -> tuple[BuiltinModel | Ensemble, torch.optim.Optimizer, int]:
    """The model (each member initialised by its seed, or restored from ``state``), its optimizer and the step
    to start from."""
    models = [seeded_model(model_config, member.seed) for member in config.members()]
    model = models[0] if config.seeds == 1 else Ensemble(model_config, models)
    if state is not None:
        model.load_state_dict(state["model"])
    model.to(config.device).train()
    # fused: one kernel over all parameters, 1.8 ms a step for the W model against 7.6 ms for the per-tensor loop;
    # over an ensemble's parameters it is K independent AdamWs (elementwise), one call for all of them
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=WEIGHT_DECAY, fused=True)
    if state is None:
        return model, optimizer, 0
    optimizer.load_state_dict(state["optimizer"])  # its tensors follow the parameters' device
    return model, optimizer, int(state["step"])


def _result(
    config: TrainConfig, start: int, end: int, seconds: float, mixture: dict, losses: list[list[float]]
) -> TrainResult:
    """The run's result from its per-step, per-member ``losses``."""
    per_member = np.array(losses, dtype=float).reshape(len(losses), config.seeds)
    samples = (end - start) * config.batch_size

    def result(out: Path, column: np.ndarray, members: int, parts: tuple[TrainResult, ...] = ()) -> TrainResult:
        return TrainResult(
            out=Path(out), start_step=start, steps=end, seconds=seconds,
            samples_per_second=samples * members / seconds if samples else 0.0,
            final_loss=float(np.mean(column[-50:])) if len(column) else float("nan"),
            mixture=mixture, losses=column.tolist(), members=parts,
        )

    parts = () if config.seeds == 1 else tuple(
        result(member.out, per_member[:, k], 1) for k, member in enumerate(config.members()))
    return result(config.out, per_member.mean(1), config.seeds, parts)


def _save(
    model: BuiltinModel | Ensemble, normalization, mixture: dict, optimizer, step: int, config: TrainConfig,
    numerics: Numerics,
) -> None:
    """A single run's checkpoint (:func:`_save_run`); an ensemble's: each member's in its directory, then the
    ensemble's own training state in ``out``, the one it resumes from (the last write: a crash between the writes
    leaves it at the previous checkpoint, whose resumption rewrites the members)."""
    state = optimizer.state_dict()
    if config.seeds == 1:
        _save_run(model, normalization, mixture, state, step, config, numerics)
        return
    parameters = len(list(model.member(0).parameters()))
    for k, member in enumerate(config.members()):
        _save_run(model.member(k), normalization, mixture, member_optimizer_state(state, k, parameters), step,
                  member, numerics)
    _save_state(model, state, step, config)


def _save_run(
    model: BuiltinModel, normalization, mixture: dict, optimizer_state: dict, step: int, config: TrainConfig,
    numerics: Numerics,
) -> None:
    """The policy files and the numerics they were trained with (:data:`~handprior.numerics.NUMERICS_FILE`: those
    of the process that trained up to this checkpoint), then the training state; the state carries its own copy of
    the weights, so a crash between the writes still resumes consistently."""
    out = Path(config.out)
    save_checkpoint(out, model, normalization, mixture)
    fileio.write_json(out / NUMERICS_FILE, numerics.to_json())
    _save_state(model, optimizer_state, step, config)


def _save_state(model: BuiltinModel | Ensemble, optimizer_state: dict, step: int, config: TrainConfig) -> None:
    weights = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    state = {"step": step, "model": weights, "optimizer": optimizer_state, "settings": config.settings()}
    with fileio.atomic_path(Path(config.out) / TRAINING_STATE_FILE) as tmp:
        torch.save(state, tmp)
