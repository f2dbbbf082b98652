"""``handprior report``: the self-contained HTML report (and ``report.json``) of one or more RUN_DIRs."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer

from handprior.cli import app
from handprior.cli._common import InputError, err, input_errors, labelled, progress, read_sources
from handprior.cli._outputs import Input, Output, check_outputs, derived
from handprior.cli.metrics import WINDOW_HELP, check_window, metric_params, study_params
from handprior.embodiment import DOF
from handprior.metrics.cells import MetricParams, compute_metrics


@app.command()
def report(
    paths: list[Path] = typer.Argument(..., metavar="RUN_DIR", help="Rollout stores (LeRobot datasets are read too)."),
    out: Path = typer.Option(Path("report.html"), "--out", help="The HTML file; report.json is written beside it "
                             "(same name, .json)."),
    study: Optional[Path] = typer.Option(None, "--study", help="study.json: title, PCA map, which policies are "
                                         "before/after, the swap and its control (docs/report.md)."),
    window: str = typer.Option(MetricParams.DEFAULT_WINDOW, "--window", help=WINDOW_HELP, callback=check_window),
    t0: int = typer.Option(MetricParams.t0, "--t0", min=0, help="First step of the window."),
    lam: float = typer.Option(MetricParams.lam, "--lam", help="λ: weight of hand magnitude in the side activity."),
    compare: bool = typer.Option(False, "--compare", help="Two RUN_DIRs A B side by side (before/after a remedy, "
                                 "two recipes): per cell the paired B − A differences with intervals, and the "
                                 "findings of both with what changed (docs/report.md)."),
) -> None:
    """One HTML file with the paper's figures and tables for whatever the runs contain, plus report.json.

    The numbers are those of `handprior metrics` on the same RUN_DIRs with the same --window/--t0/--lam.
    """
    from handprior.report.build import SECTIONS, build_report, check_report_path
    from handprior.report.study import Study, load_study

    with input_errors():
        check_report_path(out)
        check_outputs([Output("--out", out), derived("--out", out, ".json")],
                      [Input("--study", study) if study else None, *(Input("RUN_DIR", p) for p in paths)])
        the_study = load_study(study) if study is not None else Study()
        if compare:
            _compare(paths, out, the_study, lambda hz: metric_params(window, hz, t0, lam))
            return
        sources = read_sources(paths)
        params = study_params(metric_params(window, sources.control_hz, t0, lam), sources, the_study)
        sigma = None
        if not (sources.labels.ok & sources.labels.full_observation).any():
            # Nothing to score, but the report still shows what happened (statuses, errors, manifests).
            err.print(labelled("note:", "yellow", "no full-observation episode is ok: the report shows the failures only"))
            sigma = np.full(DOF, np.nan)
        result = compute_metrics(sources.labels, sources.steps, params, sigma)
        with progress(transient=True) as bar:
            task = bar.add_task("report", total=len(SECTIONS), status="")
            try:
                files = build_report(paths, result, sources.control_hz, the_study, out, runs=list(sources.runs),
                                     on_section=lambda name: bar.update(task, advance=1, status=name),
                                     steps=sources.steps)
            except OSError as exc:
                raise InputError(f"--out {out}: cannot write the report ({exc.strerror or exc})") from None
    err.print(f"wrote {files.html} and {files.json}")


def _compare(paths: list[Path], out: Path, study, params_for) -> None:
    from handprior.report.compare import build_comparison, load_side

    if len(paths) != 2:
        raise InputError(f"--compare takes two RUN_DIRs, A and B ({len(paths)} given)")
    with progress(transient=True) as bar:
        bar.add_task("comparing", total=None, status=f"{paths[0]} → {paths[1]}")
        sides = [load_side(path, params_for, study) for path in paths]
        html_path, json_path = build_comparison(*sides, out)
    err.print(f"wrote {html_path} and {json_path}")
