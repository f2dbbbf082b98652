"""Throughput of the built-in policy: training samples per second and inference milliseconds per query.

Prints one JSON object:

* ``train_samples_per_s``: optimizer steps (forward, L1 loss, backward, AdamW) × batch size per second, on
  random uint8 images and states (data loading excluded: batches are pure indexing into memory);
* ``batch_assembly_samples_per_s``: :class:`~handprior.training.data.BatchMaker` (indexing, chunk targets,
  random shift, normalization) on an in-memory dataset of random frames;
* ``inference_ms_per_query``: ``BuiltinPolicy.act`` on one observation (goal ≤ 10 ms on one thread), median and
  90th percentile, for images already at the checkpoint's size and for 128 px images that are resized;

for an H-format (head camera) and a W-format (head + wrists) model of the recipe's architecture
(``docs/builtin_policy.md``). ``--threads`` sets ``torch.set_num_threads`` (default 1, as evaluation workers run).
On a machine shared with other processes the numbers vary by tens of percent between runs.

Usage: ``python benchmarks/policy_throughput.py [--threads 1] [--batch-size 64] [--seconds 10]``
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from handprior.data.mixture import DatasetEntry
from handprior.embodiment import DOF
from handprior.policies.builtin import BuiltinModel, BuiltinPolicy, Normalization
from handprior.policies.builtin_config import BuiltinConfig
from handprior.training.data import BatchMaker, LoadedDataset

CAMERAS = {"H": ("cam_high",), "W": ("cam_high", "cam_left_wrist", "cam_right_wrist")}


def train_rate(config: BuiltinConfig, batch_size: int, seconds: float) -> float:
    model = BuiltinModel(config).train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4)
    s = config.image_size
    images = {c: torch.randint(0, 256, (batch_size, s, s, 3), dtype=torch.uint8) for c in config.cameras}
    state, target = torch.randn(batch_size, DOF), torch.randn(batch_size, config.chunk, DOF)

    def step() -> None:
        loss = F.l1_loss(model(images, state).chunk, target)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    step()  # warm-up
    steps, began = 0, time.perf_counter()
    while time.perf_counter() - began < seconds:
        step()
        steps += 1
    return steps * batch_size / (time.perf_counter() - began)


def batch_rate(config: BuiltinConfig, batch_size: int, seconds: float) -> float:
    rng = np.random.default_rng(0)
    n, s = 5000, config.image_size
    data = LoadedDataset(
        entry=DatasetEntry(Path("random"), "W", True),
        states=rng.normal(size=(n, DOF)).astype(np.float32),
        actions=rng.normal(size=(n, DOF)).astype(np.float32),
        episode_starts=np.arange(0, n + 1, 100),
        images={c: rng.integers(0, 256, (n, s, s, 3), dtype=np.uint8) for c in config.cameras},
    )
    norm = Normalization.from_data(data.states, data.actions)
    maker = BatchMaker([data], config.cameras, config.chunk, norm, s, shift=2)
    draws = np.stack([np.zeros(batch_size, int), rng.integers(0, 50, batch_size), rng.integers(0, 100, batch_size)], 1)
    batches, began = 0, time.perf_counter()
    while time.perf_counter() - began < seconds:
        maker.make(draws, rng)
        batches += 1
    return batches * batch_size / (time.perf_counter() - began)


def inference_ms(config: BuiltinConfig, image_side: int, queries: int) -> dict:
    norm = Normalization(np.zeros(DOF), np.ones(DOF), np.zeros(DOF), np.ones(DOF))
    policy = BuiltinPolicy(BuiltinModel(config).eval(), norm)
    rng = np.random.default_rng(1)
    obs = {
        "agent_pos": rng.normal(size=DOF).astype(np.float32),
        "pixels": {c: rng.integers(0, 256, (image_side, image_side, 3), dtype=np.uint8) for c in config.cameras},
    }
    for _ in range(5):
        policy.act(obs)
    times = []
    for _ in range(queries):
        began = time.perf_counter()
        policy.act(obs)
        times.append(1000 * (time.perf_counter() - began))
    return {"median": statistics.median(times), "p90": float(np.percentile(times, 90))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--seconds", type=float, default=10.0, help="per training / batching measurement")
    parser.add_argument("--queries", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    result: dict = {
        "threads": args.threads,
        "batch_size": args.batch_size,
        "torch": torch.__version__,
        "machine": f"{platform.machine()}, {torch.get_num_threads()} torch thread(s)",
        "models": {},
    }
    for name, cameras in CAMERAS.items():
        config = BuiltinConfig(cameras=cameras)
        result["models"][name] = {
            "parameters": sum(p.numel() for p in BuiltinModel(config).parameters()),
            "train_samples_per_s": train_rate(config, args.batch_size, args.seconds),
            "batch_assembly_samples_per_s": batch_rate(config, args.batch_size, args.seconds / 2),
            "inference_ms_per_query": inference_ms(config, config.image_size, args.queries),
            "inference_ms_per_query_from_128px": inference_ms(config, 128, args.queries),
        }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
