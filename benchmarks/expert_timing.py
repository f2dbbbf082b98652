"""Scripted-expert timings on one core: an episode without rendering, with the 3 cameras rendered at the policy
rate (every 8 control steps), and the IK solve time per planned control step. Prints JSON."""

from __future__ import annotations

import json
import os
import time

os.environ.setdefault("LP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from handprior.sim.env import PickAppleEnv  # noqa: E402
from handprior.sim.expert import ScriptedExpert  # noqa: E402

EPISODES_PER_LOCATION = 5


def episode_seconds(render_every: int) -> tuple[list[float], list[float], int]:
    env = PickAppleEnv(render_every=render_every, apple_jitter=0.015)
    expert = ScriptedExpert()
    walls, ik_per_step, steps = [], [], 0
    for location in ("left", "center", "right"):
        for seed in range(EPISODES_PER_LOCATION):
            obs, _ = env.reset(seed=seed, options={"apple_location": location})
            expert.reset(seed)
            started, in_expert, planned = time.perf_counter(), 0.0, 0
            done = False
            while not done:
                tick = time.perf_counter()
                chunk = expert.act(obs)
                in_expert += time.perf_counter() - tick
                planned += len(chunk)
                for action in chunk:
                    obs, _, terminated, truncated, _ = env.step(action)
                    if terminated or truncated:
                        done = True
                        break
            walls.append(time.perf_counter() - started)
            ik_per_step.append(in_expert / planned)
            steps += env.elapsed_steps
    env.close()
    return walls, ik_per_step, steps


def main() -> None:
    no_render, ik, steps = episode_seconds(render_every=0)
    rendered, _, _ = episode_seconds(render_every=8)
    print(json.dumps({
        "episodes": len(no_render),
        "mean_episode_steps": steps / len(no_render),
        "episode_s_no_render": {"mean": float(np.mean(no_render)), "max": float(np.max(no_render)), "goal": 1.0},
        "episode_s_3_cameras_at_policy_rate": {"mean": float(np.mean(rendered)), "max": float(np.max(rendered)), "goal": 2.0},
        "expert_ms_per_planned_step": float(1000 * np.mean(ik)),
    }, indent=2))


if __name__ == "__main__":
    main()
