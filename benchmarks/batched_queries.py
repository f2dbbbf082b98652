"""Rollouts per minute of ``eval --envs-per-worker K`` for K = 1, 4, 8 on 2 local workers, side by side in one run,
for two policies:

- the built-in W policy (3 cameras rendered at 128 px, representations on as ``eval``'s default), and
- a GR00T-protocol server, the test suite's ``tests/groot_server.py`` (N1.5 layout, 3 cameras), whose
  ``get_action`` requests are counted: they fall by K (one batched request per worker and control round).

Every configuration runs the same grid (the default pose × apple left, right × ``--episodes``); configurations
are interleaved over ``--repeats`` rounds so that the machine's changing load spreads over all of them, and the
load average (``uptime``) is recorded before and after. Each configuration runs on a warm pool (its envs and
policies built by a first, unmeasured run). Also reported: the share of the workers' time spent in policy
queries (the rows' ``policy_time_s`` over 2 × the run's wall time), which bounds what batching the queries can
gain. Prints one JSON object.

Usage: ``python benchmarks/batched_queries.py [--checkpoint DIR] [--episodes 8] [--max-steps 160]``
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from handprior.embodiment import DEFAULT_POSE
from handprior.evaluation.backends import WorkerPool
from handprior.evaluation.engine import EvaluationPlan, run_evaluation, worker_context
from handprior.evaluation.rollout import RolloutSettings
from handprior.evaluation.store import read_episodes
from handprior.policies.registry import parse_policy_spec

SERVER = Path(__file__).resolve().parents[1] / "tests" / "groot_server.py"
sys.path.insert(0, str(SERVER.parent))
from groot_server import get_action_count  # noqa: E402  (the test server's own client of its stats endpoint)

DEMO_W = Path("handprior-demo/policies/diversified_W")
"""The W policy ``handprior demo`` trains (run from the directory holding the demo)."""


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def measure(spec: str, k: int, workers: int, episodes: int, max_steps: int, address: str | None) -> dict:
    """One run of the grid at ``--envs-per-worker k`` on a warm pool (every slot's env and policy built by a
    first run of 2k episodes): rollouts per minute, the share of the workers' time spent in policy queries, and
    the server's ``get_action`` requests."""
    policy = parse_policy_spec(spec)
    settings = RolloutSettings(max_steps=max_steps)
    grid = {"policies": (policy,), "poses": {"default": tuple(DEFAULT_POSE)}, "locations": ("left", "right"),
            "settings": settings}
    context = worker_context(settings, (policy,), envs_per_worker=k)
    with tempfile.TemporaryDirectory() as out, WorkerPool(context, workers) as pool:
        run_evaluation(EvaluationPlan(**grid, episodes=k * workers // 2, seed=1), Path(out) / "warm-up", pool=pool)
        requests_before = get_action_count(address) if address else 0
        started = time.perf_counter()
        summary = run_evaluation(EvaluationPlan(**grid, episodes=episodes), Path(out) / "run", pool=pool)
        seconds = time.perf_counter() - started
        rows = read_episodes(Path(out) / "run").to_pylist()
    result = {
        "envs_per_worker": k, "rollouts": summary.ran, "seconds": round(seconds, 2),
        "rollouts_per_minute": round(60.0 * summary.ran / seconds, 2),
        "statuses": dict(summary.status),
        "policy_share_of_worker_time": round(sum(r["policy_time_s"] for r in rows) / (seconds * workers), 3),
        "control_steps": sum(r["n_steps"] for r in rows),
    }
    if address:
        result["get_action_requests"] = get_action_count(address) - requests_before
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--checkpoint", type=Path, default=DEMO_W, help="built-in W checkpoint (3 cameras)")
    parser.add_argument("--episodes", type=int, default=8, help="episodes per apple location (2 locations)")
    parser.add_argument("--max-steps", type=int, default=160)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--ks", default="1,4,8")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    if not (args.checkpoint / "config.json").is_file():
        parser.error(f"--checkpoint {args.checkpoint}: no built-in checkpoint there (run `handprior demo` or pass one)")
    ks = [int(k) for k in args.ks.split(",")]
    server = subprocess.Popen([sys.executable, str(SERVER), "--port", "0", "--mode", "ok", "--lifetime", "7200"],
                              stdout=subprocess.PIPE, text=True)
    try:
        address = f"tcp://127.0.0.1:{server.stdout.readline().split()[1]}"
        policies = {"builtin_W": (f"W=builtin:{args.checkpoint}", None),
                    "groot_test_server": (f"g=groot:{address}?layout=n1.5", address)}
        load_before = uptime()
        runs: dict[str, dict[int, list[dict]]] = {name: {k: [] for k in ks} for name in policies}
        for _ in range(args.repeats):
            for name, (spec, server_address) in policies.items():
                for k in ks:
                    runs[name][k].append(measure(spec, k, args.workers, args.episodes, args.max_steps, server_address))
                    print(name, json.dumps(runs[name][k][-1]), file=sys.stderr, flush=True)  # progress
        load_after = uptime()
    finally:
        server.kill()
        server.wait()
    report: dict = {"workers": args.workers, "episodes_per_run": 2 * args.episodes, "max_steps": args.max_steps,
                    "checkpoint": str(args.checkpoint), "uptime_before": load_before, "uptime_after": load_after}
    for name, by_k in runs.items():
        base = sum(r["rollouts_per_minute"] for r in by_k[ks[0]]) / len(by_k[ks[0]])
        report[name] = {
            f"K={k}": {**results[-1],
                       "mean_rollouts_per_minute": round(sum(r["rollouts_per_minute"] for r in results) / len(results), 2),
                       "speedup_vs_K1": round(sum(r["rollouts_per_minute"] for r in results) / len(results) / base, 3)}
            for k, results in by_k.items()
        }
    report["goal"] = "builtin_W speedup_vs_K1 >= 1.5 at K=4"
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
