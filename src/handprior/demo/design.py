"""The study's design: how big each part is (:class:`DemoSizes`, the one home of the demo's sizes and seeds), which
recipes are trained with which training seeds (:class:`Recipe`, :func:`study_recipes`) and which episode indices
each decision and each test uses (:func:`probe_episode_ranges`).

Light on purpose (no numpy, no simulator): ``handprior demo --help`` reads its defaults from here.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from handprior.demo.controls import ControlsSizes
from handprior.errors import InputError
from handprior.vocabulary import SEED_MARK

POLICY_COUPLED_H = "coupled_H"
POLICY_COUPLED_W = "coupled_W"
POLICY_DIVERSIFIED_H = "diversified_H"
POLICY_DIVERSIFIED_W = "diversified_W"
POLICY_AUGMENTED_H = "augmented_H"
POLICY_SHAM_H = "sham_H"
"""The augmentation's control: diversified_H retrained with as many added episodes at poses far from the weak one."""
EXPERT = "expert"
"""The scripted expert's name in the main run: the reference column of Fig. 2a (what is achievable per pose)."""
A_GROUP = (POLICY_COUPLED_H, POLICY_COUPLED_W, POLICY_DIVERSIFIED_H, POLICY_DIVERSIFIED_W)
"""The paper's A group: A1 (high camera) and A2 (high + wrist cameras), before and after pose diversification."""
W_POLICIES = (POLICY_COUPLED_W, POLICY_DIVERSIFIED_W)
SENSITIVITY_FILES = {"open_loop": "open_loop.json", "risk": "risk.json", "sweep": "sweep/sweep.json"}
"""The pose-sensitivity results under ``DEMO_DIR/sensitivity`` that the report reads (study.json: sensitivity)."""
MAX_SEEDS = 100
"""The most training seeds per recipe ``demo --seeds`` takes: each seed is a whole training (a bound against typos)."""


@dataclass(frozen=True)
class DemoSizes:
    """How big each part of the study is (episodes are per pose × apple location unless stated).

    Attributes:
        coupled_episodes: per part and location of the coupled design (``None``: the design's own, 306 in all).
        diversified_episodes: pose01–08 × apple left/right.
        real_episodes: the stand-in real set.
        augment_episodes: each augmentation pose × apple left/right (the sham adds as many at its poses).
        train_steps: optimiser steps of each built-in policy.
        eval_episodes: each trained checkpoint × the 17 poses × left/center/right (indices 0..eval_episodes−1: the
            main evaluation, on which the probes' poses are chosen); a recipe with K checkpoints gets K times as
            many per cell.
        probe_episodes: swaps and wrist masks, per pose × apple left/right, on fresh episode indices after the
            main evaluation's (the confirmation episodes: only these enter the probes' verdicts).
        augment_eval_episodes: before/after/sham at the augmented pose, per location and compared checkpoint,
            fresh indices likewise.
        image_size: camera images, pixels (collection and evaluation).
        seeds: K, the training seeds of each A-group recipe (:func:`study_recipes`).
    """

    coupled_episodes: int | None
    diversified_episodes: int
    real_episodes: int
    augment_episodes: int
    train_steps: int
    eval_episodes: int
    probe_episodes: int
    augment_eval_episodes: int
    image_size: int = 64
    seeds: int = 1
    config_train_steps: int | None = None
    """Optimiser steps of each Table II configuration (``None``: ``train_steps``): nine policies to train."""
    config_seeds: int = 1
    """Training seeds of each Table II configuration the composition study trains (A1 and A2, when they equal the
    A-group's diversified_H and diversified_W, come from the A-group with its seeds: :func:`reused_configurations`)."""
    controls: ControlsSizes | None = None
    """The controls of the causal test (:mod:`handprior.demo.controls`: scripted priors and the learned prior's
    dose–response, into ``runs/controls``); ``None``: none."""
    quick_groups: bool = True
    """The composition study's auxiliary tasks at ``collect-groups --quick`` sizes instead of the full ones (13
    tasks × 48 episodes); P_sim and P_real are the demo's diversified and real datasets either way."""

    def with_overrides(self, overrides: dict) -> DemoSizes:
        """These sizes with the fields of ``overrides`` (``demo --sizes FILE``'s JSON object) replaced; ``controls``
        is ``null`` (no controls) or an object of :class:`~handprior.demo.controls.ControlsSizes` fields.
        ``TypeError`` names an unknown field."""
        overrides = dict(overrides)
        if isinstance(overrides.get("controls"), dict):
            controls = overrides["controls"]
            overrides["controls"] = ControlsSizes(**{k: tuple(v) if k == "shares" else v for k, v in controls.items()})
        return dataclasses.replace(self, **overrides)

    def with_seeds(self, seeds: int) -> DemoSizes:
        """These sizes with ``seeds`` training seeds per A-group recipe and the evaluation episodes re-allocated
        across the checkpoints: each recipe keeps (at least) its episodes per cell, ``eval_episodes × seeds`` in the
        main evaluation and ``augment_eval_episodes × seeds`` at the augmented pose, split evenly (rounded up)."""
        if not 1 <= seeds <= MAX_SEEDS:
            raise InputError(f"--seeds {seeds}: give 1 to {MAX_SEEDS} training seeds per recipe")

        def split(per_checkpoint: int) -> int:
            return max(1, math.ceil(per_checkpoint * self.seeds / seeds))

        return dataclasses.replace(self, seeds=seeds, eval_episodes=split(self.eval_episodes),
                                   augment_eval_episodes=split(self.augment_eval_episodes))


