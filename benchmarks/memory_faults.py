"""What first-touch page faults cost on this machine, with and without :mod:`handprior.memory`'s settings.

Two measurements, each in a fresh interpreter per setting (the settings are process-wide), interleaved over
``--rounds``:

* ``first_touch``: allocate one ``--megabytes`` uint8 NumPy array and fill it (what decoding a training dataset's
  camera does) — with NumPy's default (transparent huge pages requested for arrays of 4 MB or more) and with
  :func:`handprior.memory.configure_process_memory`;
* ``training_steps``: ``--steps`` bf16 forward/backward/AdamW steps of the recipe's W model on a batch of 32, one
  thread (each step allocates and frees ≈ 20 MB in blocks of 0.1–8 MB) — glibc's default (blocks mapped and
  unmapped again, the heap top trimmed) against the configured one.

Prints JSON: seconds per round and median per setting, and the ratio default / configured.

Usage: ``python benchmarks/memory_faults.py [--megabytes 512] [--steps 40] [--rounds 3]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time


def first_touch(megabytes: int) -> float:
    import numpy as np

    began = time.perf_counter()
    array = np.empty(megabytes << 20, dtype=np.uint8)
    array[:] = 1
    return time.perf_counter() - began


def training_steps(steps: int) -> float:
    """``steps`` forward/backward/AdamW steps of the recipe's W model on a random batch of 32 (one thread)."""
    import torch
    import torch.nn.functional as F

    from handprior.policies.builtin import BuiltinModel
    from handprior.policies.builtin_config import BuiltinConfig
    from handprior.vocabulary import CAMERAS

    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = BuiltinModel(BuiltinConfig(cameras=CAMERAS, image_size=64))
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4, fused=True)
    images = {c: torch.randint(0, 256, (32, 64, 64, 3), dtype=torch.uint8) for c in CAMERAS}
    state, target = torch.randn(32, 28), torch.randn(32, 16, 28)

    def step() -> None:
        model.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            loss = F.l1_loss(model(images, state).chunk.float(), target)
        loss.backward()
        optimizer.step()

    step()  # oneDNN builds its kernels on first use
    began = time.perf_counter()
    for _ in range(steps):
        step()
    return time.perf_counter() - began


def child(kind: str, configured: bool, amount: int) -> float:
    if configured:
        from handprior.memory import configure_process_memory

        configure_process_memory()
    return first_touch(amount) if kind == "first_touch" else training_steps(amount)


def run(kind: str, configured: bool, amount: int) -> float:
    # a clean environment for the default: no MEMORY_ENV inherited from a configured parent
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MALLOC_", "NUMPY_MADVISE"))}
    done = subprocess.run([sys.executable, __file__, "--child", kind, str(int(configured)), str(amount)], env=env,
                          check=True, capture_output=True, text=True)
    return float(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megabytes", type=int, default=512)
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        kind, configured, amount = args.child
        print(child(kind, configured == "1", int(amount)))
        return
    load_before = os.getloadavg()
    result: dict = {"megabytes": args.megabytes, "steps": args.steps, "rounds": args.rounds,
                    "load_average_before": load_before}
    for kind, amount in (("first_touch", args.megabytes), ("training_steps", args.steps)):
        seconds: dict[str, list[float]] = {"default": [], "configured": []}
        for _ in range(args.rounds):
            for setting in seconds:
                seconds[setting].append(round(run(kind, setting == "configured", amount), 3))
        medians = {k: statistics.median(v) for k, v in seconds.items()}
        result[kind] = {"seconds_per_round": seconds, "median_seconds": medians,
                        "default_over_configured": round(medians["default"] / medians["configured"], 2)}
    result["load_average_after"] = os.getloadavg()
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
