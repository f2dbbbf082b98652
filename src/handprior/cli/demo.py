"""``handprior demo``: the paper's whole diagnosis-and-mitigation loop on the built-in simulator."""

from __future__ import annotations

from pathlib import Path

import typer

from handprior.cli import app
from handprior.cli._common import err, fail


@app.command("demo")
def demo(
    quick: bool = typer.Option(False, "--quick", help="Small sizes that finish in about 20 minutes on 2 cores (weak policies)."),
    out: Path = typer.Option(Path("handprior-demo"), "--out", help="Demo directory; re-running resumes it."),
    workers: int = typer.Option(0, "--workers", help="Worker processes for collection and evaluation (default: CPU count)."),
) -> None:
    """Build the pose sets, collect the coupled, diversified and stand-in real demonstrations, train the built-in
    policy (coupled-H, diversified-H, diversified-W), evaluate on the 17 poses, probe the most biased pose with
    joint swaps and wrist masks, augment the weakest pose, retrain, re-evaluate, and write DIR/report.html.

    Every step is a handprior command (listed in DIR/commands.sh); an interrupted demo resumes where it stopped.
    """
    from handprior.demo import FULL, QUICK, Demo, DemoStepFailed
    from handprior.evaluation.backends import default_workers

    sizes = QUICK if quick else FULL
    runner = Demo(out=out, sizes=sizes, quick=quick, workers=workers or default_workers(), log=err.print)
    try:
        report = runner.run()
    except DemoStepFailed as exc:
        fail(f"{exc}\n(re-run the same command to resume from this step)")
    err.print(f"wrote {report} and {report.with_suffix('.json')}")