QUICK = DemoSizes(
    coupled_episodes=6, diversified_episodes=3, real_episodes=2, augment_episodes=3,
    train_steps=1000, eval_episodes=1, probe_episodes=3, augment_eval_episodes=4, seeds=1,
    controls=ControlsSizes(teleop_episodes=8, train_steps=1000, episodes=4),
)
"""``demo --quick``: the same pipeline at sizes that finish in 11–23 minutes on 2 cores (README; policies are weak; one
seed per recipe, but for diversified_H, which needs a second for the augmentation's selection split)."""
FULL = DemoSizes(
    coupled_episodes=None, diversified_episodes=19, real_episodes=24, augment_episodes=19,
    train_steps=4000, eval_episodes=4, probe_episodes=20, augment_eval_episodes=5, quick_groups=False, seeds=5,
    controls=ControlsSizes(teleop_episodes=48, train_steps=4000, episodes=20),
)
"""The paper's dataset sizes (306 coupled, 304 diversified episodes) with K = 5 training seeds per recipe
(docs/running.md, "Training seeds"). K = 5 because the calibration of the recipe findings (``benchmarks/
verdict_calibration.py``: between-checkpoint SD 5 points, 10 per pose) gives the paper's wrist
benefit (+15.3 points) 65 % power at K = 3 and 75 % at K = 4 with 4 episodes per checkpoint × cell, and 92 % at
K = 5 (at K = 3 no number of episodes reaches 80 %: a t test on 3 checkpoint means a side has df 4). A recipe's
episodes per cell are re-allocated across its checkpoints: 4 per checkpoint, 20 per recipe × pose × location (one
checkpoint had 14: ``handprior plan`` puts 14 at what detects teleop_default's H_prior +0.25 against 0 with 80 %
power after Holm over 3 policies, and 4 at what a +15-point success difference over 17 poses × 3 sides needs when
checkpoints do not differ, so with a between-checkpoint SD of ~5 points the episodes are better spent on
checkpoints). 20 confirmation episodes per side on the seed-0 checkpoints detect the both-wrist mask's 60 → 20 %
(40 pairs, 28 needed), the same-side mask's 87.5 → 31 % (20 pairs, 15 needed) and the swap's 87.5 → 0 % (8
needed); 5 per location and compared checkpoint at the augmented pose, 25 per recipe (one checkpoint had 20: 30 →
75 % needs 24 pairs)."""


