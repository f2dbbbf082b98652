"""One optimizer step's gradient, computed by single-threaded workers on shards of the batch.

Why not torch's intra-op threads: the model's ops are small (a 64 px CNN per camera; the largest activation of a
batch of 64 is 8 MB), so with two intra-op threads every one of the ~1,000 kernels of a step is split in two and
joined again, and each join waits for the slower thread — on a machine whose two cores are shared with other
processes that thread is often descheduled, and two threads ran at a fraction of one thread's speed. Here each
worker runs whole forward/backward passes on its own shard with one torch thread, on its own replica of the
model; the workers meet once per step, when the main thread adds their gradients (in a fixed order, so a run is
deterministic) into the model the optimizer updates. Every op of the model is per sample except the weight
gradients' sums, so sharding changes the result only by float rounding.

Precision: ``bf16`` runs the forward pass under CPU autocast (bfloat16 matmuls and convolutions, on oneDNN's
AMX / AVX-512-BF16 kernels where the CPU has them; weights, optimizer state and the loss stay float32);
``fp32`` is the plain float32 model.
"""

from __future__ import annotations

import copy
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F

from handprior.policies.builtin import BuiltinModel
from handprior.training.data import Batch

Precision = Literal["fp32", "bf16"]
PRECISIONS: tuple[Precision, ...] = ("fp32", "bf16")


def bf16_is_fast() -> bool:
    """Whether this CPU has native bfloat16 instructions (AMX or AVX-512-BF16, read from ``/proc/cpuinfo``), where
    ``bf16`` pays off; elsewhere oneDNN emulates bfloat16 and it may be slower than fp32."""
    if not torch.backends.mkldnn.is_available():
        return False
    try:
        flags = set(Path("/proc/cpuinfo").read_text().split())
    except OSError:  # not Linux: no cheap way to tell, so the safe precision
        return False
    return bool(flags & {"amx_bf16", "avx512_bf16"})


def default_precision() -> Precision:
    """``bf16`` on a CPU with native bfloat16 (:func:`bf16_is_fast`), else ``fp32``. The recipe trained with bf16
    (and ReLU CNNs) reached 154/160 closed-loop successes on pose01–08 × L/R (96.2 %, Wilson [92.1, 98.3]) against
    the fp32 recipe's 151/160 (94.4 % [89.7, 97.0]), at about 1.24× the samples per CPU-second."""
    return "bf16" if bf16_is_fast() else "fp32"


def shard_bounds(batch_size: int, workers: int) -> list[tuple[int, int]]:
    """Contiguous [start, end) rows per worker, sizes differing by at most one; empty shards are dropped."""
    edges = np.linspace(0, batch_size, min(workers, batch_size) + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


class ShardedStep:
    """Computes the L1 loss of a batch and leaves its gradient in ``model``'s ``.grad`` (ready for the optimizer).

    Args:
        model: the trained model (worker 0 computes on it directly; the others on replicas synchronized with it
            before every step).
        workers: number of shards / threads (1: the whole batch on the calling thread).
        precision: ``fp32`` or ``bf16`` (see the module docstring).
    """

    def __init__(self, model: BuiltinModel, workers: int = 1, precision: Precision = "fp32") -> None:
        if workers < 1:
            raise ValueError(f"workers {workers}: must be ≥ 1")
        if precision not in PRECISIONS:
            raise ValueError(f"precision {precision!r}: use one of {', '.join(PRECISIONS)}")
        self.model = model
        self.workers = int(workers)
        self.precision = precision
        self._replicas = [model] + [copy.deepcopy(model) for _ in range(self.workers - 1)]
        self._pool = ThreadPoolExecutor(self.workers - 1) if self.workers > 1 else None
        if self.workers > 1:
            torch.set_num_threads(1)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()

    def __enter__(self) -> ShardedStep:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __call__(self, batch: Batch) -> float:
        """Loss of ``batch`` (the mean over every sample, joint and chunk row); gradients in ``model``."""
        bounds = shard_bounds(len(batch.state), self.workers)
        elements = batch.target.numel()
        self._synchronize()
        jobs = [
            (replica, batch.rows(slice(a, b)), elements) for replica, (a, b) in zip(self._replicas, bounds)
        ]
        if self._pool is None or len(jobs) == 1:
            losses = [self._backward(*job) for job in jobs]
        else:
            futures = [self._pool.submit(self._backward, *job) for job in jobs[1:]]
            losses = [self._backward(*jobs[0])] + [f.result() for f in futures]
        self._gather(len(jobs))
        return float(sum(losses))

    def _backward(self, replica: BuiltinModel, batch: Batch, elements: int) -> float:
        """The shard's share of the batch loss (its L1 sum / the batch's element count), back-propagated."""
        if self.workers > 1 and torch.get_num_threads() != 1:  # a new thread may start with torch's default
            torch.set_num_threads(1)
        replica.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.precision == "bf16"):
            prediction = replica(batch.images, batch.state, batch.task).chunk
        loss = F.l1_loss(prediction.float(), batch.target, reduction="sum") / elements
        loss.backward()
        return loss.item()

    @torch.no_grad()
    def _synchronize(self) -> None:
        params = list(self.model.parameters())
        for replica in self._replicas[1:]:
            for mine, main in zip(replica.parameters(), params):
                mine.copy_(main)

    @torch.no_grad()
    def _gather(self, used: int) -> None:
        """Add the other workers' gradients to the model's, in worker order."""
        params = list(self.model.parameters())
        for replica in self._replicas[1:used]:
            for main, mine in zip(params, replica.parameters()):
                if mine.grad is None:
                    continue
                if main.grad is None:
                    main.grad = mine.grad.clone()
                else:
                    main.grad.add_(mine.grad)
