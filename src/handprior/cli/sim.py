"""``handprior sim check``: build the scene, render every camera, run the scripted expert once per location."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from handprior.cli import app
from handprior.cli._common import err

sim_app = typer.Typer(help="The built-in MuJoCo PickApple simulator.", no_args_is_help=True)
app.add_typer(sim_app, name="sim")


@sim_app.command("check")
def check(
    out: Path = typer.Option(Path("handprior-sim-check"), "--out", help="Directory for the camera PNGs."),
    image_size: int = typer.Option(128, "--image-size", min=16, help="Camera image height and width, pixels."),
    seed: int = typer.Option(0, "--seed", help="Seed of the episodes."),
) -> None:
    """Check that the simulator works here: scene build time, camera images, and one expert episode per
    apple location (achieved-pose error, episode label, wall time)."""
    from PIL import Image
    from rich.table import Table

    from handprior import fileio
    from handprior.sim.env import PickAppleEnv
    from handprior.sim.expert import ScriptedExpert
    from handprior.vocabulary import APPLE_LOCATIONS, CAMERAS

    started = time.perf_counter()
    env = PickAppleEnv(image_size=(image_size, image_size), render_every=8)
    expert = ScriptedExpert()
    err.print(f"scene built in {time.perf_counter() - started:.2f} s ({env.model.nq} qpos, {env.model.nu} actuators)")
    out.mkdir(parents=True, exist_ok=True)

    table = Table(title="scripted expert, default pose")
    for column in ("apple", "pose error (rad)", "success", "stage", "hand", "steps", "wall time (s)"):
        table.add_column(column, justify="right")
    for location in APPLE_LOCATIONS:
        obs, info = env.reset(seed=seed, options={"apple_location": location})
        for camera in CAMERAS:
            image = Image.fromarray(obs["pixels"][camera])
            fileio.atomic_write(out / f"{location}_{camera}.png", lambda f, image=image: image.save(f, format="PNG"))
        expert.reset(seed)
        tick = time.perf_counter()
        done = False
        while not done:
            for action in expert.act(obs):
                obs, _, terminated, truncated, step_info = env.step(action)
                if terminated or truncated:
                    done = True
                    break
        label = step_info["episode_label"]
        table.add_row(
            location, f"{info['pose_error']:.1e}", str(label.success), label.stage, label.hand,
            str(env.elapsed_steps), f"{time.perf_counter() - tick:.2f}",
        )
    env.close()
    err.print(table)
    err.print(f"wrote {len(APPLE_LOCATIONS) * len(CAMERAS)} camera images to {out}/")
