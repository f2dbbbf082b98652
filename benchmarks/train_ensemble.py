"""CPU cost of training K seeds as one ensemble (``handprior train --seeds K``) against K single runs.

Trains the W recipe (a W dataset, head + wrist cameras, 64 px, the trainer's default batch, workers and precision)
in separate processes, one after the other in one invocation: the single run of seed S, the ensemble of seeds
S … S+K−1, then the single runs of the other seeds (interleaved, so that a change of the machine's load falls on
both sides). Each process loads the dataset (decoding its videos: ``load_cpu_s``), runs an untimed warm-up
training of ``--warmup`` steps, then two timed trainings of ``--steps`` and of a third as many steps, measured by the
CPU time of the process and of its finished children (the gradient workers) and by the wall time from the end of
the first timed step to the end of the last. The difference of the two CPU times over the difference of their
steps is the marginal CPU time of a step (``step_cpu_s``): without the fixed costs of a training (starting the
workers, writing the checkpoint at the end, which is K members' and the ensemble's state for K > 1).

Prints JSON: per run ``train_cpu_s`` (the longer timed training), ``step_cpu_s``, ``samples_per_s_per_seed``
(steady state) and the final loss of each seed; the ratios ``cpu_ratio_ensemble_vs_one_seed`` (CPU of the ensemble
/ CPU of one single run, the mean of the K; the goal of issue #29 is ≤ 1.5 for K = 3),
``cpu_ratio_ensemble_vs_sequential`` (/ the K single runs' sum), the same per marginal step and with the load
included, and the load average before and after.

Usage: ``python benchmarks/train_ensemble.py --dataset DIR [--seeds 3] [--steps 30] [--warmup 3] [--seed 0]``
(``DIR``: a W dataset written by ``handprior collect --cameras high,wrist --image-size 64``, e.g. the diversified
P_sim: ``collect --poses P --select pose01,…,pose08 --locations left,right --episodes 4``).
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


def cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the training worker processes)."""
    usages = map(resource.getrusage, (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return sum(u.ru_utime + u.ru_stime for u in usages)


def child(spec: dict) -> dict:
    """One training process: load, warm up, train ``spec['steps']`` steps of ``spec['seeds']`` seeds."""
    from handprior.data.mixture import DatasetEntry
    from handprior.training.train_config import TrainConfig
    from handprior.training.trainer import load_mixture, train

    began = cpu_seconds()
    config = TrainConfig(datasets=(DatasetEntry(Path(spec["dataset"]), "W", True),), out=Path("unused"),
                         steps=spec["steps"], seed=spec["seed"], seeds=spec["seeds"], checkpoint_every=10**9)
    datasets, mixture = load_mixture(config)
    load_cpu = cpu_seconds() - began
    finished: list[float] = []
    short = max(1, spec["steps"] // 3)
    with tempfile.TemporaryDirectory() as out:
        train(replace(config, out=Path(out) / "warmup", steps=spec["warmup"]), datasets, mixture)
        cpu = cpu_seconds()
        train(replace(config, out=Path(out) / "short", steps=short), datasets, mixture)
        short_cpu, cpu = cpu_seconds() - cpu, cpu_seconds()
        result = train(replace(config, out=Path(out) / "timed"), datasets, mixture,
                       on_step=lambda step, loss: finished.append(time.perf_counter()))
        cpu = cpu_seconds() - cpu
    steady = (len(finished) - 1) * config.batch_size / (finished[-1] - finished[0])
    return {
        "seeds": list(range(spec["seed"], spec["seed"] + spec["seeds"])),
        "workers": config.workers, "precision": config.precision_choice().precision,
        "batch_size": config.batch_size, "frames": int(sum(d.episode_starts[-1] for d in datasets)),
        "load_cpu_s": round(load_cpu, 2), "train_cpu_s": round(cpu, 2),
        "cpu_s_per_seed": round(cpu / spec["seeds"], 2),
        "step_cpu_s": round((cpu - short_cpu) / (spec["steps"] - short), 4),
        "samples_per_s_per_seed": round(steady, 1),
        "final_loss_per_seed": [round(m.final_loss, 4) for m in result.members or (result,)],
    }


def run_child(spec: dict) -> dict:
    done = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)], check=True,
                          capture_output=True, text=True)
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"seeds {figures['seeds']}: {figures['train_cpu_s']} CPU s, {figures['samples_per_s_per_seed']} "
          f"samples/s per seed, load {os.getloadavg()[0]:.1f}", file=sys.stderr)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, help="a W dataset (64 px) to train on (required)")
    parser.add_argument("--seeds", type=int, default=3, help="K, the ensemble's seeds")
    parser.add_argument("--seed", type=int, default=0, help="the first seed")
    parser.add_argument("--steps", type=int, default=30, help="timed optimizer steps per run")
    parser.add_argument("--warmup", type=int, default=3, help="untimed steps each run trains first")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return
    if args.dataset is None:
        parser.error("--dataset DIR is required")
    load_before, began = os.getloadavg(), time.time()
    spec = {"dataset": str(args.dataset.resolve()), "steps": args.steps, "warmup": args.warmup}
    first = run_child({**spec, "seed": args.seed, "seeds": 1})
    ensemble = run_child({**spec, "seed": args.seed, "seeds": args.seeds})
    singles = [first] + [run_child({**spec, "seed": args.seed + k, "seeds": 1}) for k in range(1, args.seeds)]
    one_seed = statistics.mean(s["train_cpu_s"] for s in singles)
    one_step = statistics.mean(s["step_cpu_s"] for s in singles)
    one_seed_with_load = statistics.mean(s["train_cpu_s"] + s["load_cpu_s"] for s in singles)
    print(json.dumps({
        "dataset": spec["dataset"], "steps": args.steps, "warmup": args.warmup, "cpu_count": os.cpu_count(),
        "ensemble": ensemble, "single_runs": singles,
        "cpu_ratio_ensemble_vs_one_seed": round(ensemble["train_cpu_s"] / one_seed, 3),
        "cpu_ratio_ensemble_vs_sequential": round(ensemble["train_cpu_s"] / (one_seed * args.seeds), 3),
        "step_cpu_ratio_ensemble_vs_one_seed": round(ensemble["step_cpu_s"] / one_step, 3),
        "cpu_ratio_with_load_vs_one_seed": round(
            (ensemble["train_cpu_s"] + ensemble["load_cpu_s"]) / one_seed_with_load, 3),
        "samples_per_s_per_seed_ratio": round(
            ensemble["samples_per_s_per_seed"] / statistics.mean(s["samples_per_s_per_seed"] for s in singles), 3),
        "load_average_before": load_before, "load_average_after": os.getloadavg(),
        "wall_seconds": round(time.time() - began),
    }, indent=2))


if __name__ == "__main__":
    main()
