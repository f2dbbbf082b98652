"""K training seeds of one configuration trained as one run (``handprior train --seeds K``).

The members share everything that does not depend on the seed: the datasets decoded once, the normalization, one
process with one pool of gradient workers (:class:`~handprior.training.step.ShardedStep`) that synchronises once
per step for all members, and one fused AdamW call over every member's parameters (AdamW is elementwise, so that
is exactly K independent optimizers with the same schedule). Each member keeps what the seed decides: its initial
weights (drawn after ``torch.manual_seed(seed)``, as a single run draws them), its sampler stream and its image
shifts, so member ``s`` sees the batches a single run with ``--seed s`` sees.

The members' batches travel as one :class:`~handprior.training.data.Batch` with a member axis after the sample
axis, (B, K, …), so a worker's shard (rows of the sample axis) holds its rows of every member.

Why the members' networks run one after the other and not as one vmapped network: ``torch.func.vmap`` over the
stacked weights turns each convolution into a grouped one, and oneDNN's grouped convolutions (bf16 and fp32) were
no faster than K separate ones (1.0–1.7× slower per layer, 23 Dec), while vmap's fallbacks for attention and
GroupNorm's reshapes made a vmapped K = 3 step 4.2× the CPU time of one member's. The convolutions are more than
two thirds of a step's CPU time and their work grows with K whatever the layout, so that share cannot be saved.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from handprior.policies.builtin import BuiltinModel
from handprior.policies.builtin_config import BuiltinConfig
from handprior.training.data import Batch

def seeded_model(config: BuiltinConfig, seed: int) -> BuiltinModel:
    """The initial weights a run with ``seed`` starts from."""
    torch.manual_seed(seed)
    return BuiltinModel(config)


class Ensemble(nn.Module):
    """K :class:`BuiltinModel` s of one config, one module for the optimizer, the workers' shared weights and the
    training state: its ``state_dict`` is ``models.<k>.<name of the single model>``; :meth:`member` is member k.

    It has no forward pass of its own: :func:`~handprior.training.step.shard_loss` runs each member's forward and
    backward pass on its position of the batch's member axis in turn, so that only one member's activations are
    alive at a time, as in a single run (one backward pass over all K members' graphs was no faster)."""

    def __init__(self, config: BuiltinConfig, models: Sequence[BuiltinModel]) -> None:
        super().__init__()
        self.config = config
        self.models = nn.ModuleList(models)

    @property
    def members(self) -> int:
        return len(self.models)

    def member(self, k: int) -> BuiltinModel:
        return self.models[k]


def build_model(config: BuiltinConfig, members: int | None) -> nn.Module:
    """A model of ``config`` with any weights: a :class:`BuiltinModel` (``members`` ``None``) or an ensemble."""
    if members is None:
        return BuiltinModel(config)
    return Ensemble(config, [BuiltinModel(config) for _ in range(members)])


def members_of(model: nn.Module) -> int | None:
    """``model``'s member count, ``None`` for a single model."""
    return model.members if isinstance(model, Ensemble) else None


def stack_batches(batches: Sequence[Batch]) -> Batch:
    """The members' batches as one batch with a member axis after the sample axis."""
    def stack(values: list[torch.Tensor]) -> torch.Tensor:
        return torch.stack(values, 1)

    first = batches[0]
    return Batch(
        images={c: stack([b.images[c] for b in batches]) for c in first.images},
        state=stack([b.state for b in batches]),
        target=stack([b.target for b in batches]),
        task=None if first.task is None else stack([b.task for b in batches]),
    )


def member_optimizer_state(state: dict, k: int, parameters: int) -> dict:
    """Member k's share of the ensemble optimizer's ``state_dict`` as a single run's optimizer would hold it.

    The ensemble optimizer has one parameter group over the members' parameters in order, ``parameters`` each."""
    group, = state["param_groups"]
    offset = k * parameters
    return {
        "state": {i - offset: v for i, v in state["state"].items() if offset <= i < offset + parameters},
        "param_groups": [{**group, "params": list(range(parameters))}],
    }
