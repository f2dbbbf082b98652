"""Camera render time with and without frustum culling (:mod:`handprior.sim.camera_render`), side by side in one
run, on the states of real episodes.

The states are every 8th control step (the policies' query rate) of scripted-expert episodes from a spread of the
built-in poses × apple left/right; each camera renders every state with culling off and on, alternating in short
batches over ``--rounds`` rounds so that the machine's changing load falls on both. Both renderers must give the
same pixels for every state (checked first). Prints one JSON object: per camera the median ms per render off and
on, their ratio (off / on: > 1 is faster) and the median number of geoms culled; the load average before and after.

Usage: ``python benchmarks/render_culling.py [--rounds 5] [--image-size 64]``
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ["LP_NUM_THREADS"] = "1"  # before mujoco/llvmpipe load
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MENAGERIE_ROOT", str(Path(__file__).resolve().parents[2] / "shared" / "assets" / "menagerie"))

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from handprior.poses.defaults import shipped_default_set  # noqa: E402
from handprior.sim.camera_render import CameraRenderer  # noqa: E402
from handprior.sim.env import PickAppleEnv  # noqa: E402
from handprior.sim.expert import ScriptedExpert  # noqa: E402
from handprior.vocabulary import CAMERAS  # noqa: E402

POSES = ("pose01", "pose03", "pose06", "pose08", "zero")


def episode_states(env: PickAppleEnv) -> list[np.ndarray]:
    """qpos (the whole MjData state that rendering reads) every 8th step of expert episodes."""
    poses = shipped_default_set()
    expert, states = ScriptedExpert(), []
    for name in POSES:
        for location in ("left", "right"):
            obs, _ = env.reset(seed=1, options={"pose": poses[name].values, "apple_location": location})
            expert.reset(seed=1)
            done = False
            while not done:
                for row in expert.act(obs):
                    obs, _, terminated, truncated, _ = env.step(row)
                    done = terminated or truncated
                    if done:
                        break
                states.append(env.data.qpos.copy())
    return states


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--image-size", type=int, default=64)
    args = parser.parse_args()
    load_before = os.getloadavg()
    env = PickAppleEnv(cameras=(), image_size=(args.image_size, args.image_size), render_every=0)
    model, data = env.model, env.data
    states = episode_states(env)
    renderers = {"off": CameraRenderer(model, args.image_size, args.image_size, cull=False),
                 "on": CameraRenderer(model, args.image_size, args.image_size)}

    def show(qpos: np.ndarray) -> None:
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)

    culled = {c: [] for c in CAMERAS}
    for qpos in states:
        show(qpos)
        for camera in CAMERAS:
            off, on = (renderers[k].render(data, [camera])[camera] for k in ("off", "on"))
            if not np.array_equal(off, on):
                raise SystemExit(f"{camera}: culling changed the image")
            culled[camera].append(len(renderers["on"].outside_frustum(data, camera)))
    times = {(c, k): [] for c in CAMERAS for k in renderers}
    for _ in range(args.rounds):
        for camera in CAMERAS:
            for key, renderer in renderers.items():
                started = time.perf_counter()
                for qpos in states:
                    show(qpos)
                    renderer.render(data, [camera])
                times[camera, key].append((time.perf_counter() - started) / len(states) * 1000)
    result = {"states": len(states), "image_size": args.image_size, "rounds": args.rounds, "pixel_identical": True}
    for camera in CAMERAS:
        off, on = (statistics.median(times[camera, k]) for k in ("off", "on"))
        ratios = [a / b for a, b in zip(times[camera, "off"], times[camera, "on"])]
        result[camera] = {"ms_off": round(off, 3), "ms_on": round(on, 3),
                          "ratio_off_over_on": round(statistics.median(ratios), 3),
                          "geoms_culled_median": statistics.median(culled[camera])}
    result["load_average_before"] = [round(x, 2) for x in load_before]
    result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    result["uptime"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
