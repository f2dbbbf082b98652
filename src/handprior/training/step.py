"""One optimizer step's gradient, computed by single-threaded worker processes on shards of the batch.

Why not torch's intra-op threads: the model's ops are small (a 64 px CNN per camera; the largest activation of a
batch of 64 is 8 MB), so with two intra-op threads every one of the ~1,000 kernels of a step is split in two and
joined again, and each join waits for the slower thread — on a machine whose two cores are shared with other
processes that thread is often descheduled, and two threads ran at a fraction of one thread's speed.

Why processes, not threads: worker threads, each running whole forward/backward passes on its own shard, reached
1.6× one worker on two cores, while two independent training processes reached 1.9–2.0× — the threads contend
for the interpreter lock that autograd's Python side takes ~1,000 times a step. So worker 0 is the calling process
(it computes on ``model`` itself) and every other worker is a spawned process with one torch thread and its own
replica of the model. The replicas' weights and each worker's gradient live in shared memory: before a step the
main process copies the weights into the shared buffer and each worker's shard (≈ 1 MB of uint8 images) into that
worker's shared input buffers, and sends it only the word to start (pickling the shard through a pipe took 24 ms
of a 230 ms W step, during which the worker waited); after it, it adds the workers' gradients to the model's in
worker order, so a run is deterministic. Every op of the model is per sample except the weight gradients' sums,
so sharding changes the result only by float rounding.

An ensemble (:class:`~handprior.training.ensemble.Ensemble`, ``train --seeds K``) is sharded the same way: its batch
has a member axis after the sample axis, so a worker computes its rows of every member, and the workers
synchronise once per step for all K members.

Precision: ``bf16`` runs the forward pass under CPU autocast (bfloat16 matmuls and convolutions, on oneDNN's
AMX / AVX-512-BF16 kernels where the CPU has them; weights, optimizer state and the loss stay float32);
``fp32`` is the plain float32 model. Which one a run uses is :func:`handprior.numerics.choose_precision`'s call.
"""

from __future__ import annotations

import traceback

import numpy as np
import torch
import torch.multiprocessing as mp
import torch.nn.functional as F

from handprior.errors import InputError
from handprior.memory import configure_process_memory
from handprior.numerics import PRECISIONS, Precision
from handprior.policies.builtin import BuiltinModel
from handprior.policies.builtin_config import BuiltinConfig
from handprior.threads import make_single_threaded
from handprior.training.data import Batch
from handprior.training.ensemble import build_model, members_of

WORKER_POLL_S = 1.0
"""How often the main process checks that a worker it waits for is still alive, seconds."""


