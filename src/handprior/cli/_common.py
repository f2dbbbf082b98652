"""What every sub-command shares: the stderr console, progress bars, and clean failures."""

from __future__ import annotations

import contextlib
from typing import Iterator, NoReturn

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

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
