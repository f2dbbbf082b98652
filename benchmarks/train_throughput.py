"""Training throughput of the W recipe, old path vs new path, side by side in one run (docs/builtin_policy.md).

Every path runs the real training loop (:func:`handprior.training.trainer.train`: sampler, batch assembly with
random shifts, forward, L1 loss, backward, AdamW) on the same in-memory dataset, with the same model (the
recipe's W architecture at 64 px), batch size and seed, for ``--steps`` steps into a throw-away directory:

* ``old_1_thread``: the recipe before this benchmark — the whole batch on one torch thread, float32;
* ``old_2_threads``: the same with two intra-op torch threads (what ``--threads 2`` used to mean);
* ``new``: two single-threaded workers on half a batch each, bfloat16 autocast (today's default on a CPU with
  native bfloat16; ``--threads 2 --precision bf16``);
* with ``--components``, also ``new_fp32`` (two workers, float32) and ``bf16_1_thread`` (one worker, bf16), to
  attribute the gain.

Paths are interleaved in ``--rounds`` rounds so that load from other processes hits them alike; the JSON gives
per path the median samples/s over rounds (wall clock of the optimization, and per CPU-second of this process),
each round's mean loss over its steps (same batches, so the paths' losses should agree), and the ratios to
``old_1_thread`` computed within each round, with the load average before and after.

Usage: ``python benchmarks/train_throughput.py [--dataset DIR] [--steps 20] [--rounds 3] [--components]``
(without ``--dataset``: 60 episodes × 120 frames of random 64 px frames, three cameras).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from handprior.data.mixture import DatasetEntry, effective_weights
from handprior.embodiment import DOF
from handprior.training.data import LoadedDataset, frame_counts, load_dataset
from handprior.training.step import bf16_is_fast
from handprior.training.trainer import TrainConfig, train

CAMERAS = ("cam_high", "cam_left_wrist", "cam_right_wrist")
PATHS = {  # name: (torch intra-op threads, workers, precision)
    "old_1_thread": (1, 1, "fp32"),
    "old_2_threads": (2, 1, "fp32"),
    "new": (1, 2, "bf16"),
}
COMPONENTS = {"new_fp32": (1, 2, "fp32"), "bf16_1_thread": (1, 1, "bf16")}


def random_dataset(episodes: int = 60, length: int = 120, size: int = 64) -> LoadedDataset:
    rng = np.random.default_rng(0)
    n = episodes * length
    return LoadedDataset(
        entry=DatasetEntry(Path("random"), "W", True),
        states=rng.normal(size=(n, DOF)).astype(np.float32),
        actions=rng.normal(size=(n, DOF)).astype(np.float32),
        episode_starts=np.arange(0, n + 1, length),
        images={c: rng.integers(0, 256, (n, size, size, 3), dtype=np.uint8) for c in CAMERAS},
    )


def run_path(base: TrainConfig, data: list[LoadedDataset], mixture: dict, path: tuple[int, int, str]) -> dict:
    intra_op, workers, precision = path
    torch.set_num_threads(intra_op)
    with tempfile.TemporaryDirectory() as out:
        config = replace(base, out=Path(out), threads=workers, precision=precision)
        cpu = time.process_time()
        result = train(config, data, mixture)
        cpu = time.process_time() - cpu
    samples = result.steps * base.batch_size
    return {"samples_per_s": samples / result.seconds, "samples_per_cpu_s": samples / cpu, "loss": result.final_loss}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, help="a W dataset (64 px) to train on; default: random frames")
    parser.add_argument("--steps", type=int, default=20, help="optimizer steps per path and round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--components", action="store_true", help="also time new_fp32 and bf16_1_thread")
    args = parser.parse_args()
    entry = DatasetEntry(args.dataset or Path("random"), "W", True)
    data = [load_dataset(entry, 64)] if args.dataset else [random_dataset()]
    mixture = effective_weights([entry], frame_counts(data))
    base = TrainConfig(datasets=(entry,), out=Path("unused"), steps=args.steps, batch_size=args.batch_size,
                       checkpoint_every=10**9)
    paths = {**PATHS, **(COMPONENTS if args.components else {})}
    load_before = os.getloadavg()
    rounds = []
    for _ in range(args.rounds):
        rounds.append({name: run_path(base, data, mixture, path) for name, path in paths.items()})
    result = {
        "dataset": str(args.dataset) if args.dataset else "random frames",
        "frames": frame_counts(data)[0],
        "batch_size": args.batch_size,
        "steps_per_round": args.steps,
        "rounds": args.rounds,
        "bf16_native": bf16_is_fast(),
        "cpu_count": os.cpu_count(),
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "paths": {
            name: {
                "torch_threads": p[0], "workers": p[1], "precision": p[2],
                "samples_per_s": statistics.median(r[name]["samples_per_s"] for r in rounds),
                "samples_per_cpu_s": statistics.median(r[name]["samples_per_cpu_s"] for r in rounds),
                "per_round_samples_per_s": [round(r[name]["samples_per_s"], 1) for r in rounds],
                "per_round_final_loss": [round(r[name]["loss"], 4) for r in rounds],
            }
            for name, p in paths.items()
        },
        "speedup_vs_old_1_thread": {
            name: {
                "wall_median": statistics.median(
                    r[name]["samples_per_s"] / r["old_1_thread"]["samples_per_s"] for r in rounds
                ),
                "wall_per_round": [round(r[name]["samples_per_s"] / r["old_1_thread"]["samples_per_s"], 2)
                                   for r in rounds],
            }
            for name in paths if name != "old_1_thread"
        },
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