@dataclass(frozen=True)
class Recipe:
    """A training recipe and the training seeds it is trained with, one checkpoint each.

    A recipe trained once with seed 0 is its checkpoint (name ``name``, directory ``policies/<name>``, as before
    seeds existed); otherwise each seed's checkpoint is ``<name>@seed<s>`` in ``policies/<name>/seed<s>``."""

    name: str
    seeds: tuple[int, ...]

    @property
    def replicated(self) -> bool:
        return self.seeds != (0,)

    def checkpoint(self, seed: int) -> str:
        if seed not in self.seeds:
            raise InputError(f"recipe {self.name}: no seed {seed} (it has {', '.join(map(str, self.seeds))})")
        return f"{self.name}{SEED_MARK}{seed}" if self.replicated else self.name

    @property
    def checkpoints(self) -> tuple[str, ...]:
        return tuple(self.checkpoint(s) for s in self.seeds)

    @property
    def first(self) -> str:
        """The checkpoint of the recipe's first seed: the one probes and choices use (seed 0 where it exists)."""
        return self.checkpoint(self.seeds[0])


def checkpoint_directory(policies: Path, checkpoint: str) -> Path:
    """Where checkpoint ``checkpoint`` (:meth:`Recipe.checkpoint`) is trained under ``policies``."""
    recipe, mark, seed = checkpoint.partition(SEED_MARK)
    return policies / recipe / f"seed{seed}" if mark else policies / checkpoint


def study_recipes(sizes: DemoSizes) -> dict[str, Recipe]:
    """The main study's recipes and their seeds, K = ``sizes.seeds``:

    * coupled_H, coupled_W, diversified_W: seeds 0..K−1;
    * diversified_H: seeds 0..K. Seed 0 chooses the pose to augment (its weakest in the main run); seeds 1..K,
      trained independently of that choice, are compared with augmented_H and sham_H, so a pose that is weak by
      the chance of one checkpoint (checkpoint × pose noise) does not regress to the mean as an "effect";
    * augmented_H, sham_H: seeds 1..K, the same seeds as the diversified_H checkpoints they are compared with.
    """
    k = sizes.seeds
    replicated = {name: tuple(range(k)) for name in (POLICY_COUPLED_H, POLICY_COUPLED_W, POLICY_DIVERSIFIED_W)}
    replicated[POLICY_DIVERSIFIED_H] = tuple(range(k + 1))
    replicated[POLICY_AUGMENTED_H] = replicated[POLICY_SHAM_H] = tuple(range(1, k + 1))
    return {name: Recipe(name, seeds) for name, seeds in replicated.items()}


def augmentation_split(recipes: dict[str, Recipe]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(the diversified_H checkpoints the augmented pose is chosen on, those compared with augmented_H and sham_H)."""
    before, after = recipes[POLICY_DIVERSIFIED_H], recipes[POLICY_AUGMENTED_H]
    compared = tuple(before.checkpoint(s) for s in after.seeds)
    return tuple(c for c in before.checkpoints if c not in compared), compared


def probe_episode_ranges(sizes: DemoSizes) -> dict:
    """Half-open episode-index ranges: ``main`` (the main evaluation, which chooses the probes' poses), and for
    the probes (swaps, wrist masks) and the augmentation their selection (= main) and confirmation ranges."""
    main = [0, sizes.eval_episodes]

    def confirmed(n: int) -> dict:
        return {"selection_episodes": main, "confirmation_episodes": [sizes.eval_episodes, sizes.eval_episodes + n]}

    return {"main": main, "probes": confirmed(sizes.probe_episodes),
            "augmentation": confirmed(sizes.augment_eval_episodes)}
