"""``handprior collect``: scripted-expert demonstrations from a pose set into a LeRobot v2.1 dataset.

The work is :func:`handprior.evaluation.collect.collect_dataset`; this module parses the flags, shows progress
on stderr and prints where it wrote and what.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from handprior import MAX_IMAGE_SIDE
from handprior.cli import app
from handprior.cli._common import InputError, err, input_errors, progress
from handprior.cli._outputs import Input, Output, check_outputs
from handprior.evaluation.collect import CollectConfig, CollectedEpisode, CollectSummary, collect_dataset
from handprior.evaluation.demonstration import HAND_JITTER_SCALE
from handprior.poses.posefile import load_pose_set

out_console = Console(markup=False)


def _names(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


_Cameras = Annotated[
    str, typer.Option("--cameras",
        help="high (head camera: the paper's H), high,wrist (head + both wrists: W) or none (state/action only)."),
]

_Workers = Annotated[
    int, typer.Option("--workers", min=1,
        help="Parallel worker processes, or CPUs of a local Ray instance (default: the CPU count); 1 runs in this "
        "process."),
]

_Backend = Annotated[
    str, typer.Option("--backend", help="local (process pool) or ray (the same dataset for the same seeds)."),
]

_RayAddress = Annotated[
    Optional[str], typer.Option("--ray-address", "--address",
        help="Ray cluster address (default: start Ray locally); the dataset directory must be on storage every "
        "node sees."),
]

_Hand = Annotated[
    str, typer.Option("--hand",
        help="auto: the expert's hand rule (the apple's side; at the centre the nearer hand); "
        "left / right: that hand for every location (the coupled two-pose set)."),
]

_PoseJitter = Annotated[
    float, typer.Option("--pose-jitter", min=0.0,
        help=f"Teleop-like start-pose jitter: standard deviation in radians for the arm joints ({HAND_JITTER_SCALE:g}× "
        "for the hand joints), clipped to the limits; infeasible draws are redrawn. 0: start exactly at the pose."),
]

_Variation = Annotated[
    float, typer.Option("--variation", min=0.0, max=1.0,
        help="The expert's teleop-like variation, 0 (clean) to 1: uneven speed, detours, hesitation, joint noise."),
]


@app.command()
def collect(
    poses: Path = typer.Option(..., "--poses", help="Pose-set file (schema handprior.poses/1)."),
    select: Optional[str] = typer.Option(
        None, "--select", help="Comma-separated pose names to collect from, in this order (default: every pose)."
    ),
    locations: str = typer.Option(
        ..., "--locations", help="Comma-separated apple locations: any of left, center, right."
    ),
    episodes: int = typer.Option(..., "--episodes", min=1, help="Demonstrations per (pose, apple location)."),
    out: Path = typer.Option(
        ..., "--out", help="Dataset directory: created, or resumed if it holds a dataset (re-run to resume)."
    ),
    cameras: _Cameras = CollectConfig.cameras,
    workers: _Workers = os.cpu_count() or 1,
    backend: _Backend = CollectConfig.backend,
    ray_address: _RayAddress = None,
    hand: _Hand = CollectConfig.hand,
    pose_jitter: _PoseJitter = CollectConfig.pose_jitter,
    variation: _Variation = CollectConfig.variation,
    seed: int = typer.Option(CollectConfig.seed, "--seed", min=0, help="Collection seed; each demonstration's seed derives from it."),
    apple_jitter: float = typer.Option(
        CollectConfig.apple_jitter, "--apple-jitter", min=0.0, help="Standard deviation of the apple's placement around its location, metres."
    ),
    image_size: int = typer.Option(CollectConfig.image_size[0], "--image-size", min=2, max=MAX_IMAGE_SIDE,
                                    help="Camera image height and width, pixels (even)."),
    max_retries: int = typer.Option(
        CollectConfig.max_retries, "--max-retries", min=0, help="Failed demonstrations redrawn per (pose, location, episode) before giving up."
    ),
    task: str = typer.Option(
        CollectConfig.task, "--task",
        help="Simulator task (handprior sim tasks lists them; docs/tasks.md): its scene, expert and instruction.",
    ),
) -> None:
    """Collect scripted-expert demonstrations: every selected pose × apple location × --episodes, exactly.

    A failed demonstration is retried with the next seed (at most --max-retries times, then an error). Writes a
    LeRobot v2.1 dataset (docs/datasets.md); a crash or kill leaves it resumable by running the same command again.
    """
    with input_errors():
        check_outputs([Output("--out", out, "dataset")], [Input("--poses", poses)])
        pose_set = load_pose_set(poses)
        try:
            if select is not None and not _names(select):
                raise InputError(f"--select {select!r} names nothing; give one or more comma-separated pose names")
            chosen = pose_set.select(_names(select)) if select else pose_set
        except KeyError as exc:
            raise InputError(f"{poses}: {exc.args[0]}") from None
        config = CollectConfig(
            poses={name: pose.values for name, pose in chosen.items()},
            locations=tuple(_names(locations)),
            episodes=episodes,
            out=out,
            cameras=cameras,
            image_size=(image_size, image_size),
            workers=workers,
            seed=seed,
            hand=hand,
            pose_jitter=pose_jitter,
            variation=variation,
            apple_jitter=apple_jitter,
            max_retries=max_retries,
            task=task,
            backend=backend,
            ray_address=ray_address,
        )
        summary = _collect_with_progress(config)
    _print_summary(summary, config)


def _collect_with_progress(config: CollectConfig) -> CollectSummary:
    with progress() as bar:
        task = bar.add_task("collecting", total=None, status="checking the poses and the dataset")

        def started(summary: CollectSummary) -> None:
            if summary.skipped:
                err.print(f"{summary.out}: {summary.skipped} episodes already there; resuming", highlight=False)
            bar.update(task, total=summary.planned, status="0 frames/s · 0 retries")

        def committed(episode: CollectedEpisode, summary: CollectSummary) -> None:
            bar.update(
                task, completed=summary.added,
                status=f"{summary.frames_per_second:.0f} frames/s · {summary.retries} retries",
            )

        return collect_dataset(config, on_episode=committed, on_start=started)  # Ctrl-C: cli.run says resume


def _print_summary(summary: CollectSummary, config: CollectConfig) -> None:
    out_console.print(f"wrote {summary.out} (LeRobot v2.1)", highlight=False)
    workers = f"{config.workers} worker{'s' if config.workers > 1 else ''}"
    cameras = "no cameras" if config.cameras == "none" else f"cameras {config.cameras} at {config.image_size[0]} px"
    out_console.print(
        f"episodes: {summary.added} added, {summary.skipped} already there, {summary.total_episodes} in the dataset\n"
        f"frames: {summary.frames} added, {summary.total_frames} in the dataset\n"
        f"retries: {summary.retries}\n"
        f"speed: {summary.frames_per_second:.1f} frames/s ({workers}, {cameras}, {summary.seconds:.1f} s)",
        highlight=False,
    )
