"""The ``handprior`` command: one sub-command per module of this package, assembled here."""

from __future__ import annotations

import typer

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


def main() -> None:
    from handprior.memory import configure_process_memory

    configure_process_memory()
    _register()
    app()
