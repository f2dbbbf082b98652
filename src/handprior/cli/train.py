"""``handprior train``: train the built-in policy on a dataset mixture into a checkpoint directory.

Re-running the same command continues from the directory's last checkpoint; a finished run is left as it is.
``--seeds K`` trains the seeds ``--seed`` … ``--seed`` + K − 1 together into ``OUT/seed<s>`` (one complete checkpoint
directory each) for much less than K runs' time (``handprior.training.ensemble``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from handprior import MAX_IMAGE_SIDE
from handprior.cli import app
from handprior.cli._common import InputError, err, input_errors, progress
from handprior.cli._outputs import Input, Output, check_outputs
from handprior.policies.builtin_config import ACTIVATIONS, BuiltinConfig
from handprior.training.train_config import TrainConfig


@app.command()
def train(
    dataset: Optional[list[str]] = typer.Option(
        None, "--dataset", help="DIR[:H|W|Z], repeatable; the first is the target task (H head camera, W head + "
        "wrists, Z head + zero-filled wrists; default W if the dataset has wrist videos, else H)."
    ),
    config_name: Optional[str] = typer.Option(
        None, "--config", help="A Table II configuration instead of --dataset: A1, A2, B1, B2, B3, C1, C2, D, E "
        "(datasets, camera formats and sim ratio; docs/builtin_policy.md). Needs --groups."
    ),
    groups: Optional[Path] = typer.Option(
        None, "--groups", help="With --config: a directory with one entry per group (P_sim, P_real, 7-task, "
        "13-common, 13-all: a dataset or a directory of datasets), or a JSON study file mapping group names to paths."
    ),
    out: Path = typer.Option(..., "--out", help="Checkpoint directory (re-running resumes it)."),
    sim_ratio: Optional[float] = typer.Option(
        None, "--sim-ratio", help="Share α of the target-task dataset(s); default: the natural ratio by frame count."
    ),
    steps: int = typer.Option(TrainConfig.steps, "--steps", min=1, help="Optimizer steps in total."),
    batch_size: int = typer.Option(TrainConfig.batch_size, "--batch-size", min=1),
    lr: float = typer.Option(TrainConfig.lr, "--lr", help="Peak learning rate (warm-up, then cosine decay)."),
    chunk: int = typer.Option(BuiltinConfig.chunk, "--chunk", min=1, help="Action rows predicted per query."),
    steps_per_query: int = typer.Option(BuiltinConfig.steps_per_query, "--steps-per-query", min=1, help="Rows executed per query at inference."),
    temporal_ensemble: bool = typer.Option(
        BuiltinConfig.temporal_ensemble, "--temporal-ensemble/--no-temporal-ensemble",
        help="At inference, average executed rows with the previous chunk's overlapping rows.",
    ),
    image_size: int = typer.Option(BuiltinConfig.image_size, "--image-size", min=16, max=MAX_IMAGE_SIDE,
                                   help="Training image side, pixels (multiple of 16)."),
    shift: int = typer.Option(TrainConfig.shift, "--shift", min=0, help="Random-shift augmentation, ± pixels."),
    seed: int = typer.Option(TrainConfig.seed, "--seed", min=0),
    seeds: int = typer.Option(
        TrainConfig.seeds, "--seeds", min=1, help="Train K seeds (--seed … --seed+K−1) together into OUT/seed<s>, one checkpoint "
        "directory each (loadable as builtin:OUT/seed<s>); 1: one checkpoint in OUT.",
    ),
    threads: Optional[int] = typer.Option(
        None, "--threads", min=1,
        help="Workers, each computing the gradient of a shard of the batch on one torch thread (default: one per "
        "CPU core).",
    ),
    precision: Optional[str] = typer.Option(
        None, "--precision", help="bf16 (autocast forward pass; the default on CPUs with native bfloat16, "
        "AMX or AVX-512-BF16: ~24 % less CPU per sample, same closed-loop quality) or fp32 (the default elsewhere); "
        "$HANDPRIOR_PRECISION, when set, replaces that default on any machine."
    ),
    activation: str = typer.Option(
        BuiltinConfig.activation, "--activation", help=f"The CNNs' nonlinearity: {' or '.join(ACTIVATIONS)} (relu "
        "is the recipe; runs begun before --activation existed resume only with gelu).",
    ),
    checkpoint_every: int = typer.Option(TrainConfig.checkpoint_every, "--checkpoint-every", min=1, help="Steps between checkpoints."),
    device: str = typer.Option(TrainConfig.device, "--device", help="cpu or cuda."),
) -> None:
    """Train the built-in vision policy (docs/builtin_policy.md) on expert demonstrations."""
    with input_errors():
        entries, sim_ratio = _mixture(dataset, config_name, groups, sim_ratio)
        check_outputs([Output("--out", out, "directory")],
                      [*(Input("--dataset", e.path) for e in entries), Input("--groups", groups) if groups else None])
        config = TrainConfig(
            datasets=entries, out=out, sim_ratio=sim_ratio, configuration=config_name and config_name.upper(),
            steps=steps, batch_size=batch_size, lr=lr, shift=shift, seed=seed, seeds=seeds,
            checkpoint_every=checkpoint_every, threads=threads, device=device, precision=precision,
            policy=BuiltinConfig(chunk=chunk, steps_per_query=steps_per_query, temporal_ensemble=temporal_ensemble,
                                 image_size=image_size, activation=activation),
        )
        state = _checked_state(config)
        if state is not None:
            if state["step"] >= steps:
                err.print(f"{out} is complete ({state['step']} steps); nothing to do")
                _print_checkpoints(config)
                return
            err.print(f"resuming {out} at step {state['step']}")
        choice = config.precision_choice()
        err.print(f"precision {choice.precision}: {choice.reason}", highlight=False, soft_wrap=True)
        result = _train_with_progress(config, state)
    _report(result, config)


def _report(result, config) -> None:
    err.print(
        f"trained steps {result.start_step}→{result.steps} in {result.seconds:.0f} s "
        f"({result.samples_per_second:.0f} samples/s), final loss {result.final_loss:.4f}"
    )
    for member in result.members:
        err.print(f"{member.out}: final loss {member.final_loss:.4f}")
    _print_checkpoints(config)


def _checked_state(config):
    """The training state ``--out`` holds (``None``: a new run), checked to match ``config``: a run to resume, or
    for a new ensemble, member directories that hold no run with other settings."""
    from handprior.training.trainer import check_members, check_resumable, read_training_state

    state = read_training_state(config.out)
    if state is None:
        check_members(config)
    else:
        check_resumable(state, config)
    return state


def _print_checkpoints(config) -> None:
    """One ``checkpoint: DIR`` line per trained checkpoint (a member's directory for each seed of --seeds)."""
    for member in config.members():
        print(f"checkpoint: {member.out}")


def _train_with_progress(config, state: dict | None):
    """Load the mixture (a transient bar) and train (a bar with the smoothed loss); the training result."""
    from handprior.data.lerobot import open_dataset
    from handprior.data.mixture import format_effective_weights
    from handprior.training.trainer import load_mixture
    from handprior.training.trainer import train as run

    with progress(transient=True) as bar:
        episodes = sum(len(open_dataset(e.path).episodes) for e in config.datasets)
        task = bar.add_task("loading", total=episodes, status="decoding video")
        datasets, mixture = load_mixture(config, on_episode=lambda: bar.advance(task))
    err.print(format_effective_weights(mixture), highlight=False)
    steps, checkpoint_every = config.steps, config.checkpoint_every
    with progress() as bar:
        start = 0 if state is None else int(state["step"])
        task = bar.add_task("training", total=steps, completed=start, status="")
        smoothed = [float("nan")]

        def on_step(step: int, loss: float) -> None:
            smoothed[0] = loss if step == start + 1 else 0.98 * smoothed[0] + 0.02 * loss
            bar.update(task, completed=step, status=f"loss {smoothed[0]:.4f}")
            if step % checkpoint_every == 0 and not err.is_terminal:  # a log file gets a line per checkpoint
                err.print(f"step {step}/{steps}  loss {smoothed[0]:.4f}  checkpoint saved", highlight=False)

        return run(config, datasets, mixture, on_step=on_step)


def _mixture(dataset, config_name, groups, sim_ratio):
    """(entries, sim ratio) from --dataset/--sim-ratio, or from --config and --groups."""
    from handprior.data.mixture import parse_dataset_args
    from handprior.designs.groups import check_group_tasks, is_groups_manifest, manifest_group_paths
    from handprior.training.configs import (
        configuration,
        configuration_entries,
        resolve_groups,
    )

    if config_name is None:
        if groups is not None:
            raise typer.BadParameter("--groups needs --config")
        if not dataset:
            raise typer.BadParameter("give --dataset DIR[:H|W|Z] (repeatable) or --config ID --groups DIR")
        return tuple(parse_dataset_args(dataset)), sim_ratio
    if dataset or sim_ratio is not None:
        raise typer.BadParameter("--config decides the datasets and the sim ratio: drop --dataset / --sim-ratio")
    if groups is None:
        raise typer.BadParameter("--config needs --groups DIR (or a study file)")
    chosen = configuration(config_name)
    needed = sorted({p.group for p in chosen.parts})
    if is_groups_manifest(groups):  # `collect-groups --out G`: G or G/groups.json
        listed = manifest_group_paths(groups)
        missing = [g for g in needed if g not in listed]
        if missing:
            raise InputError(f"--groups {groups}: no group {', '.join(missing)} (it has {', '.join(listed)})")
        found = {g: listed[g] for g in needed}
    else:
        found = resolve_groups(groups, needed)
    check_group_tasks(found)
    return tuple(configuration_entries(chosen, found)), chosen.sim_ratio
