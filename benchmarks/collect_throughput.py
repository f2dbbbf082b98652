"""Collection throughput of ``handprior collect`` with three cameras, per worker count, in one run.

The default run is representative of the study's collections: pose01…pose08 × apple left, right × 13
demonstrations = 208 episodes (≈ 26,000 frames, two thirds of the recipe's 304-episode diversified collection)
at the recipe's 64 px. Prints one JSON object: per worker count, the frames collected, the wall time and
``frames_per_second`` (frames over the whole run, as a user sees it: the parent's feasibility check, worker
start-up, demonstrations, encoding and commits), ``steady_frames_per_second`` (frames committed after the first
commit over the time since it: without start-up) and ``cpu_ms_per_frame`` (CPU time of the parent and all its
workers — rendering, physics, the expert's IK, encoding, staging, committing — per frame). On a shared machine the
wall rates depend on what else runs (the load average is recorded); the CPU cost per frame does not, and
``2 × 1000 / cpu_ms_per_frame`` is the rate two otherwise idle cores could reach. Each measurement runs in a fresh
interpreter with the thread limits a pool worker sets, so an in-process 1-worker run is single-threaded too.

Usage: ``python benchmarks/collect_throughput.py [--poses 8] [--episodes 13] [--image-size 64] [--workers 2,1]
[--baseline REF]`` (the grid: that many of pose01…pose08 × apple left, right × that many episodes; every run
collects the whole grid, nothing is extrapolated). ``--baseline REF`` (a git revision, e.g. ``main``) measures
that revision's ``src`` too, exported into a temporary folder, alternating baseline and current run per worker
count in one invocation, with the load (``uptime``) before and after each, and reports current / baseline ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MENAGERIE = Path(__file__).resolve().parents[2] / "shared" / "assets" / "menagerie"


def measure(workers: int, poses: int, episodes: int, image_size: int, out: Path) -> dict:
    """One collection into ``out``; runs in the child interpreter."""
    try:
        from handprior.evaluation.collect import CollectConfig, collect_dataset
    except ImportError:  # a --baseline from before collection moved onto the evaluation runner
        from handprior.data.collect import CollectConfig, collect_dataset
    from handprior.poses.diversified import diversified_poses

    chosen = dict(list(diversified_poses().items())[:poses])
    config = CollectConfig(poses=chosen, locations=("left", "right"), episodes=episodes, out=out,
                           cameras="high,wrist", image_size=(image_size, image_size), workers=workers)
    started = time.monotonic()
    first: dict = {}

    def committed(episode, summary) -> None:
        first.setdefault("at", time.monotonic())
        first.setdefault("frames", summary.frames)

    summary = collect_dataset(config, on_episode=committed)
    after_first = time.monotonic() - first["at"]
    usage = [resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
    cpu_s = sum(u.ru_utime + u.ru_stime for u in usage)
    return {
        "workers": workers,
        "episodes": summary.added,
        "frames": summary.frames,
        "retries": summary.retries,
        "seconds": round(summary.seconds, 2),
        "frames_per_second": round(summary.frames_per_second, 1),
        "steady_frames_per_second": round((summary.frames - first["frames"]) / after_first, 1),
        "first_commit_s": round(first["at"] - started, 2),
        "cpu_s": round(cpu_s, 1),
        "cpu_ms_per_frame": round(1000 * cpu_s / summary.frames, 2),
    }


def run_child(workers: int, args: argparse.Namespace, out: Path, src: Path | None = None) -> dict:
    """One measurement in a fresh interpreter, importing handprior from ``src`` (default: as this one does)."""
    from handprior.threads import SINGLE_THREAD_ENV

    env = {**os.environ, **SINGLE_THREAD_ENV}
    if src is not None:
        env["PYTHONPATH"] = str(src)
    env.setdefault("MUJOCO_GL", "egl")
    env.setdefault("MENAGERIE_ROOT", str(MENAGERIE))
    command = [sys.executable, __file__, "--child-workers", str(workers), "--poses", str(args.poses),
               "--episodes", str(args.episodes), "--image-size", str(args.image_size), "--child-out", str(out)]
    load = _uptime()
    done = subprocess.run(command, capture_output=True, text=True, env=env, check=False)
    if done.returncode:
        raise SystemExit(f"measurement with {workers} workers failed:\n{done.stderr}")
    return {**json.loads(done.stdout.splitlines()[-1]), "uptime_before": load, "uptime_after": _uptime()}


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


def export_revision(revision: str, into: Path) -> Path:
    """``git archive`` of ``revision``'s ``src`` folder into ``into``; returns the ``src`` path to import from."""
    repo = Path(__file__).resolve().parents[1]
    archive = subprocess.run(["git", "-C", str(repo), "archive", revision, "src"], capture_output=True, check=False)
    if archive.returncode:
        raise SystemExit(f"--baseline {revision}: git archive failed: {archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive.stdout, check=True)
    return into / "src"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=8, help="how many of pose01…pose08")
    parser.add_argument("--episodes", type=int, default=13, help="episodes per (pose, location)")
    parser.add_argument("--image-size", type=int, default=64, help="camera height and width, pixels")
    parser.add_argument("--workers", default="2,1", help="worker counts to measure, comma-separated")
    parser.add_argument("--baseline", help="git revision to measure as well, alternating with this tree")
    parser.add_argument("--child-workers", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--child-out", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_workers is not None:
        print(json.dumps(measure(args.child_workers, args.poses, args.episodes, args.image_size, args.child_out)))
        return

    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="collect_throughput-") as tmp:
        counts = [int(n) for n in args.workers.split(",")]
        baseline = export_revision(args.baseline, Path(tmp)) if args.baseline else None
        runs, ratios = {}, {}
        for n in counts:
            if baseline is not None:
                before = runs[f"baseline_workers_{n}"] = run_child(n, args, Path(tmp) / f"baseline_{n}", baseline)
            after = runs[f"workers_{n}"] = run_child(n, args, Path(tmp) / f"workers_{n}")
            if baseline is not None:
                ratios[f"workers_{n}"] = {
                    "cpu_ms_per_frame_current_over_baseline": round(after["cpu_ms_per_frame"] / before["cpu_ms_per_frame"], 3),
                    "frames_per_second_current_over_baseline": round(after["frames_per_second"] / before["frames_per_second"], 3),
                }
    print(json.dumps({
        "benchmark": "collect_throughput",
        "cameras": ["cam_high", "cam_left_wrist", "cam_right_wrist"],
        "image_size": args.image_size,
        "grid": {"poses": args.poses, "locations": ["left", "right"], "episodes_per_cell": args.episodes},
        **({"baseline": args.baseline, "current_over_baseline": ratios} if args.baseline else {}),
        **runs,
        **_speedups(runs),
        "cpu_count": os.cpu_count(),
        "load_average_before_after": [round(load_before[0], 2), round(os.getloadavg()[0], 2)],
        "python": platform.python_version(),
    }, indent=1))


def _speedups(runs: dict) -> dict:
    if not {"workers_1", "workers_2"} <= set(runs):
        return {}
    two, one = runs["workers_2"], runs["workers_1"]
    return {"speedup": round(two["frames_per_second"] / one["frames_per_second"], 2),
            "steady_speedup": round(two["steady_frames_per_second"] / one["steady_frames_per_second"], 2)}


if __name__ == "__main__":
    main()
