"""``handprior collect-groups``: the paper's stand-in dataset groups (P_sim, P_real, 7-task, 13-common, 13-all).

The work is :func:`handprior.designs.groups.build_groups`; this module parses the flags, shows progress on stderr and
prints where it wrote, each group's size and its ``handprior train --dataset`` arguments.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import typer
from rich.console import Console

from handprior import IMAGE_SIZE, MAX_IMAGE_SIDE
from handprior.cli import app
from handprior.cli._common import InputError, err, input_errors, progress
from handprior.cli._outputs import Input, Output, check_outputs

out_console = Console(markup=False)


@app.command("collect-groups")
def collect_groups(
    out: Path = typer.Option(..., "--out", help="Directory of the groups (created, or resumed: re-run to resume)."),
    quick: bool = typer.Option(
        False, "--quick", help="Small sizes (a few episodes per dataset) to check the pipeline; docs/datasets.md."
    ),
    workers: int = typer.Option(
        os.cpu_count() or 1, "--workers", min=1, help="Worker processes per dataset (default: the CPU count)."
    ),
    image_size: int = typer.Option(IMAGE_SIZE[0], "--image-size", min=2, max=MAX_IMAGE_SIDE,
                                    help="Camera image height and width, pixels (even)."),
    as_json: bool = typer.Option(False, "--json", help="Print the manifest (groups.json) on stdout."),
    reuse: list[str] = typer.Option(
        [], "--reuse", metavar="NAME=DIR",
        help="Use the existing dataset DIR as the groups' dataset NAME (P_sim, P_real or a task) instead of "
             "collecting it; it must hold NAME's task and cameras and is read as it is. Repeatable. `handprior "
             "demo --configs` passes its own diversified and real datasets as P_sim and P_real.",
    ),
) -> None:
    """Collect the datasets of the five stand-in groups with the scripted experts and write OUT/groups.json.

    P_sim (PickApple, head + wrist cameras), P_real (teleop-like PickApple, head camera), 7-task (the seven
    pick-type auxiliary tasks, head camera), 13-common (those plus the six non-pick tasks, head camera) and 13-all
    (the same with the non-pick tasks' wrist streams). Every dataset is a LeRobot v2.1 dataset that
    ``handprior train --dataset`` reads; groups.json lists each group's --dataset arguments.
    """
    from handprior.designs.groups import build_groups, planned_episodes

    with input_errors():
        reused = _reuse_pairs(reuse)
        check_outputs([Output("--out", out, "directory")], [Input(f"--reuse {n}", p) for n, p in reused.items()])
        planned = planned_episodes(quick, tuple(reused))
        with progress() as bar:
            total = bar.add_task("collecting", total=sum(planned.values()), status="")
            names = list(planned)

            def before(name: str) -> int:
                """Episodes of the datasets collected before ``name`` (they are collected in plan order)."""
                return sum(planned[n] for n in names[: names.index(name)])

            def started(name, config) -> None:
                bar.update(total, completed=before(name), status=f"{name} ({config.cameras})")

            def committed(name, summary) -> None:
                bar.update(total, completed=before(name) + summary.skipped + summary.added)

            manifest = build_groups(
                out, quick=quick, workers=workers, image_size=(image_size, image_size),
                on_dataset=started, on_episode=committed, reuse=reused,
            )
    if as_json:
        typer.echo(json.dumps(manifest))
        return
    err.print(f"wrote {out / 'groups.json'}", highlight=False)
    for group, row in manifest["groups"].items():
        out_console.print(
            f"{group}: {len(row['dataset_args'])} datasets, {row['episodes']} episodes, {row['frames']} frames\n  "
            + " ".join(f"--dataset {arg}" for arg in row["dataset_args"]),
            highlight=False,
        )


def _reuse_pairs(values: list[str]) -> dict[str, Path]:
    """``--reuse NAME=DIR`` values → {NAME: DIR}; a malformed or repeated NAME is an error naming it."""
    pairs: dict[str, Path] = {}
    for value in values:
        name, sep, path = value.partition("=")
        if not sep or not name.strip() or not path.strip():
            raise InputError(f"--reuse {value!r}: expected NAME=DIR, e.g. P_sim=data/diversified")
        if name.strip() in pairs:
            raise InputError(f"--reuse {name.strip()}: given twice")
        pairs[name.strip()] = Path(path.strip())
    return pairs
