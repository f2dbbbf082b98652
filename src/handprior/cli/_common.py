"""What every sub-command shares: the stderr console, progress bars, and clean failures."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import TYPE_CHECKING, Iterator, Mapping, NoReturn

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.text import Text

from handprior.errors import HandpriorError, InputError

if TYPE_CHECKING:
    from handprior.sources import Sources

__all__ = ["InputError", "err", "fail", "input_errors", "labelled", "progress", "read_sources"]

err = Console(stderr=True, markup=False, highlight=False)
"""Messages and progress go to stderr, so stdout carries only results (e.g. ``--json``). No markup: paths and
messages hold ``[...]`` (``run[v2]``) that must print as they are; styles come from :func:`labelled`."""


def labelled(label: str, style: str, message: str) -> Text:
    """``label`` in ``style``, then ``message`` printed literally (never read as markup)."""
    return Text.assemble((label, style), " ", message)


def fail(message: str) -> NoReturn:
    """Print ``message`` to stderr as one line and exit 1, without a traceback."""
    err.print(labelled("error:", "bold red", " ".join(message.split())), soft_wrap=True)  # paths stay whole
    raise typer.Exit(1)


@contextlib.contextmanager
def input_errors() -> Iterator[None]:
    """Turn an expected failure (:class:`~handprior.errors.HandpriorError`) into its one line and exit 1.

    Anything else is a bug and keeps its traceback. ``OSError`` of a user's file (missing, a directory, no
    permission) is expected too: its message names the file."""
    try:
        yield
    except HandpriorError as exc:
        fail(str(exc))
    except OSError as exc:
        if exc.filename is None:
            raise
        fail(f"{exc.filename}: {exc.strerror or exc}")


def progress(transient: bool = False) -> Progress:
    """A rich progress bar with ETA on stderr."""
    return Progress(
        TextColumn("{task.description}", style="bold", markup=False),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[status]}", markup=False),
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
                               warn=lambda message: err.print(labelled("warning:", "yellow", message)))
        bar.update(task, completed=len(paths))
    return sources
