"""``handprior sim``: the built-in simulator's tasks (``sim tasks``) and a working check (``sim check``)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import typer

from handprior import IMAGE_SIZE, MAX_IMAGE_SIDE
from handprior.cli import app
from handprior.cli._common import err, input_errors
from handprior.cli._outputs import Output, check_outputs
from handprior.sim.tasks import TARGET_TASK, TASKS, get_task

sim_app = typer.Typer(help="The built-in MuJoCo simulator: PickApple and the auxiliary tasks.", no_args_is_help=True)
app.add_typer(sim_app, name="sim")


@sim_app.command("tasks")
def tasks(as_json: bool = typer.Option(False, "--json", help="Print [{name, kind, instruction}] on stdout.")) -> None:
    """List every task: name, kind (pick / nonpick) and language instruction (docs/tasks.md describes them)."""
    rows = [{"name": t.name, "kind": t.kind, "instruction": t.instruction} for t in TASKS.values()]
    if as_json:
        typer.echo(json.dumps(rows))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{len(rows)} tasks (target task: {TARGET_TASK})")
    for column in ("name", "kind", "locations", "instruction"):
        table.add_column(column)
    for row, task in zip(rows, TASKS.values()):
        table.add_row(row["name"], row["kind"], ",".join(task.locations), row["instruction"])
    Console(markup=False).print(table)


@sim_app.command("check")
def check(
    out: Path = typer.Option(Path("handprior-sim-check"), "--out", help="Directory for the camera PNGs."),
    image_size: int = typer.Option(IMAGE_SIZE[0], "--image-size", min=16, max=MAX_IMAGE_SIDE,
                                    help="Camera image height and width, pixels."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the episodes."),
    task: str = typer.Option(TARGET_TASK, "--task", help="The task to check (handprior sim tasks lists them)."),
) -> None:
    """Check that the simulator works here: scene build time, camera images, and one expert episode per
    location of the task (achieved-pose error, episode label, wall time). Images: OUT/<location>_<camera>.png
    at the start and OUT/<location>_<camera>_end.png at the end of each episode."""
    from PIL import Image
    from rich.table import Table

    from handprior import fileio
    from handprior import STEPS_PER_QUERY
    from handprior.sim.env import PickAppleEnv
    from handprior.sim.tasks.expert import task_expert
    from handprior.vocabulary import CAMERAS

    with input_errors():
        check_outputs([Output("--out", out, "directory")])
        definition = get_task(task)
    started = time.perf_counter()
    env = PickAppleEnv(image_size=(image_size, image_size), render_every=8, task=definition.name)
    expert = task_expert(definition, STEPS_PER_QUERY)
    err.print(f"scene built in {time.perf_counter() - started:.2f} s ({env.model.nq} qpos, {env.model.nu} actuators)")
    err.print(f"task {definition.name} ({definition.kind}): {definition.instruction!r}", highlight=False)
    out.mkdir(parents=True, exist_ok=True)

    table = Table(title=f"{definition.name}: scripted expert, default pose")
    for column in ("location", "pose error (rad)", "success", "stage", "hand", "steps", "wall time (s)"):
        table.add_column(column, justify="right")
    for location in definition.locations:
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
        for camera in CAMERAS:
            Image.fromarray(env.render_camera(camera)).save(out / f"{location}_{camera}_end.png")
        label = step_info["episode_label"]
        table.add_row(
            location, f"{info['pose_error']:.1e}", str(label.success), label.stage, label.hand,
            str(env.elapsed_steps), f"{time.perf_counter() - tick:.2f}",
        )
    env.close()
    err.print(table)
    err.print(f"wrote {2 * len(definition.locations) * len(CAMERAS)} camera images to {out}/")
