"""Time loading and validating a large pose set, and the start of an eval on one pose of it; prints JSON.

    python benchmarks/pose_load.py [--poses 100000] [--eval]

``load_s``: :func:`handprior.poses.posefile.load_pose_set` with joint-limit checks (target ≤ 2 s for 100,000
poses); ``*_cpu_s`` is the CPU time of the same step, which a loaded machine inflates less than wall time;
``hash_s``: the pose-set hash the manifest records. With ``--eval``: seconds from launching
``handprior eval --select <one pose>`` to its first committed
episode being started, read from the episode's ``wall_time_s`` (target ≤ 5 s), beside the same for a
one-pose file (the difference is the large file's cost). Report ``uptime`` with it.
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

import numpy as np


def write_pose_file(path: Path, n: int) -> None:
    from handprior.embodiment import DEFAULT_POSE, load_embodiment

    embodiment = load_embodiment()
    rng = np.random.default_rng(0)
    values = np.clip(DEFAULT_POSE + rng.uniform(-0.01, 0.01, (n, DEFAULT_POSE.size)), embodiment.lower, embodiment.upper)
    poses = [
        {"name": f"p{i:06d}", "values": values[i].tolist(),
         "provenance": {"method": "benchmark"}}
        for i in range(n)
    ]
    path.write_text(json.dumps({"schema": "handprior.poses/1", "poses": poses}))


def time_eval(path: Path, out: Path, pose: str) -> float:
    """Seconds from launch to the first episode's start (its commit time minus its wall time)."""
    command = [sys.executable, "-m", "handprior", "eval", "--policy", "scripted", "--poses", str(path), "--select",
               pose, "--locations", "left", "--episodes", "1", "--max-steps", "8", "--workers", "1", "--cameras",
               "cam_high", "--image-size", "16", "--no-representations", "--out", str(out)]
    started = time.time()
    subprocess.run(command, check=True, capture_output=True)
    from handprior.evaluation.store import read_episodes

    files = list((out / "episodes").glob("*.parquet"))
    row = read_episodes(out).to_pylist()[0]
    return os.path.getmtime(files[0]) - row["wall_time_s"] - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=100_000)
    parser.add_argument("--eval", action="store_true", help="also time an eval's start on one pose of the file")
    args = parser.parse_args()
    from handprior.embodiment import load_embodiment
    from handprior.poses.posefile import load_pose_set

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "poses.json"
        write_pose_file(path, args.poses)
        embodiment = load_embodiment()
        started, cpu = time.perf_counter(), time.process_time()
        poses = load_pose_set(path, embodiment)
        load_s, load_cpu_s = time.perf_counter() - started, time.process_time() - cpu
        started, cpu = time.perf_counter(), time.process_time()
        poses.content_hash()
        hash_s, hash_cpu_s = time.perf_counter() - started, time.process_time() - cpu
        result = {"poses": len(poses), "file_mb": round(path.stat().st_size / 1e6, 1), "load_s": round(load_s, 3),
                  "load_cpu_s": round(load_cpu_s, 3), "hash_s": round(hash_s, 3), "hash_cpu_s": round(hash_cpu_s, 3)}
        if args.eval:  # side by side with a one-pose file: the difference is what the large file costs
            small = Path(tmp) / "one.json"
            write_pose_file(small, 1)
            result["eval_first_episode_one_pose_s"] = round(time_eval(small, Path(tmp) / "run1", "p000000"), 2)
            result["eval_first_episode_s"] = round(time_eval(path, Path(tmp) / "run", f"p{args.poses // 2:06d}"), 2)
        result["loadavg"] = [round(x, 2) for x in os.getloadavg()]
    print(json.dumps(result))


if __name__ == "__main__":
    main()
