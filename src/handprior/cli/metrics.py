"""``handprior metrics``: HandPriorScore, rates and intervals for rollout stores and LeRobot datasets.

Each PATH is a RUN_DIR (``manifest.json`` / ``episodes/``) or a LeRobot dataset (``meta/info.json``). σ is pooled
over the study's reference pool (:func:`study_params`), as ``report`` pools it. The PATHs are read by
:func:`handprior.sources.load_sources`, as ``report`` reads them.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from handprior.cli import app
from handprior.cli._common import InputError, err, input_errors, labelled, read_sources
from handprior.data.lerobot import parse_field_map, read_episodes_meta
from handprior.embodiment import DOF
from handprior.metrics.cells import (
    CellStats,
    MetricParams,
    MetricsResult,
    compute_metrics,
    metrics_document,
    pooled_sigma,
)
from handprior.metrics.window import WindowError, parse_window
from handprior.metrics.rates import Rate
from handprior.report.study import Study, load_study
from handprior.sources import Sources, reference_policies

def metric_params(window: str, control_hz: float | None, t0: int, lam: float) -> MetricParams:
    """The HandPriorScore parameters of ``--window`` (in steps at the sources' ``control_hz``), ``--t0`` and
    ``--lam``; ``InputError`` naming a bad flag."""
    if not (math.isfinite(lam) and lam >= 0):
        raise InputError(f"--lam must be a finite number ≥ 0, got {lam:g}")
    return MetricParams.at_rate(control_hz, window, t0=t0, lam=lam)


def study_params(params: MetricParams, sources: Sources, study: Study) -> MetricParams:
    """``params`` with the σ pool of ``study``, the sources' scripted-kind policies left out
    (:func:`handprior.report.evidence.study_sigma_pool`): ``metrics`` and ``report`` pool the same episodes."""
    from handprior.report.evidence import study_sigma_pool

    outside = reference_policies(run.manifest for run in sources.runs)
    return replace(params, sigma_pool=study_sigma_pool(study, outside))


def _sigma_from(path: Path, params: MetricParams, field_map: dict[str, str], episodes_meta: Path | None) -> np.ndarray:
    """σ from a ``metrics --json`` output file, or pooled over a RUN_DIR / dataset with the same window."""
    if path.is_file():
        try:
            sigma = json.loads(path.read_text())["sigma"]
            sigma = np.asarray(sigma, dtype=np.float64)
        except (OSError, ValueError, KeyError, TypeError):
            raise InputError(f"{path}: --sigma-from needs a metrics --json output with a 'sigma' list") from None
        if sigma.shape != (DOF,) or not np.isfinite(sigma).all():
            raise InputError(f"{path}: 'sigma' must be {DOF} finite numbers")
        return sigma
    sources = read_sources([path], field_map, episodes_meta)
    return pooled_sigma(sources.labels, sources.steps, replace(params, sigma_pool=sources.sigma_pool()))


WINDOW_HELP = (
    "T: decision-window length in control steps (120, the paper's T) or seconds (1.5s, converted with the "
    "sources' control rate); the default ends before the scripted expert's median first contact (docs/metrics.md)."
)



def check_window(value: str) -> str:
    """Typer callback: a malformed ``--window`` is a usage error (exit 2)."""
    try:
        parse_window(value)
    except WindowError as exc:
        raise typer.BadParameter(str(exc)) from None
    return value


@app.command()
def metrics(
    paths: list[Path] = typer.Argument(..., metavar="PATH", help="RUN_DIRs and/or LeRobot dataset directories."),
    window: str = typer.Option(MetricParams.DEFAULT_WINDOW, "--window", help=WINDOW_HELP, callback=check_window),
    t0: int = typer.Option(MetricParams.t0, "--t0", min=0, help="First step of the window."),
    lam: float = typer.Option(MetricParams.lam, "--lam", help="λ: weight of hand magnitude in the side activity."),
    sigma_from: Optional[Path] = typer.Option(
        None, "--sigma-from", help="Take σ from a metrics --json file, or pool it over this RUN_DIR/dataset."
    ),
    study: Optional[Path] = typer.Option(
        None, "--study", help="study.json: σ is pooled over its main episodes and learned policies, as in `report`."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the handprior.metrics/1 JSON document only."),
    field_map: Optional[list[str]] = typer.Option(
        None, "--map", help="Rename dataset fields/cameras: old=new[,old2=new2] (repeatable)."
    ),
    episodes_meta: Optional[Path] = typer.Option(
        None, "--episodes-meta", help="CSV/JSONL keyed by episode_index with episode fields a dataset lacks."
    ),
) -> None:
    """HandPriorScore (H_prior, H_target, μ per apple side), success and hand rates with 95 % intervals.

    σ is pooled over the learned policies' full-observation, no-intervention episodes of the PATHs (--study: its
    main episodes, no composition run; docs/metrics.md "The σ pool"), or taken from --sigma-from.
    """
    with input_errors():
        mapping = parse_field_map(field_map)
        if episodes_meta is not None:
            read_episodes_meta(episodes_meta)  # refused now, even when only RUN_DIRs (which never read it) are given
        sources = read_sources(paths, mapping, episodes_meta)
        the_study = load_study(study) if study is not None else Study()
        params = study_params(metric_params(window, sources.control_hz, t0, lam), sources, the_study)
        if sigma_from is None and not (sources.labels.ok & sources.labels.full_observation).any():
            raise InputError(
                f"none of the {len(sources.labels.ok)} episodes of {', '.join(map(str, paths))} is an ok "
                "full-observation episode, so there is nothing to score; re-running `handprior eval` retries "
                "timeout and connection_lost episodes, and `handprior report` shows the failures"
            )
        sigma = None if sigma_from is None else _sigma_from(sigma_from, params, mapping, episodes_meta)
        result = compute_metrics(sources.labels, sources.steps, params, sigma)
    _warn_short(result)
    if as_json:
        typer.echo(json.dumps(metrics_document(result, sources.control_hz), allow_nan=False))
    else:
        pool = int(result.params.sigma_pool.mask(result.labels).sum())
        sigma_source = f"σ from {sigma_from}" if sigma_from else f"σ pooled over {pool} episodes (docs/metrics.md)"
        _print_tables(result, sources.control_hz, sigma_source)


def _warn_short(result: MetricsResult) -> None:
    n_short = sum(c.stats.n_short for c in result.cells)
    if n_short:
        err.print(labelled(
            "note:", "yellow", f"{n_short} episode(s) have fewer than T = {result.params.window} steps after "
            f"t0 = {result.params.t0}; they are scored on the steps they have (listed under summary.short_episodes)"
        ))


# --- the readable tables ---------------------------------------------------------------------------------------


def _print_tables(result: MetricsResult, control_hz: float | None, sigma_source: str) -> None:
    out = Console(markup=False)  # pose and policy names print as they are
    if not out.is_terminal:  # a file or a pipe: do not squeeze the tables into 80 columns
        out = Console(width=200, markup=False)
    p = result.params
    seconds = f" = {p.window / control_hz:g} s at {control_hz:g} Hz" if control_hz else ""
    out.print(
        labelled("HandPriorScore", "bold", f"window T = {p.window} steps{seconds}, t0 = {p.t0}, λ = {p.lam:g}, "
                 f"ε = {p.eps:g}; {sigma_source}; 95 % intervals: Wilson for rates, bootstrap for μ and H"),
        highlight=False,
    )
    cells = _table("policy × pose", ["policy", "pose", "condition"])
    for c in result.cells:
        cells.add_row(c.policy, c.pose, c.condition, *_stat_columns(c.stats))
    out.print(cells)
    groups = _table(
        "summary: all poses, diversified (pose01–pose08), diagnostic (the rest)", ["policy", "group", "condition"]
    )
    for g in result.groups:
        groups.add_row(g.policy, f"{g.group} ({len(g.poses)})", g.condition, *_stat_columns(g.stats))
    out.print(groups)


def _table(title: str, keys: list[str]) -> Table:
    table = Table(title=title, title_justify="left", header_style="bold")
    for key in keys:
        table.add_column(key)
    for column in ("n (excl.)", "success", "μ left / center / right", "H_prior", "H_target",
                   "R-hand on L", "L-hand on R", "wrong hand", "indecision"):
        table.add_column(column, justify="right", no_wrap=True)
    return table


def _stat_columns(s: CellStats) -> list[str]:
    return [
        f"{s.n_episodes}" + (f" ({s.n_excluded})" if s.n_excluded else ""),
        _rate_with_ci(s.success),
        " / ".join(_signed(m) for m in s.mu),
        f"{_signed(s.h_prior)} {_interval(s.h_prior_ci95)}",
        f"{_signed(s.h_target)} {_interval(s.h_target_ci95)}",
        _fraction(s.right_hand_left_target),
        _fraction(s.left_hand_right_target),
        _fraction(s.wrong_hand),
        _fraction(s.bimanual_indecision),
    ]


def _signed(x: float) -> str:
    return "—" if math.isnan(x) else f"{x:+.3f}"


def _interval(pair) -> str:
    lo, hi = float(pair[0]), float(pair[1])
    return "" if math.isnan(lo) or math.isnan(hi) else f"[{lo:+.2f}, {hi:+.2f}]"


def _rate_with_ci(rate: Rate) -> str:
    if not rate.n:
        return "—"
    lo, hi = rate.ci95
    return f"{float(rate.value):.0%} [{float(lo):.0%}, {float(hi):.0%}]"


def _fraction(rate: Rate) -> str:
    return "—" if not rate.n else f"{int(rate.k)}/{int(rate.n)} ({float(rate.value):.0%})"
