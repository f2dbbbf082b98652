"""``handprior report``: the self-contained HTML report (and ``report.json``) of one or more RUN_DIRs."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from handprior.cli import app
from handprior.cli._common import err, input_errors, progress
from handprior.cli.metrics import WINDOW_HELP, check_window, load_sources
from handprior.metrics.cells import MetricParams, compute_metrics
from handprior.metrics.handprior_score import DEFAULT_LAM, DEFAULT_T0
from handprior.metrics.window import SIM_DEFAULT_WINDOW, parse_window


@app.command()
def report(
    paths: list[Path] = typer.Argument(..., metavar="RUN_DIR", help="Rollout stores (LeRobot datasets are read too)."),
    out: Path = typer.Option(Path("report.html"), "--out", help="The HTML file; report.json is written beside it "
                             "(same name, .json)."),
    study: Optional[Path] = typer.Option(None, "--study", help="study.json: title, PCA map, which policies are "
                                         "before/after, the swap and its control (docs/report.md)."),
    window: str = typer.Option(SIM_DEFAULT_WINDOW, "--window", help=WINDOW_HELP, callback=check_window),
    t0: int = typer.Option(DEFAULT_T0, "--t0", min=0, help="First step of the window."),
    lam: float = typer.Option(DEFAULT_LAM, "--lam", help="λ: weight of hand magnitude in the side activity."),
) -> None:
    """One HTML file with the paper's figures and tables for whatever the runs contain, plus report.json.

    The numbers are those of `handprior metrics` on the same RUN_DIRs with the same --window/--t0/--lam.
    """
    from handprior.report.build import SECTIONS, build_report
    from handprior.report.study import Study, load_study

    with input_errors():
        the_study = load_study(study) if study is not None else Study()
        length = parse_window(window)
        sources = load_sources(paths)
        params = MetricParams(window=length.in_steps(sources.control_hz), t0=t0, lam=lam)
        result = compute_metrics(sources.labels, sources.steps, params)
        with progress(transient=True) as bar:
            task = bar.add_task("report", total=len(SECTIONS), status="")
            files = build_report(paths, result, sources.control_hz, the_study, out,
                                 on_section=lambda name: bar.update(task, advance=1, status=name), steps=sources.steps)
    err.print(f"wrote {files.html} and {files.json}")
