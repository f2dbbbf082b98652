"""The ``handprior`` command: one sub-command per module of this package, assembled here."""

from __future__ import annotations

import sys

INTERRUPTED = "interrupted; re-run the same command to resume"
"""What every command says on Ctrl-C, whenever it comes (the stores, datasets and checkpoints resume)."""


def _interrupt_hook(kind, value, traceback) -> None:
    """A Ctrl-C that reaches the top (e.g. during the first imports, before any command runs) is one line, not a
    traceback; a spawned worker stays silent (its parent speaks). Every other exception keeps its traceback."""
    if issubclass(kind, KeyboardInterrupt):
        import multiprocessing

        if multiprocessing.parent_process() is None:
            print(INTERRUPTED, file=sys.stderr)
        return
    sys.__excepthook__(kind, value, traceback)


sys.excepthook = _interrupt_hook  # before the imports below: Ctrl-C during them is already one line

import typer  # noqa: E402
from typer._click import exceptions as usage  # noqa: E402  (the click typer raises: it vendors its own)

app = typer.Typer(
    name="handprior",
    help=(
        "Diagnose and mitigate policy-induced hand priors of bimanual G1-Dex3 manipulation policies.\n\n"
        "Exit codes: 0 ok, 1 bad input or infeasible, 2 usage."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _register() -> None:
    # Each sub-command lives in its own module; importing it adds it to ``app``.
    import importlib
    import pkgutil

    for info in pkgutil.iter_modules(__path__):
        if not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")


MAX_FLAG_INT = 2**31 - 1
"""Largest integer any flag takes: beyond it no count, size or seed is meant, and numpy's int32/int64 columns and
process counts would overflow or exhaust memory before a flag's own check could say so."""


def _check_numbers(command) -> None:
    """Wrap each sub-command so that every integer flag lies within ±:data:`MAX_FLAG_INT` and every float flag is
    finite, as a usage error naming the flag, before the command runs (one rule for every command)."""
    import functools
    import math

    if hasattr(command, "commands"):
        for sub in command.commands.values():
            _check_numbers(sub)
        return
    flags = {p.name: (p.opts or [p.name])[0] for p in command.params}
    callback = command.callback

    @functools.wraps(callback)
    def checked(**values):
        for name, value in values.items():
            for item in value if isinstance(value, (list, tuple)) else [value]:
                if isinstance(item, bool):
                    continue
                if isinstance(item, int) and abs(item) > MAX_FLAG_INT:
                    raise usage.BadParameter(f"{item} is out of range (at most {MAX_FLAG_INT:,})",
                                             param_hint=flags[name])
                if isinstance(item, float) and not math.isfinite(item):
                    raise usage.BadParameter(f"{item} is not a finite number", param_hint=flags[name])
        return callback(**values)

    command.callback = checked


def run(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``) and return its exit code.

    A usage error is one line on stderr (exit 2), a Ctrl-C is :data:`INTERRUPTED` (exit 130); the commands print
    their own expected failures (exit 1, ``_common.input_errors``); anything else is a bug and propagates.
    """
    _register()
    command = typer.main.get_command(app)
    _check_numbers(command)
    try:
        code = command.main(args=argv, prog_name="handprior", standalone_mode=False)
    except usage.NoArgsIsHelpError as exc:  # `handprior poses`: its help, as --help would
        typer.echo(exc.ctx.get_help(), err=True)
        return 2
    except usage.UsageError as exc:
        where = f" ({exc.ctx.command_path} --help)" if exc.ctx is not None else ""
        typer.echo(f"error: {_one_line(exc.format_message())}{where}", err=True)
        return exc.exit_code
    except usage.ClickException as exc:
        typer.echo(f"error: {_one_line(exc.format_message())}", err=True)
        return exc.exit_code
    except typer.Abort:
        code = 130
    if code == 130:
        typer.echo(INTERRUPTED, err=True)
    return code if isinstance(code, int) else 0


def _one_line(message: str) -> str:
    return " ".join(message.split())


def main() -> None:
    from handprior.memory import configure_process_memory

    configure_process_memory()
    sys.exit(run())
