"""When does the scripted expert first touch the apple? The measurement behind the default decision window.

Runs the clean expert (no rendering) from each of the shipped 17 evaluation poses with the apple left, centre
and right, ``--episodes`` seeded episodes each (the evaluation runner's seeds, base seed 0), and records per
episode the *first contact step*: the first control step at which a hand collision geom touches the apple after
a step at which none did (a start pose that already touches the jittered apple does not count as contact at
step 0). Prints one JSON object: the median, quartiles, minimum and the per-pose medians in steps and seconds at
:data:`~handprior.CONTROL_HZ`, and the episodes without any contact. ``docs/metrics.md`` explains how the
default window (``MetricParams.DEFAULT_WINDOW``, :mod:`handprior.metrics.cells`) was chosen from these numbers.

Usage: ``python benchmarks/expert_first_contact.py [--episodes 3]``
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from handprior import CONTROL_HZ
from handprior.evaluation.grid import episode_seed
from handprior.metrics.handprior_score import APPLE_LOCATIONS
from handprior.poses.defaults import shipped_default_set
from handprior.sim.env import PickAppleEnv
from handprior.sim.expert import ScriptedExpert

MAX_STEPS = 300


def first_contact_step(env: PickAppleEnv, expert: ScriptedExpert, pose, location: str, seed: int) -> int | None:
    """The first fresh hand–apple contact step of one episode, or ``None`` if no hand touches the apple."""
    obs, info = env.reset(seed=seed, options={"pose": pose, "apple_location": location})
    expert.reset(seed=seed)
    touching = any(info["apple_contact"].values())
    while env.elapsed_steps < MAX_STEPS:
        for action in expert.act(obs):
            obs, _, terminated, truncated, info = env.step(action)
            now = any(info["apple_contact"].values())
            if now and not touching:
                return env.elapsed_steps
            touching = now
            if terminated or truncated:
                return None
    return None


def summary(steps: list[int]) -> dict:
    values = np.asarray(steps, dtype=float)
    quantiles = np.percentile(values, [25, 50, 75])
    return {
        "median_steps": float(quantiles[1]),
        "median_s": float(quantiles[1] / CONTROL_HZ),
        "q25_steps": float(quantiles[0]),
        "q75_steps": float(quantiles[2]),
        "min_steps": int(values.min()),
        "min_s": float(values.min() / CONTROL_HZ),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3, help="Episodes per pose and apple location.")
    args = parser.parse_args()
    env = PickAppleEnv(render_every=0, apple_jitter=0.015)
    expert = ScriptedExpert()
    steps: list[int] = []
    per_pose: dict[str, list[int]] = {}
    no_contact: list[str] = []
    for name, pose in shipped_default_set().items():
        for location in APPLE_LOCATIONS:
            for k in range(args.episodes):
                step = first_contact_step(env, expert, pose.values, location, episode_seed(0, location, k))
                if step is None:
                    no_contact.append(f"{name}/{location}/{k}")
                    continue
                steps.append(step)
                per_pose.setdefault(name, []).append(step)
    env.close()
    print(json.dumps({
        "control_hz": CONTROL_HZ,
        "episodes": len(steps) + len(no_contact),
        "poses": len(per_pose),
        "first_contact": summary(steps),
        "per_pose_median_steps": {name: float(np.median(v)) for name, v in per_pose.items()},
        "episodes_without_contact": no_contact,
    }, indent=2))


if __name__ == "__main__":
    main()
