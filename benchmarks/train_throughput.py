"""Training throughput of the W recipe, before vs after, side by side in one run (docs/builtin_policy.md).

Every path runs the real training loop (:func:`handprior.training.trainer.train`: sampler, batch assembly with
random shifts, forward, L1 loss, backward, AdamW) on the same in-memory dataset, with the same model (the
recipe's W architecture at 64 px), batch size and seed, for ``--steps`` steps into a throw-away directory. Each
path runs in its own child process with ``PYTHONPATH`` set to a source tree, so one invocation times two trees
(``--before /work/main/src``: the code before a change; the tree of this script is "after"):

* ``before_1_thread``: the recipe as it was measured at 341 samples/s — the whole batch on one torch thread,
  float32;
* ``before_2_threads``: the same with two intra-op torch threads (what ``--threads 2`` used to mean);
* ``before_default``: the before tree's ``handprior train`` defaults (its precision, one worker per core);
* ``after_default``: this tree's defaults — what ``handprior train --dataset D:W`` runs now;
* ``after_bf16``: this tree, two single-threaded workers, bfloat16 autocast (``--threads 2 --precision bf16``);
* with ``--compare NAME=SRC`` (repeatable), also ``NAME_default``: another tree's defaults (e.g. an
  intermediate version, to show which change gained what);
* with ``--components``, also ``after_fp32`` (this tree, two workers, float32) and ``after_bf16_1_worker`` (this
  tree, one worker, bf16), to attribute the gain;
* with ``--side-by-side``, also ``after_side_by_side``: two children of this tree at once, each one worker with its
  defaults' precision (what ``handprior demo`` does with two trainings, ``train --threads 1`` each); its samples/s
  is the sum of the two children's, its samples per CPU-second their mean.

The dataset is decoded once by this process and handed to the children as arrays (so decoding is not timed).
Each child first trains ``--warmup`` steps (oneDNN builds its kernels on first use), then the timed run. Paths
are interleaved in ``--rounds`` rounds so that load from other processes hits them alike; the JSON gives per path
the median samples/s over rounds (wall clock of the steady state — from the end of the first timed step to the
end of the last —, of the whole timed call including worker start-up, and per CPU-second of the child), each round's
mean loss over the last steps (same batches, so the paths' losses should agree up to bf16 rounding), the ratios
to ``before_1_thread`` computed within each round, and the load average before and after.

Usage: ``python benchmarks/train_throughput.py [--dataset DIR] [--before SRC] [--compare NAME=SRC] [--steps 20]
[--rounds 3] [--components] [--side-by-side]`` (without ``--dataset``: 60 episodes × 120 frames of random 64 px frames, three cameras;
without ``--before``: this tree plays both parts).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

CAMERAS = ("cam_high", "cam_left_wrist", "cam_right_wrist")
THIS_TREE = Path(__file__).resolve().parents[1] / "src"
DEFAULT = None
"""A path setting left to the tree's own default (``TrainConfig``'s ``threads`` / ``precision``)."""
PATHS = {  # name: (tree, torch intra-op threads, workers, precision)
    "before_1_thread": ("before", 1, 1, "fp32"),
    "before_2_threads": ("before", 2, 1, "fp32"),
    "before_default": ("before", 1, DEFAULT, DEFAULT),
    "after_default": ("after", 1, DEFAULT, DEFAULT),
    "after_bf16": ("after", 1, 2, "bf16"),
}
COMPONENTS = {
    "after_fp32": ("after", 1, 2, "fp32"),
    "after_bf16_1_worker": ("after", 1, 1, "bf16"),
}


def random_arrays(episodes: int = 60, length: int = 120, size: int = 64) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    n = episodes * length
    arrays = {
        "states": rng.normal(size=(n, 28)).astype(np.float32),
        "actions": rng.normal(size=(n, 28)).astype(np.float32),
        "episode_starts": np.arange(0, n + 1, length),
    }
    return arrays | {f"image_{c}": rng.integers(0, 256, (n, size, size, 3), dtype=np.uint8) for c in CAMERAS}


def decoded_arrays(dataset: Path) -> dict[str, np.ndarray]:
    from handprior.data.mixture import DatasetEntry
    from handprior.training.data import load_dataset

    data = load_dataset(DatasetEntry(dataset, "W", True), 64)
    arrays = {"states": data.states, "actions": data.actions, "episode_starts": data.episode_starts}
    return arrays | {f"image_{c}": v for c, v in data.images.items()}


def cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the training worker processes)."""
    return sum(u.ru_utime + u.ru_stime for u in map(resource.getrusage, (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)))


