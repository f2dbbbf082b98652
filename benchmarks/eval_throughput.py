"""Scripted-expert rollouts per minute through the evaluation engine, 3 cameras (128 px) rendered at the policy
rate, on 1 and on 2 local workers in the same run; with ``--full``, also the wall time of the paper-sized grid
of 340 rollouts (17 poses × apple left/right × 10 episodes) on 2 workers. Prints JSON."""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from handprior.evaluation.engine import EvaluationPlan, run_evaluation
from handprior.evaluation.rollout import RolloutSettings
from handprior.policies.registry import parse_policy_spec


def pose_set() -> dict[str, tuple[float, ...]]:
    """The shipped 17-pose evaluation set."""
    from handprior.poses.defaults import shipped_default_set

    return {name: tuple(map(float, values)) for name, values in shipped_default_set().values_by_name().items()}


def rollouts_per_minute(poses: dict, episodes: int, workers: int) -> tuple[float, int, float]:
    plan = EvaluationPlan(
        policies=(parse_policy_spec("scripted"),),
        poses=poses,
        locations=("left", "right"),
        episodes=episodes,
        settings=RolloutSettings(representations=False),
    )
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        summary = run_evaluation(plan, Path(out) / "run", workers=workers)
        seconds = time.perf_counter() - started
    return 60.0 * summary.ran / seconds, summary.ran, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=4, help="episodes per pose and location for the scaling runs")
    parser.add_argument("--full", action="store_true", help="also time 17 poses × left/right × 10 episodes on 2 workers")
    args = parser.parse_args()
    poses = pose_set()
    one, n1, s1 = rollouts_per_minute(poses, args.episodes, workers=1)
    two, n2, s2 = rollouts_per_minute(poses, args.episodes, workers=2)
    report = {
        "poses": len(poses),
        "rollouts_per_run": n1,
        "rollouts_per_minute_1_worker": one,
        "rollouts_per_minute_2_workers": two,
        "scaling_2_over_1": two / one,
        "scaling_goal": 1.8,
        "estimated_s_for_340_rollouts_on_2_workers": 340 * 60.0 / two,
    }
    if args.full:
        rate, n, seconds = rollouts_per_minute(poses, 10, workers=2)
        report["full_grid"] = {"rollouts": n, "seconds": seconds, "goal_s": 300, "rollouts_per_minute": rate}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
