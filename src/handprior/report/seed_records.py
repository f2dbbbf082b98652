"""The records of a recipe finding (:mod:`handprior.report.recipes`): the checkpoints behind it, their summaries,
the per-seed effects, the between-seed SD, the prediction interval for a new training run and the seed-fragile
flag. Plain data, so that the findings, the report's seeds section and report.json share one form.

**Seed-fragile** (:func:`fragile_reason`): the seeds disagree about the claim — some seed's one-checkpoint test
claims the effect in one direction and another's in the other, or the pooled 95 % interval excludes 0 while the
95 % prediction interval for a new training run holds it (a new run of the recipe could show no effect, or the
opposite one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from handprior.vocabulary import CONTRADICTED, SUPPORTED

RECIPE, CHECKPOINT = "recipe", "checkpoint"
"""A finding's scope: about a training recipe, or about one trained checkpoint."""
CHECKPOINT_UNIT, EPISODE_UNIT = "checkpoint", "episode"
"""The unit of a finding's test: the checkpoint (K ≥ 2 per recipe), or the episode (pair)."""


@dataclass(frozen=True)
class SeedEffect:
    """One seed's comparison (checkpoint against checkpoint) and the verdict its own test gives alone."""

    label: str
    estimate: float
    ci95: tuple[float, float]
    p_value: float
    n: int
    verdict: str

    def json(self) -> dict:
        return {"label": self.label, "estimate": _number(self.estimate), "ci95": [_number(x) for x in self.ci95],
                "p_value": _number(self.p_value), "n": self.n, "verdict": self.verdict}


@dataclass(frozen=True)
class RecipeDetail:
    """The checkpoints behind a recipe finding and what the seeds say.

    ``groups``: (recipe, its checkpoints used) per compared recipe; ``values``: per group its checkpoints'
    summaries; ``k``: the fewest checkpoints of a group (1: the finding describes one checkpoint);
    ``needed_k``: the checkpoints per recipe the paper's effect would need (80 % power; ``None``: not computed);
    ``excluded``: checkpoints left out (the augmentation's selection checkpoints)."""

    groups: tuple[tuple[str, tuple[str, ...]], ...]
    values: tuple[tuple[float, ...], ...]
    k: int
    method: str
    seeds: tuple[SeedEffect, ...]
    between_sd: float = math.nan
    prediction: tuple[float, float] | None = None
    pooled: tuple[float, tuple[float, float]] | None = None
    """(estimate, 95 % interval) of the checkpoint-unit test."""
    needed_k: int | None = None
    excluded: tuple[str, ...] = ()

    @property
    def unit(self) -> str:
        return CHECKPOINT_UNIT if self.k >= 2 else EPISODE_UNIT

    @property
    def fragile(self) -> str:
        return fragile_reason(self)

    def json(self) -> dict:
        return {"groups": [{"recipe": r, "checkpoints": list(c), "values": [_number(v) for v in values]}
                           for (r, c), values in zip(self.groups, self.values)],
                "k": self.k, "unit": self.unit, "method": self.method, "seeds": [s.json() for s in self.seeds],
                "between_sd": _number(self.between_sd),
                "prediction95": None if self.prediction is None else [_number(x) for x in self.prediction],
                "pooled": None if self.pooled is None else {"estimate": _number(self.pooled[0]),
                                                            "ci95": [_number(x) for x in self.pooled[1]]},
                "needed_k": self.needed_k, "excluded": list(self.excluded), "seed_fragile": self.fragile or None}


def fragile_reason(detail: RecipeDetail) -> str:
    """Why the seeds disagree ("" when they do not, or with fewer than two seeds): see the module docstring."""
    verdicts = {s.verdict for s in detail.seeds}
    if len(detail.seeds) >= 2 and {SUPPORTED, CONTRADICTED} <= verdicts:
        return "one seed's own test supports the effect and another's contradicts it"
    if detail.pooled is not None and detail.prediction is not None and detail.k >= 2:
        lo, hi = detail.pooled[1]
        plo, phi = detail.prediction
        if all(math.isfinite(x) for x in (lo, hi, plo, phi)) and not lo <= 0 <= hi and plo <= 0 <= phi:
            return ("the pooled interval excludes 0 but the prediction interval for a new training run holds it: "
                    "a new run of the recipe could show no effect")
    return ""


def _number(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None