def child(spec: dict) -> dict:
    """Run one path in this process (its PYTHONPATH decides the tree) and return its figures."""
    import torch

    from handprior.data.mixture import DatasetEntry, effective_weights
    from handprior.training.data import LoadedDataset, frame_counts
    from handprior.training.trainer import TrainConfig, train

    arrays = np.load(spec["arrays"])
    entry = DatasetEntry(Path("benchmark"), "W", True)
    data = [LoadedDataset(
        entry=entry, states=arrays["states"], actions=arrays["actions"], episode_starts=arrays["episode_starts"],
        images={c: arrays[f"image_{c}"] for c in CAMERAS},
    )]
    mixture = effective_weights([entry], frame_counts(data))
    torch.set_num_threads(spec["intra_op"])
    config = TrainConfig(datasets=(entry,), out=Path("unused"), steps=spec["steps"], batch_size=spec["batch_size"],
                         checkpoint_every=10**9)
    settings = {k: spec[k] for k in ("threads", "precision") if spec[k] is not DEFAULT}
    if "precision" not in TrainConfig.__dataclass_fields__:  # a tree from before bf16: it trains in float32
        if settings.pop("precision", "fp32") != "fp32":
            raise SystemExit(f"{spec['name']}: this tree has no --precision")
    config = replace(config, **settings)
    with tempfile.TemporaryDirectory() as out:
        train(replace(config, out=Path(out) / "warmup", steps=spec["warmup"]), data, mixture)
        finished: list[float] = []
        cpu = cpu_seconds()
        result = train(replace(config, out=Path(out) / "timed"), data, mixture,
                       on_step=lambda step, loss: finished.append(time.perf_counter()))
        cpu = cpu_seconds() - cpu
    samples = result.steps * spec["batch_size"]
    return {
        "workers": getattr(config, "workers", 1), "precision": config.settings().get("precision", "fp32"),
        # steady state: from the end of the first timed step to the end of the last (a worker process's start-up
        # and its first step's kernel builds are a fixed cost of a few seconds per run, not a rate)
        "samples_per_s": (len(finished) - 1) * spec["batch_size"] / (finished[-1] - finished[0]),
        "run_samples_per_s": samples / result.seconds, "samples_per_cpu_s": samples / cpu, "loss": result.final_loss,
    }


def run_child(tree: Path, spec: dict) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)], env=env, check=True,
                          capture_output=True, text=True)
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"{spec['name']}: {figures['samples_per_s']:.1f} samples/s, load {os.getloadavg()[0]:.1f}", file=sys.stderr)
    return figures


