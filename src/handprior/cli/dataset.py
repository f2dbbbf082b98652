"""``handprior dataset``: convert a LeRobot v2.1 dataset to v3.0, and check a dataset against what lerobot and
GR00T need. The work is :func:`handprior.data.v30.write_v30_copy` and :func:`handprior.data.check.check_dataset`.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from handprior.cli import app
from handprior.cli._common import err, fail, input_errors

dataset_app = typer.Typer(help="LeRobot datasets: convert to v3.0, check what lerobot and GR00T need.",
                          no_args_is_help=True)
app.add_typer(dataset_app, name="dataset")

FORMATS = ("v3.0",)


@dataset_app.command("convert")
def convert(
    src: Path = typer.Argument(..., metavar="SRC", help="A LeRobot v2.1 dataset (e.g. from `handprior collect`)."),
    dst: Path = typer.Argument(..., metavar="DST", help="The new dataset directory (must not exist, or be empty)."),
    to: str = typer.Option(..., "--to", help="Target format: v3.0."),
) -> None:
    """Write a copy of SRC in another LeRobot format; DST appears complete or not at all.

    The v3.0 copy has one data file and one video file per camera (frames bit-identical: videos are joined
    without re-encoding) and the per-episode stats columns lerobot 0.4 writes, quantiles included.
    """
    from handprior.data.v30 import write_v30_copy

    if to not in FORMATS:
        err.print(f"[bold red]error:[/] --to {to!r}: use one of {', '.join(FORMATS)}")
        raise typer.Exit(2)
    with input_errors():
        out = write_v30_copy(src, dst)
    err.print(f"wrote {out} (LeRobot {to})")


@dataset_app.command("check")
def check(
    path: Path = typer.Argument(..., metavar="DIR", help="A LeRobot v2.1 or v3.0 dataset."),
    as_json: bool = typer.Option(False, "--json", help="Print {dataset, ok, problems} as JSON only."),
) -> None:
    """Does DIR hold what lerobot (0.3 for v2.1, 0.4 for v3.0) and Isaac-GR00T N1.5 need to load it unchanged?

    Lists every problem with its file and the loader that needs it; exit 1 if there is any.
    """
    from handprior.data.check import check_dataset

    if not (path / "meta" / "info.json").is_file():
        fail(f"{path}: not a LeRobot dataset (no meta/info.json)")
    problems = check_dataset(path)
    if as_json:
        typer.echo(json.dumps({"dataset": str(path), "ok": not problems,
                               "problems": [{"path": p.path, "message": p.message, "needed_by": p.needed_by}
                                            for p in problems]}))
    else:
        for problem in problems:
            err.print(f"[red]✗[/] {problem}", highlight=False, soft_wrap=True)
        if not problems:
            err.print(f"[green]✓[/] {path}: lerobot and GR00T can load it as it is", highlight=False, soft_wrap=True)
    if problems:
        raise typer.Exit(1)
