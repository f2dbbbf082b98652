"""Assemble the report: one section per analysis (HTML and its numbers), written as ``report.html`` and, beside
it, ``report.json`` (schema ``handprior.report/1``) with the ``handprior.metrics/1`` document of the same call.

Data flow: the caller reads the PATHs and runs :func:`handprior.metrics.compute_metrics` (as ``handprior
metrics`` does); :func:`build_report` puts that result in a :class:`~handprior.report.context.Context`, runs
every section of :data:`handprior.report.sections.SECTIONS` on it and writes the page (:mod:`.html`).
"""

from __future__ import annotations

import datetime
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import matplotlib

from handprior.errors import InputError
from handprior import __version__, fileio
from handprior.metrics.cells import MetricsResult, metrics_document
from handprior.metrics.handprior_score import RaggedSteps
from handprior.report import html
from handprior.report.analyses import Cells
from handprior.report.context import Context, json_ready
from handprior.report.sections import SECTIONS, SUMMARIES
from handprior.report.study import Study, StudyError
from handprior.sources import RunRecords, read_runs

SCHEMA = "handprior.report/1"


@dataclass(frozen=True)
class ReportFiles:
    html: Path
    json: Path


def build_report(paths: list[Path], result: MetricsResult, control_hz: float | None, study: Study, out: Path,
                 on_section: Callable[[str], None] | None = None, runs: list[RunRecords] | None = None,
                 steps: RaggedSteps | None = None) -> ReportFiles:
    """Write ``out`` (HTML) and ``out`` with suffix ``.json``; ``StudyError`` when the study names something the
    runs lack. ``runs``: the PATHs' records as :func:`handprior.sources.load_sources` returned them (read again
    from ``paths`` when not given); ``steps`` (those ``result`` was computed from) lets sections recompute the
    metrics."""
    check_report_path(out)
    runs = read_runs(paths) if runs is None else runs
    context = Context(result, control_hz, runs, study, steps)
    context.out = Path(out)  # sections that write beside the page (drill-down videos) need to know where
    check_study(study, context.cells)
    with matplotlib.rc_context({"text.parse_math": False}):  # pose and policy names are shown literally ($, _)
        built = {}
        for build in [b for b in SECTIONS if b not in SUMMARIES] + list(SUMMARIES):
            built[build] = build(context)
            context.built[built[build].id] = built[build]
            if on_section:
                on_section(built[build].id)
    sections = [built[build] for build in SECTIONS]
    subtitle = [f"{len(paths)} source(s): " + ", ".join(str(p) for p in paths),
                f"HandPriorScore {context.window}; handprior {__version__}"]
    document = {
        "schema": SCHEMA,
        "title": study.title,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "package_version": __version__,
        "sources": [str(p) for p in paths],
        "study": None if study.path is None else str(study.path),
        "metrics": metrics_document(result, control_hz),
        "sections": {s.id: {"title": s.title, "available": s.available, **s.data} for s in sections},
    }
    out = Path(out)
    json_path = out.with_suffix(".json")
    fileio.write_text(out, html.page(study.title, subtitle, sections))
    fileio.write_text(json_path, json.dumps(json_ready(document), indent=1, allow_nan=False) + "\n")
    return ReportFiles(html=out, json=json_path)


def check_study(study: Study, cells: Cells) -> None:
    """Every policy, pose and condition the study names exists in the runs."""
    policies, poses = set(cells.policies()), set(cells.poses())
    conditions = set(cells.intervention_conditions())

    def need(value: str | None, known: set[str], field: str, kind: str) -> None:
        if value is not None and value not in known:
            raise StudyError(f"{study.path}: {field} names {kind} {value!r}, which the runs do not have "
                             f"(they have: {', '.join(sorted(known)) or 'none'})")

    def recipe(name: str | None, field: str) -> None:
        """A recipe's checkpoints (a name that is no key of ``seeds``: the policy itself)."""
        for checkpoint in study.checkpoints(name) if name is not None else ():
            need(checkpoint, policies, field if checkpoint == name else f"{field} (seeds.{name})", "policy")

    for key, comparison in (("diversification", study.diversification), ("wrist", study.wrist)):
        if comparison is None:
            continue
        for side in ("before", "after"):
            for i, name in enumerate(getattr(comparison, side)):
                recipe(name, f"{key}.{side}[{i}]")
        for i, name in enumerate(comparison.poses or ()):
            need(name, poses, f"{key}.poses[{i}]", "pose")
    if study.augmentation:
        need(study.augmentation.pose, poses, "augmentation.pose", "pose")
        for side in ("before", "after", "sham"):
            recipe(getattr(study.augmentation, side), f"augmentation.{side}")
        for i, name in enumerate(study.augmentation.selection_policies):
            need(name, policies, f"augmentation.selection_policies[{i}]", "policy")
    for key, swap in (("swap", study.swap), ("controls.swap", study.controls and study.controls.swap)):
        if not swap:
            continue
        need(swap.intervention, conditions, f"{key}.intervention", "intervention")
        need(swap.control, conditions, f"{key}.control", "intervention")
        need(swap.reverse, conditions, f"{key}.reverse", "intervention")
        need(swap.reverse_control, conditions, f"{key}.reverse_control", "intervention")
        need(swap.source, poses, f"{key}.source", "pose")
        need(swap.policy, policies, f"{key}.policy", "policy")
        recorded = {s for _, s, c in cells.stats if c == swap.intervention}
        need(swap.base, recorded, f"{key}.base", "the base pose of the intervention")
    for kind in ("scripted", "learned_prior"):
        for policy in getattr(study.controls, kind, {}):
            need(policy, policies, f"controls.{kind}.{policy}", "policy")
    for configuration, policy in (study.composition.configurations.items() if study.composition else ()):
        recipe(policy, f"composition.configurations.{configuration}")


def check_report_path(out: Path) -> None:
    """Refuse an ``--out`` the report cannot be written to without losing something (``ValueError``)."""
    out = Path(out)
    if out.suffix == ".json":
        raise InputError(f"--out {out}: the HTML report must not end in .json (report.json is written beside it)")
    for path in (out, out.with_suffix(".json")):
        if path.is_dir():
            raise InputError(f"--out {out}: {path} is a directory; give the HTML file's path, e.g. {path / 'report.html'}")
