"""``handprior demo``: the paper's whole diagnosis-and-mitigation loop on the built-in simulator."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from handprior.cli import app
from handprior.cli._common import err, fail, input_errors
from handprior.cli._outputs import Input, Output, check_outputs
from handprior.demo.design import FULL, MAX_SEEDS, QUICK


@app.command("demo")
def demo(
    quick: bool = typer.Option(False, "--quick", help="Small sizes, weak policies: 11–23 minutes on 2 cores, by CPU (README)."),
    out: Path = typer.Option(Path("handprior-demo"), "--out", help="Demo directory; re-running resumes it."),
    workers: int = typer.Option(0, "--workers", min=0, help="Worker processes for collection and evaluation (default: CPU count)."),
    sizes: Path = typer.Option(
        None, "--sizes", help="JSON object overriding fields of the demo's sizes (handprior.demo.DemoSizes), "
        "e.g. {\"train_steps\": 200}; for experiments and tests.",
    ),
    seeds: int = typer.Option(
        None, "--seeds", min=1, max=MAX_SEEDS, help=f"Training seeds K per A-group recipe (default {FULL.seeds}, {QUICK.seeds} with "
        "--quick; diversified_H gets K + 1: seed 0 chooses the pose to augment, seeds 1..K are compared there); "
        "each recipe keeps its evaluation episodes per cell, split over its K checkpoints.",
    ),
    configs: str = typer.Option(
        None, "--configs", help="Also the training-composition study: collect the stand-in groups, train the paper's "
        "Table II configurations of these groups and evaluate them on the 17 poses: letters a (A1, A2), b (B1–B3), "
        "c (C1, C2), d (D), e (E) and single IDs (A1, C1, …), comma-separated, or all.",
    ),
) -> None:
    """Build the pose sets, collect the coupled, diversified and stand-in real demonstrations, train the built-in
    policy (coupled-H, coupled-W, diversified-H, diversified-W, each with --seeds training seeds), evaluate every
    checkpoint and the scripted expert on the 17 poses, run the paper's joint swaps, probe the most biased pose
    with joint swaps and wrist masks (seed-0 checkpoints), augment the weakest pose, retrain with it and with a
    sham (as many episodes elsewhere), re-evaluate, and write DIR/report.html (times: README).

    With --configs, also collect the dataset groups, train the chosen Table II configurations and evaluate them on
    the 17 poses (A1 and A2 are the diversified-H and diversified-W recipes, not trained again); the report's
    composition section compares them.

    Every step is a handprior command (listed in DIR/commands.sh); an interrupted demo resumes where it stopped.
    """
    from handprior.demo import Demo, DemoStepFailed, parse_configs
    from handprior.evaluation.backends import default_workers

    with input_errors():
        check_outputs([Output("--out", out, "directory")], [Input("--sizes", sizes) if sizes else None])
    chosen = QUICK if quick else FULL
    if sizes is not None:
        try:
            chosen = chosen.with_overrides(json.loads(sizes.read_text()))
        except (OSError, ValueError, TypeError) as exc:
            fail(f"--sizes {sizes}: {exc}")
    if seeds is not None:
        chosen = chosen.with_seeds(seeds)
    try:
        chosen_configs = parse_configs(configs) if configs is not None else ()
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--configs") from None
    runner = Demo(out=out, sizes=chosen, quick=quick or sizes is not None, workers=workers or default_workers(),
                  log=lambda line: err.print(line, markup=False, highlight=False), configs=chosen_configs)
    try:
        report = runner.run()
    except DemoStepFailed as exc:
        fail(f"{exc}\n(re-run the same command to resume from this step)")
    err.print(f"wrote {report} and {report.with_suffix('.json')}")
