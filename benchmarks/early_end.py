"""How many episodes end early (success impossible: the apple at rest beyond every arm's reach) and the steps saved.

Two modes, each printing one JSON object:

* ``--runs RUN_DIR ...``: read rollout stores (e.g. a demo's runs) and count, per store, the ``ok`` episodes, the
  failures, those ended early and the steps saved (``early_end`` / ``steps_saved``; null in stores written
  before early ends).
* default: run episodes of a few scripted policies in this process twice, to their last step and with early ends,
  check that every label is the same, and count the early ends and the steps saved. For the failures that ran to
  their last step it also says where the apple ended: on the table within some arm's reach (success was still
  possible), beyond both arms' reach but not still, or elsewhere — why they did not end early.

The policies: the scripted expert; the expert with Gaussian noise on its arm targets (``shaky`` and ``noisy``:
it knocks the apple about); the expert forced to the hand contralateral to the apple (``wrong_hand``); and ``knocked``, the
expert whose apple is moved at rest to the table's far edge at step 48 (the stand-in for a knock of
``tests/test_early_end.py``: the only policy here whose episodes can end early, as a check that the count
works).

    PYTHONPATH=src MENAGERIE_ROOT=... MUJOCO_GL=egl python benchmarks/early_end.py --seeds 3
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from handprior.embodiment import DEFAULT_POSE, group_slice
from handprior.evaluation.grid import EpisodeTask
from handprior.evaluation.rollout import RolloutSettings, run_episode
from handprior.sim.env import PickAppleEnv
from handprior.sim.expert import ScriptedExpert
from handprior.vocabulary import APPLE_LOCATIONS, OK, SIDES

LABELS = ("status", "success", "stage", "hand", "wrong_hand", "bimanual_indecision", "hand_mode")
NOISE = {"noisy": 0.3, "shaky": 0.12}
"""Radians: standard deviation of the arm-target noise of the noisy expert (and of a milder one), one draw per
chunk."""
KNOCK_STEP, KNOCK_TO = 48, (0.67, 0.0)


class Noisy:
    sigma = NOISE["noisy"]

    def __init__(self, env):
        self.expert = ScriptedExpert(chunk=8)
        self.rng = np.random.default_rng(0)

    def reset(self, seed=None):
        self.expert.reset(seed=seed)
        self.rng = np.random.default_rng(seed)

    def act(self, observation):
        chunk = self.expert.act(observation)
        for side in SIDES:
            arm = group_slice(side, "arm")
            chunk[:, arm] += self.rng.normal(0.0, self.sigma, arm.stop - arm.start)
        return chunk


class Shaky(Noisy):
    sigma = NOISE["shaky"]


class Knocked:
    def __init__(self, env):
        self.env = env
        self.expert = ScriptedExpert(chunk=8)

    def reset(self, seed=None):
        self.expert.reset(seed=seed)

    def act(self, observation):
        if self.env.elapsed_steps == KNOCK_STEP:
            self.env.move_apple([*KNOCK_TO, self.env.task_definition.object_rest_z])
        return self.expert.act(observation)


class WrongHand:
    def __init__(self, env):
        self.expert = ScriptedExpert(chunk=8)

    def reset(self, seed=None):
        self.expert.reset(seed=seed)

    def act(self, observation):
        return self.expert.act(observation)


class Expert(WrongHand):
    pass


POLICIES = {"expert": Expert, "shaky": Shaky, "noisy": Noisy, "wrong_hand": WrongHand, "knocked": Knocked}


def _episode(name: str, location: str, seed: int, end_impossible: bool) -> tuple[dict, dict]:
    env = PickAppleEnv(render_every=0, end_impossible=end_impossible, apple_jitter=0.015)
    policy = POLICIES[name](env)
    if name == "wrong_hand":
        policy.expert = ScriptedExpert(chunk=8, hand={"left": "right", "right": "left"}.get(location, "left"))
    settings = RolloutSettings(end_impossible=end_impossible, representations=False)
    task = EpisodeTask(name, "default", tuple(DEFAULT_POSE), location, "none", 0, seed)
    result = run_episode(task, policy, env, settings)
    apple = env.data.qpos[env.index.apple_qpos][:3].copy()
    speed = float(np.linalg.norm(env.data.qvel[env.index.apple_dof][:3]))
    clearance = min(body for body, _ in env._reach.clearance(apple).values()) - env._object_radius
    env.close()
    return result.row, {"apple": apple.round(3).tolist(), "speed": speed, "reach_clearance": clearance}


def _where(end: dict) -> str:
    if end["apple"][2] < 0.7:
        return "off_table"
    if end["reach_clearance"] <= 0.02:
        return "within_reach"
    return "beyond_reach_not_still" if end["speed"] > 0.01 else "beyond_reach"


def run(seeds: int) -> dict:
    per_policy: dict[str, dict] = {}
    mismatches = []
    wall = {"full": 0.0, "early": 0.0}
    for name in POLICIES:
        counts = {"episodes": 0, "failures": 0, "ended_early": 0, "steps_full": 0, "steps_early": 0,
                  "steps_saved": 0, "full_length_failures_apple": {}}
        for location in APPLE_LOCATIONS:
            for seed in range(seeds):
                tick = time.perf_counter()
                full, end = _episode(name, location, seed, False)
                wall["full"] += time.perf_counter() - tick
                tick = time.perf_counter()
                early, _ = _episode(name, location, seed, True)
                wall["early"] += time.perf_counter() - tick
                if any(full[k] != early[k] for k in LABELS):
                    mismatches.append({"policy": name, "location": location, "seed": seed})
                counts["episodes"] += 1
                counts["failures"] += int(full["status"] == OK and not full["success"])
                counts["ended_early"] += int(early["early_end"] is not None)
                counts["steps_full"] += full["n_steps"]
                counts["steps_early"] += early["n_steps"]
                counts["steps_saved"] += early["steps_saved"] or 0
                if full["status"] == OK and not full["success"] and full["n_steps"] == RolloutSettings.max_steps:
                    where = _where(end)
                    counts["full_length_failures_apple"][where] = counts["full_length_failures_apple"].get(where, 0) + 1
        per_policy[name] = counts
    return {"per_policy": per_policy, "label_mismatches": mismatches,
            "wall_s": {k: round(v, 1) for k, v in wall.items()}}


def summarize_runs(paths: list[Path]) -> dict:
    from handprior.evaluation.store import read_episodes, read_manifest

    out = {}
    for path in paths:
        rows = read_episodes(path).to_pylist()
        max_steps = read_manifest(path).get("settings", {}).get("max_steps", RolloutSettings.max_steps)
        ok = [r for r in rows if r["status"] == OK]
        early = [r for r in ok if r.get("early_end")]
        out[str(path)] = {
            "ok_episodes": len(ok),
            "failures": sum(not r["success"] for r in ok),
            "full_length_failures": sum(not r["success"] and r["n_steps"] >= max_steps for r in ok),
            "ended_early": len(early),
            "steps": sum(r["n_steps"] for r in ok),
            "steps_saved": sum(r["steps_saved"] or 0 for r in early),
            "recorded_early_ends": any(r.get("steps_saved") is not None for r in ok),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="episodes per policy and apple location")
    parser.add_argument("--runs", type=Path, nargs="*", help="summarise these rollout stores instead")
    args = parser.parse_args()
    result = summarize_runs(args.runs) if args.runs else run(args.seeds)
    print(json.dumps({"benchmark": "early_end", "cpu_count": os.cpu_count(), "loadavg_1min": os.getloadavg()[0],
                      **({"runs": result} if args.runs else {"seeds": args.seeds, **result})}, indent=2))


if __name__ == "__main__":
    main()
