"""``handprior dataset``: convert a LeRobot v2.1 dataset to v3.0, and check a dataset (or a GR00T mixture file)
against what lerobot and GR00T need. The work is :func:`handprior.data.v30.write_v30_copy` and
:mod:`handprior.data.check`.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from handprior.cli import app
from handprior.cli._common import err, fail, input_errors, labelled
from handprior.cli._outputs import Input, Output, check_outputs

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
        err.print(labelled("error:", "bold red", f"--to {to!r}: use one of {', '.join(FORMATS)}"))
        raise typer.Exit(2)
    with input_errors():
        check_outputs([Output("DST", dst, "directory")], [Input("SRC", src)])
        out = write_v30_copy(src, dst)
    err.print(f"wrote {out} (LeRobot {to})")


@dataset_app.command("check")
def check(
    path: Path = typer.Argument(..., metavar="DIR", help="A LeRobot v2.1 or v3.0 dataset, or a groot_mixture.json."),
    as_json: bool = typer.Option(False, "--json", help="Print {dataset, ok, loaders, problems} as JSON only."),
) -> None:
    """Does DIR hold what its real loaders need to load it unchanged? v2.1: lerobot 0.3 and Isaac-GR00T N1.5's
    LeRobotSingleDataset with its own unitree_g1 config; v3.0: lerobot 0.4 only (GR00T N1.5 reads no v3.0); a
    groot_mixture.json: GR00T N1.5's LeRobotMixtureDataset and each of its datasets.

    Lists every problem with its file and the loader that needs it; exit 1 if there is any.
    """
    from handprior.data.check import (
        GROOT_MIXTURE,
        GROOT_READS_NO_V30,
        LEROBOT_V30,
        check_dataset,
        check_groot_mixture,
        loaders,
    )

    if path.is_file():
        problems, checked_for = check_groot_mixture(path), f"{GROOT_MIXTURE} (and each dataset's loaders)"
    elif (path / "meta" / "info.json").is_file():
        problems, checked_for = check_dataset(path), loaders(path)
    else:
        fail(f"{path}: not a LeRobot dataset (no meta/info.json) nor a groot_mixture.json")
    if as_json:
        typer.echo(json.dumps({"dataset": str(path), "ok": not problems, "loaders": checked_for,
                               "problems": [{"path": p.path, "message": p.message, "needed_by": p.needed_by}
                                            for p in problems]}))
    else:
        for problem in problems:
            err.print(labelled("✗", "red", str(problem)), soft_wrap=True)
        if not problems:
            note = f" ({GROOT_READS_NO_V30})" if checked_for == LEROBOT_V30 else ""
            err.print(labelled("✓", "green", f"{path}: {checked_for} can load it as it is{note}"), soft_wrap=True)
    if problems:
        raise typer.Exit(1)
