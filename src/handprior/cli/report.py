"""``handprior report``: the self-contained HTML report (and ``report.json``) of one or more RUN_DIRs."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer

from handprior.cli import app
from handprior.cli._common import err, input_errors, progress, read_sources
from handprior.cli.metrics import WINDOW_HELP, check_window, metric_params
from handprior.embodiment import DOF
from handprior.metrics.cells import compute_metrics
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
    from handprior.report.build import SECTIONS, build_report, check_report_path
    from handprior.report.study import Study, load_study

    with input_errors():
        check_report_path(out)
        params = metric_params(window, t0, lam)
        the_study = load_study(study) if study is not None else Study()
        length = parse_window(window)
        sources = read_sources(paths)
        params = metric_params(length.in_steps(sources.control_hz), t0, lam)
        sigma = None
        if not (sources.labels.ok & sources.labels.full_observation).any():
            # Nothing to score, but the report still shows what happened (statuses, errors, manifests).
            err.print("[yellow]note:[/] no full-observation episode is ok: the report shows the failures only")
            sigma = np.full(DOF, np.nan)
        result = compute_metrics(sources.labels, sources.steps, params, sigma)
        with progress(transient=True) as bar:
            task = bar.add_task("report", total=len(SECTIONS), status="")
            try:
                files = build_report(paths, result, sources.control_hz, the_study, out, runs=list(sources.runs),
                                     on_section=lambda name: bar.update(task, advance=1, status=name),
                                     steps=sources.steps)
            except OSError as exc:
                raise ValueError(f"--out {out}: cannot write the report ({exc.strerror or exc})") from None
    err.print(f"wrote {files.html} and {files.json}")