def shard_bounds(batch_size: int, workers: int) -> list[tuple[int, int]]:
    """Contiguous [start, end) rows per worker, sizes differing by at most one; empty shards are dropped."""
    edges = np.linspace(0, batch_size, min(workers, batch_size) + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def shard_loss(model: torch.nn.Module, batch: Batch, elements: int, precision: Precision) -> list[float]:
    """Back-propagate the shard's share of the batch loss (its L1 sum / ``elements``, a member's elements in the
    whole batch) into ``model``'s gradients (replacing them); returns that share, one value per member (one for a
    single model). An ensemble's members run one after the other, each on its position of the member axis."""
    model.zero_grad(set_to_none=True)
    if batch.members is None:
        return [_member_loss(model, batch, elements, precision)]
    return [_member_loss(model.member(k), batch.member(k), elements, precision) for k in range(batch.members)]


def _member_loss(model: BuiltinModel, batch: Batch, elements: int, precision: Precision) -> float:
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
        prediction = model(batch.images, batch.state, batch.task).chunk
    loss = F.l1_loss(prediction.float(), batch.target, reduction="sum") / elements
    loss.backward()
    return loss.item()


def _flat_views(flat: torch.Tensor, like: list[torch.Tensor]) -> list[torch.Tensor]:
    views, offset = [], 0
    for tensor in like:
        views.append(flat[offset:offset + tensor.numel()].view_as(tensor))
        offset += tensor.numel()
    return views


def _serve(
    conn, config: BuiltinConfig, members: int | None, weights: torch.Tensor, gradient: torch.Tensor,
    precision: Precision,
) -> None:
    """A worker process: build the replica (``members``: :func:`build_model`) on the shared ``weights``, then
    answer shards until ``None`` comes."""
    make_single_threaded()
    configure_process_memory()
    replica = build_model(config, members).train()
    params = list(replica.parameters())
    for param, view in zip(params, _flat_views(weights, params)):
        param.data = view
    gradients = _flat_views(gradient, params)
    inputs: dict[str, torch.Tensor] = {}
    while (message := conn.recv()) is not None:
        buffers, elements = message
        if buffers is not None:  # the first shard, or one of a new shape
            inputs = buffers
        try:
            batch = Batch.from_tensors(inputs)
            loss = shard_loss(replica, batch, elements, precision)
            has_grad = []
            for param, view in zip(params, gradients):
                has_grad.append(param.grad is not None)
                view.copy_(param.grad) if param.grad is not None else view.zero_()
            conn.send(("gradient", loss, has_grad))
        except Exception:
            conn.send(("error", traceback.format_exc(), None))


class _WorkerProcess:
    """One spawned gradient worker and its shared gradient buffer; it reads the weights from ``weights``, a
    shared buffer of every parameter of ``model`` back to back (filled by :class:`ShardedStep` before each step)."""

    def __init__(self, model: torch.nn.Module, weights: torch.Tensor, precision: Precision, index: int) -> None:
        self.index = index
        self.gradient = torch.zeros_like(weights).share_memory_()
        self._inputs: dict[str, torch.Tensor] | None = None
        self._gradients = _flat_views(self.gradient, list(model.parameters()))
        context = mp.get_context("spawn")
        self._conn, child = context.Pipe()
        args = (child, model.config, members_of(model), weights, self.gradient, precision)
        self.process = context.Process(target=_serve, args=args, name=f"handprior-train-worker-{index}", daemon=True)
        self.process.start()
        child.close()

    def submit(self, shard: Batch, elements: int) -> None:
        """Copy ``shard`` into the worker's shared input buffers (sent to it once, and again if the shard's shapes
        change) and start its step."""
        tensors = shard.tensors()
        shapes = {name: x.shape for name, x in tensors.items()}
        changed = self._inputs is None or shapes != {name: x.shape for name, x in self._inputs.items()}
        if changed:
            self._inputs = {name: torch.empty_like(x).share_memory_() for name, x in tensors.items()}
        for name, x in tensors.items():
            self._inputs[name].copy_(x)
        try:
            self._conn.send((self._inputs if changed else None, elements))
        except (BrokenPipeError, ConnectionResetError):
            self._died()

    def add_gradient_to(self, params: list[torch.Tensor]) -> list[float]:
        """Wait for the worker's shard; add its gradient to ``params``' and return its loss shares (per member)."""
        while not self._conn.poll(WORKER_POLL_S):
            if not self.process.is_alive():
                self._died()
        kind, value, has_grad = self._conn.recv()
        if kind != "gradient":  # "error": the worker's traceback
            raise RuntimeError(f"training worker {self.index} failed:\n{value}")
        with torch.no_grad():
            for param, mine, used in zip(params, self._gradients, has_grad):
                if not used:
                    continue
                if param.grad is None:
                    param.grad = mine.clone()
                else:
                    param.grad.add_(mine)
        return value

    def _died(self) -> None:
        self.process.join(timeout=WORKER_POLL_S)
        raise RuntimeError(f"training worker {self.index} died (exit code {self.process.exitcode}); run the same "
                           "command again to resume from the last checkpoint")

    def close(self) -> None:
        if self.process.is_alive():
            try:
                self._conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            self.process.join(timeout=10)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self._conn.close()


class ShardedStep:
    """Computes the L1 loss of a batch and leaves its gradient in ``model``'s ``.grad`` (ready for the optimizer).

    Args:
        model: the trained :class:`BuiltinModel` or :class:`~handprior.training.ensemble.Ensemble` (worker 0, the
            calling process, computes on it directly; the others on replicas that get its weights before every
            step).
        workers: number of shards (1: the whole batch in the calling process; more: ``workers − 1`` processes
            are started here and stopped by :meth:`close`).
        precision: ``fp32`` or ``bf16`` (see the module docstring).
    """

    def __init__(self, model: torch.nn.Module, workers: int = 1, precision: Precision = "fp32") -> None:
        if workers < 1:
            raise InputError(f"workers {workers}: must be ≥ 1")
        if precision not in PRECISIONS:
            raise InputError(f"precision {precision!r}: use one of {', '.join(PRECISIONS)}")
        self.model = model
        self.workers = int(workers)
        self.precision = precision
        self._params = list(model.parameters())
        configure_process_memory()  # the worker processes inherit it
        self._weights = torch.zeros(sum(p.numel() for p in self._params)).share_memory_() if workers > 1 else None
        self._processes: list[_WorkerProcess] = []
        try:
            self._processes = [_WorkerProcess(model, self._weights, precision, i) for i in range(1, self.workers)]
        except BaseException:
            self.close()
            raise
        # One torch thread in the calling process too, also with one worker: two trainings side by side on two
        # cores (the demo's) would otherwise run four threads, and each ran at a fifth of its speed alone.
        torch.set_num_threads(1)

    def close(self) -> None:
        for worker in self._processes:
            worker.close()
        self._processes = []

    def __enter__(self) -> ShardedStep:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __call__(self, batch: Batch) -> list[float]:
        """Loss of ``batch`` (the mean over every sample, joint and chunk row), one per member (one for a single
        model); gradients in ``model``."""
        own, *others = shard_bounds(len(batch.state), self.workers)
        elements = batch.target.numel() // (batch.members or 1)
        used = self._processes[:len(others)]
        if used:
            torch.cat([p.detach().reshape(-1) for p in self._params], out=self._weights)
        for worker, (a, b) in zip(used, others):
            worker.submit(batch.rows(slice(a, b)), elements)
        losses = np.array(shard_loss(self.model, batch.rows(slice(*own)), elements, self.precision))
        for worker in used:
            losses += worker.add_gradient_to(self._params)
        return losses.tolist()
