"""Time of ``handprior sensitivity`` on one policy, and whether its top-2 joints survive a change of seeds.

Runs the command once per first seed as a user would (fresh interpreters, 14 arm joints, apple left and right,
default δ and seed count; the default first seeds 0, 1000, 2000 give seed sets that share nothing), and prints
one JSON object: per run the wall time (including model and policy loading), the queries, the command's own
measurement time, the top-2 joints; ``same_top2`` says whether every run has the same top-2 set. The load
average before and after is recorded because the machine is shared.

Usage: ``python benchmarks/sensitivity_timing.py --policy W=builtin:CKPT --pose teleop_default [--poses poses.json]
[--seeds 4] [--first-seeds 0,1000,2000] [--out DIR]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(policy: str, pose: str, poses: str | None, seeds: int, first_seed: int, out: Path) -> dict:
    command = [sys.executable, "-m", "handprior", "sensitivity", "--policy", policy, "--pose", pose,
               "--joints", "arms", "--locations", "left,right", "--seeds", str(seeds), "--seed", str(first_seed),
               "--out", str(out), "--json"]
    if poses:
        command += ["--poses", poses]
    started = time.monotonic()
    result = subprocess.run(command, capture_output=True, text=True)
    wall = time.monotonic() - started
    if result.returncode != 0:
        raise SystemExit(f"handprior sensitivity failed:\n{result.stderr}")
    summary = json.loads(result.stdout)
    full = json.loads(out.read_text())
    return {"first_seed": first_seed, "wall_s": wall, "measure_s": full["seconds"], "queries": full["n_queries"],
            "top2": [j["joint"] for j in summary["joints"][:2]],
            "top5": [(j["joint"], j["dH"], j["ci95"]) for j in summary["joints"][:5]]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True)
    parser.add_argument("--pose", required=True)
    parser.add_argument("--poses")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--first-seeds", default="0,1000,2000", help="comma-separated; one run each")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="sensitivity-timing-"))
    out.mkdir(parents=True, exist_ok=True)
    load_before = os.getloadavg()
    runs = [run(args.policy, args.pose, args.poses, args.seeds, first, out / f"seed{first}.json")
            for first in (int(f) for f in args.first_seeds.split(","))]
    print(json.dumps({"policy": args.policy, "pose": args.pose, "cpus": os.cpu_count(),
                      "load_before": load_before, "load_after": os.getloadavg(), "runs": runs,
                      "same_top2": len({frozenset(r["top2"]) for r in runs}) == 1, "out": str(out)}, indent=1))


if __name__ == "__main__":
    main()