def run_pair(tree: Path, spec: dict) -> dict:
    """Two children of ``spec`` at once; the figures of the pair (rates summed, per-CPU-second averaged)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    children = [subprocess.Popen([sys.executable, __file__, "--child", json.dumps(spec)], env=env,
                                 stdout=subprocess.PIPE, text=True) for _ in range(2)]
    outputs = [child.communicate()[0] for child in children]
    if any(child.returncode for child in children):
        raise SystemExit(f"{spec['name']}: a child failed")
    both = [json.loads(out.strip().splitlines()[-1]) for out in outputs]
    figures = {
        "workers": 1, "precision": both[0]["precision"], "loss": both[0]["loss"],
        "samples_per_s": sum(f["samples_per_s"] for f in both),
        "run_samples_per_s": sum(f["run_samples_per_s"] for f in both),
        "samples_per_cpu_s": statistics.mean(f["samples_per_cpu_s"] for f in both),
    }
    print(f"{spec['name']}: {figures['samples_per_s']:.1f} samples/s, load {os.getloadavg()[0]:.1f}", file=sys.stderr)
    return figures


def summary(paths: dict, rounds: list[dict], trees: dict[str, Path]) -> dict:
    def ratio(r: dict, name: str) -> float:
        return r[name]["samples_per_s"] / r["before_1_thread"]["samples_per_s"]

    return {
        "paths": {
            name: {
                "tree": str(trees[p[0]]), "torch_threads": p[1],
                "workers": rounds[0][name]["workers"], "precision": rounds[0][name]["precision"],
                "samples_per_s": statistics.median(r[name]["samples_per_s"] for r in rounds),
                "run_samples_per_s": statistics.median(r[name].get("run_samples_per_s", 0.0) for r in rounds),
                "samples_per_cpu_s": statistics.median(r[name]["samples_per_cpu_s"] for r in rounds),
                "per_round_samples_per_s": [round(r[name]["samples_per_s"], 1) for r in rounds],
                "per_round_final_loss": [round(r[name]["loss"], 4) for r in rounds],
            }
            for name, p in paths.items()
        },
        "speedup_vs_before_1_thread": {
            name: {
                "wall_median": statistics.median(ratio(r, name) for r in rounds),
                "wall_per_round": [round(ratio(r, name), 2) for r in rounds],
            }
            for name in paths if name != "before_1_thread"
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, help="a W dataset (64 px) to train on; default: random frames")
    parser.add_argument("--before", type=Path, default=THIS_TREE,
                        help="source tree of the code before the change (default: this tree)")
    parser.add_argument("--steps", type=int, default=20, help="timed optimizer steps per path and round")
    parser.add_argument("--warmup", type=int, default=3, help="untimed steps each child runs first")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--compare", action="append", default=[], metavar="NAME=SRC",
                        help="also time another source tree's defaults as path NAME_default (repeatable)")
    parser.add_argument("--components", action="store_true", help="also time after_fp32 and after_bf16_1_worker")
    parser.add_argument("--side-by-side", action="store_true",
                        help="also time after_side_by_side: two one-worker trainings at once")
    parser.add_argument("--skip", default="", help="comma-separated paths not to time (before_1_thread is the reference)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return
    trees = {"before": args.before.resolve(), "after": THIS_TREE}
    compared = {}
    for item in args.compare:
        name, _, tree = item.partition("=")
        if not name or not tree or name in trees:
            parser.error(f"--compare {item!r}: use NAME=SRC with a new NAME")
        trees[name] = Path(tree).resolve()
        compared[f"{name}_default"] = (name, 1, DEFAULT, DEFAULT)
    skipped = set(filter(None, args.skip.split(",")))
    if skipped - set(PATHS) - set(COMPONENTS) or "before_1_thread" in skipped:
        parser.error(f"--skip {args.skip}: name paths of {', '.join(PATHS)}, {', '.join(COMPONENTS)} but the reference")
    every = {**PATHS, **compared, **(COMPONENTS if args.components else {})}
    paths = {k: v for k, v in every.items() if k not in skipped}
    if args.side_by_side:
        paths["after_side_by_side"] = ("after", 1, 1, DEFAULT)
    load_before, began = os.getloadavg(), time.time()
    rounds = []
    with tempfile.TemporaryDirectory() as scratch:
        arrays_file = Path(scratch) / "arrays.npz"
        arrays = decoded_arrays(args.dataset) if args.dataset else random_arrays()
        np.savez(arrays_file, **arrays)
        for _ in range(args.rounds):
            rounds.append({
                name: (run_pair if name == "after_side_by_side" else run_child)(trees[tree], {
                    "name": name, "arrays": str(arrays_file), "intra_op": intra_op, "threads": workers, "precision": precision,
                    "steps": args.steps, "warmup": args.warmup, "batch_size": args.batch_size,
                })
                for name, (tree, intra_op, workers, precision) in paths.items()
            })
    result = {
        "dataset": str(args.dataset) if args.dataset else "random frames",
        "frames": int(len(arrays["states"])),
        "batch_size": args.batch_size,
        "steps_per_round": args.steps,
        "rounds": args.rounds,
        "cpu_count": os.cpu_count(),
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "wall_seconds": round(time.time() - began),
        **summary(paths, rounds, trees),
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
