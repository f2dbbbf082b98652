"""Throughput of the PickApple simulator against raw MuJoCo on the same scene, measured side by side.

Prints one JSON object:

* ``raw_mj_step_per_s``: ``mujoco.mj_step`` on the env's compiled scene (robot holding the default pose, apple
  resting on the table), no Python around it but the loop;
* ``raw_render_frames_per_s``: ``mujoco.Renderer`` at the env's image size, shadows/reflections/skybox off as the
  env sets them, cycling through the three cameras (frames, i.e. camera images, per second);
* ``env_no_render_steps_per_s`` / ``env_no_render_substeps_per_s``: ``env.step`` of held actions with
  ``render_every=0`` (control steps/s, and the physics substeps they contain per second);
* ``env_render_steps_per_s``: the same with all three cameras rendered every step;
* ratios with their goals (issue 2): ``no_render_ratio = env_no_render_substeps_per_s / raw_mj_step_per_s``
  (goal ≥ 0.8); ``render_ratio`` = env-with-render control-step rate over the raw rate of one control step of
  physics + 3 frames, whose time is ``substeps / raw_mj_step_per_s + 3 / raw_render_frames_per_s`` (goal ≥ 0.8);
* ``episode_300_steps_s``: wall time of reset + 300 held-action steps without rendering (goal ≤ 1 s).

Each env rate is measured side by side with its raw counterpart (alternating short batches of equal work, each
rate from the median batch time so that batches preempted by other processes do not count), ``--rounds``
times; rates are the median round, ratios the median of the rounds' ratios. The episode time is the median
round too. Single-threaded: ``LP_NUM_THREADS=1`` for llvmpipe.

Usage: ``python benchmarks/sim_throughput.py [--rounds 5] [--seconds 0.6]``
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ["LP_NUM_THREADS"] = "1"  # before mujoco/llvmpipe load
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MENAGERIE_ROOT", str(Path(__file__).resolve().parents[2] / "shared" / "assets" / "menagerie"))

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402

import handprior.sim  # noqa: E402, F401  (registers the env)
from handprior.embodiment import DEFAULT_POSE  # noqa: E402
from handprior.vocabulary import CAMERAS  # noqa: E402

ENV_ID = "handprior/G1PickApple-v0"


def _side_by_side(seconds: float, *jobs) -> list[float]:
    """Rates (calls/s) of each ``(fn, batch)`` job, run in alternating short batches for ``seconds`` in all.

    Alternating keeps all measurements under the same conditions; each rate comes from the median batch time,
    so that batches preempted by other processes on a shared machine do not count.
    """
    samples: list[list[float]] = [[] for _ in jobs]
    total = 0.0
    while total < seconds:
        for k, (fn, batch) in enumerate(jobs):
            start = time.perf_counter()
            for _ in range(batch):
                fn()
            elapsed = time.perf_counter() - start
            samples[k].append(elapsed)
            total += elapsed
    return [batch / statistics.median(ts) for (_, batch), ts in zip(jobs, samples)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=0.6, help="minimum duration of one measurement")
    args = parser.parse_args()

    env_plain = gym.make(ENV_ID, render_every=0)
    env_render = gym.make(ENV_ID)  # defaults: 3 cameras, 128×128, render every step
    base = env_plain.unwrapped
    model, substeps = base.model, base.substeps
    h, w = base.image_size

    # Raw physics: the same compiled model, in the state an episode of held actions is in.
    env_plain.reset(seed=0)
    raw_data = mujoco.MjData(model)
    mujoco.mj_copyData(raw_data, model, base.data)
    raw_data.ctrl[:] = DEFAULT_POSE

    def raw_step():
        mujoco.mj_step(model, raw_data)

    # Raw rendering: a renderer configured as the env configures its own.
    renderer = mujoco.Renderer(model, h, w)
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX):
        renderer.scene.flags[flag] = 0
    cam_cycle = {"i": 0}

    def raw_render():
        cam = CAMERAS[cam_cycle["i"] % len(CAMERAS)]
        cam_cycle["i"] += 1
        renderer.update_scene(raw_data, camera=cam)
        renderer.render()

    action = DEFAULT_POSE.copy()
    env_render.reset(seed=0)

    def plain_step():
        env_plain.step(action)

    def render_step():
        env_render.step(action)

    def episode() -> float:
        start = time.perf_counter()
        env_plain.reset(seed=0)
        for _ in range(300):
            env_plain.step(action)
        return time.perf_counter() - start

    # warm-up (first renders compile shaders, first steps fill caches)
    _side_by_side(0.3, (raw_step, 500), (raw_render, 3), (render_step, 2), (plain_step, 10))
    episode()

    rounds = {k: [] for k in ("raw_step", "env_plain", "raw_step_r", "raw_render", "env_render", "episode")}
    for _ in range(args.rounds):
        env_plain.reset(seed=0)
        env_render.reset(seed=0)
        # env control steps against the same number of raw physics steps, alternating
        raw, env = _side_by_side(2 * args.seconds, (raw_step, 4 * substeps), (plain_step, 4))
        rounds["raw_step"].append(raw)
        rounds["env_plain"].append(env)
        # env steps with 3 cameras against one control step's raw physics and 3 raw frames, alternating
        raw, frames, env = _side_by_side(3 * args.seconds, (raw_step, substeps), (raw_render, 3), (render_step, 1))
        rounds["raw_step_r"].append(raw)
        rounds["raw_render"].append(frames)
        rounds["env_render"].append(env)
        rounds["episode"].append(episode())

    med = {k: statistics.median(v) for k, v in rounds.items()}
    raw_step_rate, raw_render_rate = med["raw_step"], med["raw_render"]
    n_cam = len(CAMERAS)
    raw_control_step_s = substeps / med["raw_step_r"] + n_cam / raw_render_rate  # measured beside env_render
    no_render_ratios = [e * substeps / r for e, r in zip(rounds["env_plain"], rounds["raw_step"])]
    render_ratios = [
        e * (substeps / r_step + n_cam / r_render)
        for e, r_step, r_render in zip(rounds["env_render"], rounds["raw_step_r"], rounds["raw_render"])
    ]
    result = {
        "raw_mj_step_per_s": round(raw_step_rate),
        "raw_render_frames_per_s": round(raw_render_rate, 1),
        "env_no_render_steps_per_s": round(med["env_plain"], 1),
        "env_no_render_substeps_per_s": round(med["env_plain"] * substeps),
        "env_render_steps_per_s": round(med["env_render"], 2),
        "raw_physics_plus_render_steps_per_s": round(1.0 / raw_control_step_s, 2),
        "no_render_ratio": round(statistics.median(no_render_ratios), 3),
        "no_render_ratio_goal": 0.8,
        "render_ratio": round(statistics.median(render_ratios), 3),
        "render_ratio_goal": 0.8,
        "episode_300_steps_s": round(med["episode"], 3),
        "episode_300_steps_goal_s": 1.0,
        "substeps_per_control_step": substeps,
        "cameras": list(CAMERAS),
        "image_size": [h, w],
        "rounds": args.rounds,
        "per_round": {
            **{k: [round(x, 3) for x in v] for k, v in rounds.items()},
            "no_render_ratio": [round(x, 3) for x in no_render_ratios],
            "render_ratio": [round(x, 3) for x in render_ratios],
        },
        "mujoco": mujoco.__version__,
        "python": platform.python_version(),
        "lp_num_threads": os.environ["LP_NUM_THREADS"],
    }
    result["goals_met"] = bool(
        result["no_render_ratio"] >= 0.8 and result["render_ratio"] >= 0.8 and result["episode_300_steps_s"] <= 1.0
    )
    env_plain.close()
    env_render.close()
    renderer.close()
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
