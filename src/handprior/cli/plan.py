"""``handprior plan``: how many episodes a comparison needs to detect an effect with 80 % power."""

from __future__ import annotations

import json
from dataclasses import asdict
from typing import Optional

import typer

from handprior.cli import app
from handprior.cli._common import err, input_errors
from handprior.vocabulary import APPLE_LOCATIONS
from handprior.metrics.power import (
    DEFAULT_ALPHA,
    DEFAULT_BETWEEN_CHECKPOINT_SD,
    DEFAULT_H_SD,
    DEFAULT_POSE_SD,
    DEFAULT_POWER,
    plan_h,
    plan_seeds,
    plan_success,
)


@app.command()
def plan(
    success_difference: Optional[float] = typer.Option(None, "--success-difference", help="D: success rate after − "
                                                       "before to detect (e.g. 0.30)."),
    h_difference: Optional[float] = typer.Option(None, "--h-difference", help="E: H_prior difference to detect "
                                                 "(e.g. 0.10)."),
    baseline: float = typer.Option(0.5, "--baseline", min=0.0, max=1.0, help="Success rate before (with "
                                   "--success-difference)."),
    unpaired: bool = typer.Option(False, "--unpaired", help="Independent groups instead of pairs (episode k of both "
                                  "conditions shares seed and placement: paired is the default)."),
    poses: int = typer.Option(1, "--poses", min=1, help="Poses the compared episodes spread over."),
    sides: int = typer.Option(2, "--sides", min=1, max=len(APPLE_LOCATIONS), help="Apple sides per pose (left, "
                              "right)."),
    h_sd: float = typer.Option(DEFAULT_H_SD, "--h-sd", min=1e-6, help="Per-episode H sd within a cell × apple side "
                               "(with --h-difference; measure it from a pilot run)."),
    against_zero: bool = typer.Option(False, "--against-zero", help="One cell's H_prior against 0 instead of two "
                                      "cells against each other."),
    family: int = typer.Option(1, "--family", min=1, help="Tests corrected together (Holm): plans at α / family."),
    alpha: float = typer.Option(DEFAULT_ALPHA, "--alpha", min=1e-6, max=0.5, help="Two-sided level."),
    power: float = typer.Option(DEFAULT_POWER, "--power", min=0.5, max=0.999, help="Power."),
    seeds: Optional[int] = typer.Option(None, "--seeds", min=1, max=50, help="A recipe difference (with "
                                        "--success-difference): for K = 1 … SEEDS checkpoints per recipe, the "
                                        "episodes per checkpoint the recipe test needs."),
    between_sd: float = typer.Option(DEFAULT_BETWEEN_CHECKPOINT_SD, "--between-sd", min=0.0, max=1.0,
                                     help="Between-checkpoint SD of a success rate (with --seeds; the report's "
                                     "seeds section measures it)."),
    pose_sd: float = typer.Option(DEFAULT_POSE_SD, "--pose-sd", min=0.0, max=1.0,
                                  help="SD of a checkpoint's success at one pose beyond its overall offset (with "
                                  "--seeds; averaged over --poses)."),
    as_json: bool = typer.Option(False, "--json", help="Print only JSON on stdout."),
) -> None:
    """Episodes per pose × apple side needed to detect a success difference D (paired or not) or an H_prior
    difference E with the report's own tests; with --seeds, seeds traded against episodes for a recipe
    difference."""
    if (success_difference is None) == (h_difference is None):
        err.print("give exactly one of --success-difference and --h-difference")
        raise typer.Exit(2)
    level = alpha / family
    if seeds is not None:
        if success_difference is None:
            err.print("--seeds plans a recipe's success difference: give --success-difference")
            raise typer.Exit(2)
        with input_errors():
            rows = plan_seeds(success_difference, baseline, seeds, between_sd, level, power, pose_sd=pose_sd,
                              poses=poses)
        _print_seeds(rows, success_difference, baseline, (between_sd, pose_sd, poses), alpha, family, power, as_json)
        return
    with input_errors():
        if success_difference is not None:
            result = plan_success(success_difference, baseline, not unpaired, poses, sides, level, power)
        else:
            result = plan_h(h_difference, h_sd, against_zero, level, power)
    doc = {"schema": "handprior.plan/1", **asdict(result), "alpha": alpha, "family": family, "target_power": power}
    if as_json:
        typer.echo(json.dumps(doc, allow_nan=False))
        return
    effect = (f"a success difference of {success_difference:+.2f} from {baseline:.2f}" if success_difference is not None
              else f"an H_prior difference of {h_difference:.2f}")
    typer.echo(f"To detect {effect} with {power:.0%} power at α = {alpha:g}"
               + (f"/{family}" if family > 1 else "") + f": {result.needed} {result.units}"
               + (f", i.e. {result.per_pose_side} episodes per pose × apple side over {poses} pose(s) × {sides} "
                  "side(s)" if success_difference is not None else "")
               + f" (power there {result.power:.3f}).")
    typer.echo(f"Assumes: {result.assumptions}.")


def _print_seeds(rows, difference: float, baseline: float, noise: tuple[float, float, int], alpha: float,
                 family: int, power: float, as_json: bool) -> None:
    between_sd, pose_sd, poses = noise
    assumptions = (f"t on K checkpoint means per recipe (df 2K − 2), two-sided α = {alpha:g}"
                   + (f"/{family}" if family > 1 else "") + f"; a checkpoint mean varies by the between-checkpoint "
                   f"SD {between_sd:g}, the per-pose SD {pose_sd:g} over {poses} pose(s) and its episodes' binomial "
                   "noise")
    doc = {"schema": "handprior.plan_seeds/1", "difference": difference, "baseline": baseline,
           "between_sd": between_sd, "pose_sd": pose_sd, "poses": poses, "alpha": alpha, "family": family,
           "target_power": power,
           "assumptions": assumptions,
           "rows": [{"checkpoints": r.k, "episodes_per_checkpoint": r.episodes,
                     "episodes_per_recipe": None if r.episodes is None else r.k * r.episodes,
                     "power": r.power} for r in rows]}
    if as_json:
        typer.echo(json.dumps(doc, allow_nan=False))
        return
    typer.echo(f"A recipe success difference of {difference:+.2f} from {baseline:.2f}, between-checkpoint SD "
               f"{between_sd:g}, {power:.0%} power:")
    for r in rows:
        if r.k == 1:
            typer.echo("  K = 1: no test of the recipe (one checkpoint cannot tell a recipe from a training draw)")
        elif r.episodes is None:
            typer.echo(f"  K = {r.k}: not reachable (power {r.power:.3f} even with unlimited episodes)")
        else:
            typer.echo(f"  K = {r.k}: {r.episodes} episodes per checkpoint, {r.k * r.episodes} per recipe "
                       f"(power {r.power:.3f})")
    typer.echo(f"Assumes: {assumptions}.")
