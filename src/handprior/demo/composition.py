"""The training-composition study (``demo --configs``): the stand-in dataset groups, the chosen Table II
configurations trained by name (``train --config``) and evaluated on the 17 poses × left/center/right into their
own store ``runs/composition`` (same seed, so episode k pairs with episode k of the main run).

A1 and A2 are the A-group's diversified_H and diversified_W when trained alike (:func:`reused_configurations`):
then they are neither trained nor evaluated again, and the study file maps them to those recipes in the main run.
"""

from __future__ import annotations

from pathlib import Path

from handprior.demo.base import DemoBase
from handprior.demo.design import POLICY_DIVERSIFIED_H, POLICY_DIVERSIFIED_W, DemoSizes, Recipe
from handprior.errors import InputError
from handprior.vocabulary import TABLE2_CONFIGURATIONS

CONFIGURATION_LETTERS = {letter: tuple(c for c in TABLE2_CONFIGURATIONS if c[0].lower() == letter)
                         for letter in dict.fromkeys(c[0].lower() for c in TABLE2_CONFIGURATIONS)}
"""``demo --configs`` letters → the Table II configurations of that group (a: A1, A2; b: B1–B3; c: C1, C2; d; e)."""
A_GROUP_CONFIGURATIONS = {"A1": POLICY_DIVERSIFIED_H, "A2": POLICY_DIVERSIFIED_W}
"""Table II's A1 (P_sim, high camera) and A2 (P_sim, high + wrist) are the A-group's diversified recipes:
``train --config A1 --groups G`` trains on G's P_sim, which the demo's groups take from its diversified dataset
(``collect-groups --reuse P_sim=…``), as H (A1) or W (A2), alone, so at its natural ratio (the whole mixture),
with the same image size, seed and every other setting at ``train``'s default. What differs is only recorded:
the checkpoint's ``mixture.json`` names the configuration, and the dataset path is spelled resolved."""


def parse_configs(text: str) -> tuple[str, ...]:
    """``a,b,c,d,e`` (group letters, any subset and order), single IDs (``A1``, ``c1``) or ``all`` → the
    configurations in Table II order (``ValueError`` names what is neither a group nor an ID)."""
    tokens = [part.strip() for part in text.split(",") if part.strip()]
    if [t.lower() for t in tokens] == ["all"]:
        return TABLE2_CONFIGURATIONS
    ids = {c.lower(): c for c in TABLE2_CONFIGURATIONS}
    unknown = [t for t in tokens if t.lower() not in CONFIGURATION_LETTERS and t.lower() not in ids]
    if unknown or not tokens:
        raise InputError(f"--configs {text!r}: {', '.join(map(repr, unknown)) or 'nothing'} is not a configuration "
                         f"group or ID; give letters among {','.join(CONFIGURATION_LETTERS)}, IDs among "
                         f"{','.join(TABLE2_CONFIGURATIONS)} (comma-separated) or all")
    chosen = {c for t in tokens for c in CONFIGURATION_LETTERS.get(t.lower(), (ids.get(t.lower()),)) if c}
    return tuple(c for c in TABLE2_CONFIGURATIONS if c in chosen)


def reused_configurations(sizes: DemoSizes, configs: tuple[str, ...]) -> dict[str, str]:
    """The chosen configurations that equal an A-group recipe (:data:`A_GROUP_CONFIGURATIONS`) → that recipe.
    Only with the A-group's optimiser steps: ``config_train_steps`` other than ``train_steps`` trains A1 and A2
    for that many steps, which is another recipe, so they are trained and evaluated as before."""
    if (sizes.config_train_steps or sizes.train_steps) != sizes.train_steps:
        return {}
    return {c: recipe for c, recipe in A_GROUP_CONFIGURATIONS.items() if c in configs}


def configuration_recipe(sizes: DemoSizes, configuration: str) -> Recipe:
    """A configuration the composition study trains, with its ``config_seeds`` training seeds."""
    return Recipe(configuration, tuple(range(sizes.config_seeds)))


def table2_groups(root: Path) -> dict[str, list[str]]:
    """The ``train --groups`` file of the groups ``collect-groups`` wrote under ``root``: each group's dataset
    paths (``groups.json`` lists them as ``--dataset PATH:FORMAT``; a configuration decides the formats)."""
    from handprior.designs.groups import load_manifest

    manifest = load_manifest(root)
    return {group: [arg.rpartition(":")[0] for arg in row["dataset_args"]] for group, row in manifest["groups"].items()}


class CompositionSteps(DemoBase):
    """The composition steps of :class:`~handprior.demo.pipeline.Demo`."""

    def _trained_configurations(self) -> tuple[str, ...]:
        reused = reused_configurations(self.sizes, self.configs)
        return tuple(c for c in self.configs if c not in reused)

    def _composition(self) -> None:
        """The groups, each chosen configuration that is not an A-group recipe trained by name, and all of them
        evaluated on the 17 poses × left/center/right (one step per set of configurations: the store resumes and
        adds only the policies it lacks)."""
        for configuration, recipe in reused_configurations(self.sizes, self.configs).items():
            self.log(f"[reuse] {configuration} is the A-group's {recipe} (same data and settings): not trained "
                     "or evaluated again")
        trained = self._trained_configurations()
        if not trained:
            return
        # P_sim and P_real are the diversified and real designs this demo has collected already: reuse them.
        self._step("collect_groups", ["collect-groups", "--out", self.groups, *(["--quick"] if self.sizes.quick_groups
                                                                               else []),
                                      "--reuse", f"P_sim={self.data / 'diversified'}",
                                      "--reuse", f"P_real={self.data / 'real'}",
                                      "--workers", self.workers, "--image-size", self.sizes.image_size])
        groups = self._save_json("groups/table2_groups.json", table2_groups(self.groups))
        recipes = [configuration_recipe(self.sizes, name) for name in trained]
        self._train_side_by_side([
            training for recipe in recipes
            for training in self._recipe_trainings(recipe, ["--config", recipe.name, "--groups", groups],
                                                   self.sizes.config_train_steps, prefix="train_config")])
        self._step(f"eval_composition_{'-'.join(trained)}", [
            *self._eval_args(self.composition_run, self.sizes.eval_episodes, "left,center,right"),
            "--no-representations", *self._policy_args(*(c for r in recipes for c in r.checkpoints)),
        ])
