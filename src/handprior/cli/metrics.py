"""``handprior metrics``: HandPriorScore, rates and intervals for rollout stores and LeRobot datasets.

Each PATH is a RUN_DIR (``manifest.json`` / ``episodes/``) or a LeRobot dataset (``meta/info.json``). Everything
given to one call forms one σ pool. :func:`load_sources` (sources → arrays) is public so that other commands
(e.g. ``report``) read sources exactly as ``metrics`` does.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from handprior.cli import app
from handprior.cli._common import InputError, err, input_errors, progress
from handprior.data.lerobot import is_dataset_dir, open_dataset, parse_field_map
from handprior.embodiment import DOF
from handprior.evaluation.store import CONDITION_NONE, WRIST_MASK_CONDITIONS, is_run_dir, read_episodes, read_steps
from handprior.metrics.cells import (
    CellStats,
    EpisodeLabels,
    MetricParams,
    MetricsResult,
    compute_metrics,
    metrics_document,
    pooled_sigma,
)
from handprior.metrics.handprior_score import DEFAULT_LAM, DEFAULT_T0, RaggedSteps
from handprior.metrics.window import SIM_DEFAULT_WINDOW, WindowError, parse_window
from handprior.metrics.rates import Rate, contralateral_hand

DATASET_POLICY = "dataset"
"""The policy of dataset episodes that do not name one."""


@dataclass(frozen=True)
class Sources:
    """Episodes of one or more PATHs as arrays.

    Attributes:
        labels, steps: aligned per-episode labels and ragged steps (excluded episodes have no steps).
        control_hz: the common control rate, or ``None`` when the sources disagree.
    """

    labels: EpisodeLabels
    steps: RaggedSteps
    control_hz: float | None


def load_sources(
    paths: list[Path], field_map: dict[str, str] | None = None, episodes_meta: Path | None = None
) -> Sources:
    """Read RUN_DIRs and LeRobot datasets into one batch; ``InputError``/``ValueError`` name the bad file."""
    parts: list[tuple[EpisodeLabels, RaggedSteps, float | None]] = []
    with progress(transient=True) as bar:
        task = bar.add_task("reading", total=len(paths), status="")
        for path in paths:
            bar.update(task, status=str(path))
            if is_run_dir(path):
                parts.append(_load_run(path))
            elif is_dataset_dir(path):
                parts.append(_load_dataset(path, field_map or {}, episodes_meta))
            else:
                raise InputError(
                    f"{path}: neither a RUN_DIR (manifest.json, episodes/) nor a LeRobot dataset (meta/info.json)"
                )
            bar.advance(task)
    rates = {hz for _, _, hz in parts if hz is not None}
    if len(rates) > 1:
        err.print(f"[yellow]warning:[/] the sources have different control rates ({sorted(rates)} Hz); "
                  "control_hz is reported as null and T means different durations")
    return Sources(
        labels=EpisodeLabels.concatenate([labels for labels, _, _ in parts]),
        steps=RaggedSteps(
            q=np.concatenate([steps.q for _, steps, _ in parts]),
            a=np.concatenate([steps.a for _, steps, _ in parts]),
            lengths=np.concatenate([steps.lengths for _, steps, _ in parts]),
        ),
        control_hz=rates.pop() if len(rates) == 1 else None,
    )


def _load_run(path: Path) -> tuple[EpisodeLabels, RaggedSteps, float | None]:
    table = read_episodes(path).to_pydict()
    ok = np.array([s == "ok" for s in table["status"]], dtype=bool)
    ids = np.array(table["episode_id"], dtype=object)
    q, a, ok_lengths = read_steps(path, list(ids[ok]))
    finite = np.isfinite(q).all(axis=1) & np.isfinite(a).all(axis=1)
    if not finite.all():
        row = int(np.argmin(finite))
        episode = int(np.searchsorted(np.cumsum(ok_lengths), row, side="right"))
        eid = ids[ok][episode]
        raise InputError(
            f"{path / 'steps' / (eid + '.parquet')}: episode {eid} has status ok but a NaN or infinite q/a at step "
            f"{row - (np.cumsum(ok_lengths) - ok_lengths)[episode]}"
        )
    lengths = np.zeros(len(ok), dtype=np.int64)
    lengths[ok] = ok_lengths
    labels = EpisodeLabels(
        policy=table["policy"],
        pose=table["pose"],
        condition=table["condition"],
        apple_location=table["apple_location"],
        episode_index=table["episode_index"],
        full_observation=table["full_observation"],
        ok=ok,
        success=_optional_flag(table["success"]),
        hand=[h or "" for h in table["hand"]],
        wrong_hand=_optional_flag(table["wrong_hand"]),
        bimanual_indecision=_optional_flag(table["bimanual_indecision"]),
    )
    rates = {hz for hz in table["control_hz"] if hz is not None}
    return labels, RaggedSteps(q=q, a=a, lengths=lengths), rates.pop() if len(rates) == 1 else None


def _load_dataset(
    path: Path, field_map: dict[str, str], episodes_meta: Path | None
) -> tuple[EpisodeLabels, RaggedSteps, float | None]:
    dataset = open_dataset(path, field_map=field_map, episodes_meta=episodes_meta)
    for episode in dataset.episodes:
        for name in ("pose", "apple_location"):
            if episode.get(name) is None:
                k = episode["episode_index"]
                raise InputError(
                    f"{dataset.field_source(k, name)}: episode {k} has no '{name}'; "
                    "supply the episode fields with --episodes-meta FILE (CSV or JSONL keyed by episode_index)"
                )
    frames = dataset.read_frames()
    episodes = dataset.episodes
    condition = [e.get("condition") or CONDITION_NONE for e in episodes]
    location = [e["apple_location"] for e in episodes]
    hand = [e.get("hand") or "" for e in episodes]
    wrong_hand = np.array(
        [np.nan if e.get("wrong_hand") is None else float(e["wrong_hand"]) for e in episodes], dtype=np.float64
    )
    derived = contralateral_hand(np.array(hand, dtype=str), np.array(location, dtype=str))
    labels = EpisodeLabels(
        policy=[e.get("policy") or DATASET_POLICY for e in episodes],
        pose=[e["pose"] for e in episodes],
        condition=condition,
        apple_location=location,
        episode_index=[e["episode_index"] for e in episodes],
        full_observation=[c not in WRIST_MASK_CONDITIONS for c in condition],
        ok=np.ones(len(episodes), dtype=bool),
        success=_optional_flag([e.get("success") for e in episodes]),
        hand=hand,
        wrong_hand=np.where(np.isnan(wrong_hand), derived, wrong_hand),
        bimanual_indecision=_optional_flag([e.get("bimanual_indecision") for e in episodes]),
    )
    steps = RaggedSteps(q=frames["observation.state"], a=frames["action"], lengths=[e["length"] for e in episodes])
    return labels, steps, dataset.fps


def _optional_flag(values) -> np.ndarray:
    return np.array([np.nan if v is None else float(bool(v)) for v in values], dtype=np.float64)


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
    sources = load_sources([path], field_map, episodes_meta)
    return pooled_sigma(sources.labels, sources.steps, params)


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
    window: str = typer.Option(SIM_DEFAULT_WINDOW, "--window", help=WINDOW_HELP, callback=check_window),
    t0: int = typer.Option(DEFAULT_T0, "--t0", min=0, help="First step of the window."),
    lam: float = typer.Option(DEFAULT_LAM, "--lam", help="λ: weight of hand magnitude in the side activity."),
    sigma_from: Optional[Path] = typer.Option(
        None, "--sigma-from", help="Take σ from a metrics --json file, or pool it over this RUN_DIR/dataset."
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

    σ is pooled over every full-observation episode of every PATH (or taken from --sigma-from).
    """
    with input_errors():
        length = parse_window(window)
        mapping = parse_field_map(field_map)
        sources = load_sources(paths, mapping, episodes_meta)
        params = MetricParams(window=length.in_steps(sources.control_hz), t0=t0, lam=lam)
        sigma = None if sigma_from is None else _sigma_from(sigma_from, params, mapping, episodes_meta)
        result = compute_metrics(sources.labels, sources.steps, params, sigma)
    _warn_short(result)
    if as_json:
        typer.echo(json.dumps(metrics_document(result, sources.control_hz), allow_nan=False))
    else:
        pool = int((result.labels.full_observation & result.labels.ok).sum())
        sigma_source = f"σ from {sigma_from}" if sigma_from else f"σ pooled over {pool} full-observation episodes"
        _print_tables(result, sources.control_hz, sigma_source)


def _warn_short(result: MetricsResult) -> None:
    n_short = sum(c.stats.n_short for c in result.cells)
    if n_short:
        err.print(
            f"[yellow]note:[/] {n_short} episode(s) have fewer than T = {result.params.window} steps after "
            f"t0 = {result.params.t0}; they are scored on the steps they have (listed under summary.short_episodes)"
        )


# --- the readable tables ---------------------------------------------------------------------------------------


def _print_tables(result: MetricsResult, control_hz: float | None, sigma_source: str) -> None:
    out = Console()
    if not out.is_terminal:  # a file or a pipe: do not squeeze the tables into 80 columns
        out = Console(width=200)
    p = result.params
    seconds = f" = {p.window / control_hz:g} s at {control_hz:g} Hz" if control_hz else ""
    out.print(
        f"[bold]HandPriorScore[/] window T = {p.window} steps{seconds}, t0 = {p.t0}, λ = {p.lam:g}, ε = {p.eps:g}; "
        f"{sigma_source}; 95 % intervals: Wilson for rates, bootstrap for μ and H",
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
