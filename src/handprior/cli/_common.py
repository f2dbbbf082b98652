"""What every sub-command shares: the stderr console, progress bars, and clean failures."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import TYPE_CHECKING, Iterator, Mapping, NoReturn

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

if TYPE_CHECKING:
    from handprior.sources import Sources

err = Console(stderr=True)
"""Messages and progress go to stderr, so stdout carries only results (e.g. ``--json``)."""


class InputError(Exception):
    """Bad input: the message names the file, field, episode or joint. Exit code 1."""


def fail(message: str) -> NoReturn:
    """Print ``message`` to stderr and exit 1, without a traceback."""
    err.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)  # unwrapped: paths stay whole
    raise typer.Exit(1)


@contextlib.contextmanager
def input_errors() -> Iterator[None]:
    """Turn :class:`InputError` (and ``ValueError``/``KeyError``/``FileNotFoundError``) into exit 1."""
    try:
        yield
    except (InputError, ValueError, KeyError, FileNotFoundError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        fail(str(msg))


def progress(transient: bool = False) -> Progress:
    """A rich progress bar with ETA on stderr."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        console=err,
        transient=transient,
    )


def read_sources(
    paths: list[Path], field_map: Mapping[str, str] | None = None, episodes_meta: Path | None = None
) -> Sources:
    """:func:`handprior.sources.load_sources` with a transient progress bar and warnings on stderr."""
    from handprior.sources import load_sources

    with progress(transient=True) as bar:
        task = bar.add_task("reading", total=len(paths), status="")

        def on_source(path: Path) -> None:
            if bar.tasks[task].fields["status"]:
                bar.advance(task)
            bar.update(task, status=str(path))

        sources = load_sources(paths, field_map, episodes_meta, on_source=on_source,
                               warn=lambda message: err.print(f"[yellow]warning:[/] {message}"))
        bar.update(task, completed=len(paths))
    return sources
