"""``handprior runs check RUN_DIR``: verify a rollout store's files and repair it as a resume would."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import typer

from handprior.cli import app
from handprior.cli._common import err, fail

runs_app = typer.Typer(help="Inspect and repair rollout stores (RUN_DIRs).", no_args_is_help=True)
app.add_typer(runs_app, name="runs")


@runs_app.command("check")
def check(
    run: Path = typer.Argument(..., metavar="RUN_DIR", help="The rollout store to check."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Only report; move nothing."),
    as_json: bool = typer.Option(False, "--json", help="Print the findings as JSON only."),
) -> None:
    """Check that every committed episode's files read back with the schema; move damaged episodes and
    orphaned step/reps files to RUN_DIR/damaged/<time>/ (nothing is deleted), so the next `handprior eval`
    with the same arguments runs those episodes again. Exit 0 when the store is (now) sound, 1 when --dry-run
    found damage.
    """
    from handprior.evaluation.integrity import check_store
    from handprior.evaluation.store import (
        RolloutStore,
        StoreError,
        StoreLockedError,
        is_run_dir,
        read_manifest,
    )
    from handprior.vocabulary import INFRASTRUCTURE_FAULTS

    if not run.is_dir() or not is_run_dir(run):
        fail(f"{run}: not a RUN_DIR (no manifest.json or episodes/)")
    try:
        read_manifest(run)
        if dry_run:
            found = check_store(run)
        else:
            with RolloutStore(run) as store:
                found = check_store(store.root, repair=True)
    except (StoreError, StoreLockedError, OSError) as exc:
        fail(str(exc))
    statuses = Counter(found.valid.values())
    document = {
        "run": str(run),
        "episodes": len(found.valid),
        "status": dict(sorted(statuses.items())),
        "damaged": found.damaged,
        "orphaned": [str(p) for p in found.orphaned],
        "moved_to": None if found.moved_to is None else str(found.moved_to),
    }
    if as_json:
        typer.echo(json.dumps(document))
        if not found.healthy and found.moved_to is None:
            raise typer.Exit(1)
        return
    err.print(f"{run}: {len(found.valid)} sound episodes ("
              + ", ".join(f"{k} {v}" for k, v in sorted(statuses.items())) + ")", highlight=False, soft_wrap=True)
    for problem in found.damaged.values():
        err.print(f"  damaged: {problem}", highlight=False, soft_wrap=True)
    for path in found.orphaned:
        err.print(f"  orphaned: {path} (no episode row)", highlight=False, soft_wrap=True)
    if found.moved_to is not None:
        err.print(f"moved aside to {found.moved_to}; re-run the same `handprior eval` to run those episodes again",
                  highlight=False, soft_wrap=True)
    elif not found.healthy:
        err.print("nothing moved (--dry-run)")
    if not found.healthy and found.moved_to is None:
        raise typer.Exit(1)  # --dry-run on a damaged store: exit 1, as --help says
    transient = sum(v for k, v in statuses.items() if k in INFRASTRUCTURE_FAULTS)
    if transient:
        err.print(f"{transient} episode(s) ended in an infrastructure fault; `handprior eval` re-runs timeout and "
                  "connection_lost episodes on resume, --retry-failed re-runs all of them", highlight=False, soft_wrap=True)
