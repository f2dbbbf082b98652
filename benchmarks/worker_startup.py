"""What an evaluation worker's start-up costs, before and after the scene cache and the lazy torch import.

Each round starts one fresh Python process per variant (as the process pool spawns a worker) that imports the
worker module, initialises it the way a pool worker does, builds its env (``_environment(0)``, which
``serve`` does before its first task) and a scripted expert (its first task's policy; the expert compiles its own
planner model, cached like the scene since this change) and renders one head-camera frame (the GL context and the mesh upload a
rendering policy's first query pays; the scripted expert renders nothing), and times each phase:

* ``before``: the code before the scene cache (``--before-src DIR``: its ``src`` directory, e.g. extracted with
  ``git archive df48fa2 src | tar -x -C DIR``), whose initialiser imports torch and whose worker compiles the
  scene; without ``--before-src``, this code with ``HANDPRIOR_SCENE_CACHE=off`` and torch imported before the
  initialiser (its imports are then today's, without pyarrow and PyAV);
* ``after``: the scene loaded from the cache (a hit: the entry is written before the rounds) and torch not
  imported (the scripted expert's worker; a built-in policy's worker imports torch when it builds the policy).

Prints one JSON object: per variant and phase the median seconds over the rounds (``startup``: imports to env and
expert built; ``process``: the whole process, exit included, which with torch loaded takes longer), and the start-up
saving per worker.
The machine is shared: variants alternate within each round, so a busy spell hits both.

    PYTHONPATH=src MENAGERIE_ROOT=... MUJOCO_GL=egl python benchmarks/worker_startup.py --rounds 5
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from handprior.evaluation import worker
from handprior.evaluation.rollout import RolloutSettings
t1 = time.perf_counter()
if sys.argv[1] == "emulated_before":
    import torch
    torch.set_num_threads(1)
from handprior.policies.registry import parse_policy_specs
[spec] = parse_policy_specs(["scripted"])
t2 = time.perf_counter()
worker.initialize(worker.WorkerContext(settings=RolloutSettings(image_size=(64, 64)), policies={spec.name: spec}))
t3 = time.perf_counter()
env = worker._environment(0)
t4 = time.perf_counter()
worker._policy(spec.name, 0)
t5 = time.perf_counter()
env.reset(seed=0)
env.render_camera("cam_high")
t6 = time.perf_counter()
print(json.dumps({"imports": t1 - t0, "torch": t2 - t1, "initialize": t3 - t2, "env": t4 - t3,
                  "scripted_expert": t5 - t4, "first_render": t6 - t5, "torch_loaded": "torch" in sys.modules}))
"""


def run_child(variant: str, before_src: Path | None = None) -> dict:
    env = dict(os.environ)
    env.pop("HANDPRIOR_SCENE_CACHE", None)
    mode = variant
    if variant == "before":
        env["HANDPRIOR_SCENE_CACHE"] = "off"
        if before_src is not None:
            env["PYTHONPATH"] = str(before_src)
        else:
            mode = "emulated_before"
    tick = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", CHILD, mode], env=env, capture_output=True, text=True, check=True)
    phases = json.loads(out.stdout.strip().splitlines()[-1])
    phases["process"] = time.perf_counter() - tick
    return phases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--before-src", type=Path, help="the src directory of the code before (module docstring)")
    args = parser.parse_args()
    run_child("after")  # writes the cache entry (and the decimated meshes) the `after` rounds hit
    samples: dict[str, list[dict]] = {"before": [], "after": []}
    bare = []
    for _ in range(args.rounds):
        for variant in samples:
            samples[variant].append(run_child(variant, args.before_src))
        tick = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        bare.append(time.perf_counter() - tick)
    summary = {}
    for variant, runs in samples.items():
        summary[variant] = {k: round(statistics.median(r[k] for r in runs), 3)
                            for k in ("imports", "torch", "initialize", "env", "scripted_expert", "first_render", "process")}
        summary[variant]["torch_loaded"] = runs[0]["torch_loaded"]
    for variant, runs in samples.items():  # a pool worker's start-up: until its env is built
        summary[variant]["startup"] = round(statistics.median(
            r["imports"] + r["torch"] + r["initialize"] + r["env"] + r["scripted_expert"] for r in runs), 3)
    before, after = summary["before"]["startup"], summary["after"]["startup"]
    print(json.dumps({
        "benchmark": "worker_startup",
        "rounds": args.rounds,
        "before": f"code in {args.before_src}" if args.before_src else "emulated (cache off, torch imported)",
        "cpu_count": os.cpu_count(),
        "loadavg_1min": os.getloadavg()[0],
        "median_s": summary,
        "bare_python_process_s": round(statistics.median(bare), 3),
        "saving_per_worker_s": round(before - after, 3),
        "ratio": round(before / after, 2),
    }, indent=2))


if __name__ == "__main__":
    main()
