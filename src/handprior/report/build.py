"""Assemble the report: one section per analysis (HTML and its numbers), written as ``report.html`` and, beside
it, ``report.json`` (schema ``handprior.report/1``) with the ``handprior.metrics/1`` document of the same call.

Data flow: the caller reads the PATHs and runs :func:`handprior.metrics.compute_metrics` (as ``handprior
metrics`` does); :func:`build_report` regroups that result (:mod:`.analyses`), draws it (:mod:`.figures`),
tabulates it (:mod:`.tables`), writes the findings (:mod:`.findings`) and the page (:mod:`.html`).
"""

from __future__ import annotations

import datetime
import json
import math
from collections import Counter
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Callable

import matplotlib
import numpy as np

from handprior import __version__, fileio
from handprior.metrics.cells import MetricsResult, metrics_document
from handprior.metrics.handprior_score import RaggedSteps
from handprior.metrics.paired import McNemarResult
from handprior.metrics.rates import Rate
from handprior.report import analyses, drilldown, figures, html, tables
from handprior.report.analyses import Cells, Comparison, InterventionRow
from handprior.report.composition import composition_section
from handprior.report.runs import read_representations
from handprior.report.sensitivity import build_section as pose_sensitivity
from handprior.report.study import Study, StudyError, read_pca_map
from handprior.report.paper_figures import fig1_section
from handprior.report.augmentation_view import fig5a_section, fig5b_section
from handprior.report.paper_interventions import fig7_section, table3_section
from handprior.report.paper_tables import table1_section, table2_section
from handprior.report.verdict_sections import findings_section, reading_section
from handprior.report.window_curve import window_curve_section
from handprior.sources import RunRecords, read_runs
from handprior.vocabulary import REPRESENTATION_NAMES, STAGES, STATUSES

SCHEMA = "handprior.report/1"
PCA_WIDTH = 760
"""CSS pixels: the map comes from ``handprior poses pca`` at print size."""


@dataclass(frozen=True)
class ReportFiles:
    html: Path
    json: Path


class Context:
    """The report's inputs and the analyses that several sections share (each computed once)."""

    def __init__(self, result: MetricsResult, control_hz: float | None, runs: list[RunRecords], study: Study,
                 steps: RaggedSteps | None = None):
        self.result, self.control_hz, self.runs, self.study = result, control_hz, runs, study
        self.out: Path | None = None
        """Where the page is written (set by :func:`build_report`)."""
        self.steps = steps  # the episodes' steps in the sources' order (sections that recompute the metrics)
        self.labels = result.labels
        pose_order = [pose for run in runs for pose in run.manifest.get("poses", {})]
        self.cells = Cells(result, list(dict.fromkeys(pose_order)))

    @property
    def window(self) -> str:
        p = self.result.params
        seconds = f" = {p.window / self.control_hz:g} s at {self.control_hz:g} Hz" if self.control_hz else \
            " (the sources' control rates differ, so T has no single duration)"
        return f"window T = {p.window} steps{seconds}, t0 = {p.t0}, λ = {p.lam:g}"

    @cached_property
    def matrix(self) -> analyses.SuccessMatrix:
        return analyses.success_matrix(self.cells)

    @cached_property
    def interventions(self) -> list[InterventionRow]:
        controls = frozenset({self.study.swap.control} if self.study.swap and self.study.swap.control else ())
        return analyses.intervention_rows(self.cells, self.labels, controls)

    @cached_property
    def masks(self) -> list[analyses.MaskRow]:
        return analyses.mask_rows(self.cells, self.labels)

    @cached_property
    def curves(self) -> list[analyses.DistanceCurve]:
        return analyses.distance_curves(read_representations(self.runs))

    @cached_property
    def diversification(self) -> list[Comparison]:
        d = self.study.diversification
        if d is None:
            return []
        policies = (*d.before, *d.after)
        poses = list(d.poses or (s for s in self.cells.poses() if all(self.cells.get(p, s) for p in policies)))
        return [analyses.compare_policies(self.cells, self.labels, b, a, poses) for b, a in zip(d.before, d.after)]

    @cached_property
    def augmentation(self) -> tuple[Comparison, Comparison] | None:
        """At the augmented pose, and over every pose both policies ran."""
        a = self.study.augmentation
        if a is None:
            return None
        return (analyses.compare_policies(self.cells, self.labels, a.before, a.after, [a.pose]),
                analyses.compare_policies(self.cells, self.labels, a.before, a.after))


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
    sections = []
    with matplotlib.rc_context({"text.parse_math": False}):  # pose and policy names are shown literally ($, _)
        for build in SECTIONS:
            sections.append(build(context))
            if on_section:
                on_section(sections[-1].id)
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

    for key, comparison in (("diversification", study.diversification), ("wrist", study.wrist)):
        if comparison is None:
            continue
        for side in ("before", "after"):
            for i, name in enumerate(getattr(comparison, side)):
                need(name, policies, f"{key}.{side}[{i}]", "policy")
        for i, name in enumerate(comparison.poses or ()):
            need(name, poses, f"{key}.poses[{i}]", "pose")
    if study.augmentation:
        need(study.augmentation.pose, poses, "augmentation.pose", "pose")
        need(study.augmentation.before, policies, "augmentation.before", "policy")
        need(study.augmentation.after, policies, "augmentation.after", "policy")
    if study.swap:
        need(study.swap.intervention, conditions, "swap.intervention", "intervention")
        need(study.swap.control, conditions, "swap.control", "intervention")
        need(study.swap.reverse, conditions, "swap.reverse", "intervention")
        need(study.swap.reverse_control, conditions, "swap.reverse_control", "intervention")
        need(study.swap.source, poses, "swap.source", "pose")
        need(study.swap.policy, policies, "swap.policy", "policy")
        recorded = {s for _, s, c in cells.stats if c == study.swap.intervention}
        need(study.swap.base, recorded, "swap.base", "the base pose of the intervention")
    for configuration, policy in (study.composition.configurations.items() if study.composition else ()):
        need(policy, policies, f"composition.configurations.{configuration}", "policy")


# --- sections --------------------------------------------------------------------------------------------------


def _overview(c: Context) -> html.Section:
    r = c.result
    pool = int((r.labels.full_observation & r.labels.ok).sum())
    conditions = sorted({cond for _, _, cond in c.cells.stats})
    facts = [
        ("sources", ", ".join(str(run.path) for run in c.runs)),
        ("HandPriorScore", f"{c.window}, ε = {r.params.eps:g}"),
        ("σ pool", f"{pool} ok full-observation episodes of every policy, pose and apple location"),
        ("intervals", f"rates: Wilson 95 %; μ, H_prior, H_target: bootstrap ({r.params.n_boot} replicates over "
                      f"episodes within cell × apple location, seed {r.params.seed}); paired tests: exact McNemar"),
        ("policies", ", ".join(sorted({policy for policy, _, _ in c.cells.stats}))),
        ("poses", ", ".join(c.cells.poses())),
        ("conditions", ", ".join(conditions)),
        ("episodes", f"{len(r.labels)} ({int((~r.labels.ok).sum())} excluded: status not ok)"),
    ]
    if c.study.quick:
        facts.append(("mode", "quick: small sizes, policies may be weak, the verdicts rest on few episodes"))
    body = tables.key_value_table(facts)
    if c.study.notes:
        body += html.heading("Notes") + html.bullet_list([html.escape(n) for n in c.study.notes])
    data = {"window": r.params.window, "window_s": r.params.window / c.control_hz if c.control_hz else None,
            "t0": r.params.t0, "lam": r.params.lam, "control_hz": c.control_hz, "sigma_pool_episodes": pool,
            "quick": c.study.quick, "notes": list(c.study.notes), "conditions": conditions}
    return html.Section("overview", "Overview", body, data)


def _success(c: Context) -> html.Section:
    m = c.matrix
    if not m.cells:
        return _unavailable("success", "Success per pose and policy (Fig. 2a)", "No full-observation episode.")
    body = html.figure(figures.success_heatmap(m), "success heatmap",
                       "Rows: initial poses; columns: policies; the last row is each policy's 'all' pose group "
                       "(every pose weighs the same), the last column pools each pose's cells. The paper's Fig. 2a: "
                       "PickApple success for each initial pose–policy pair, the last row and column the averages.")
    body += tables.success_table(m)
    data = {
        "poses": m.poses, "policies": m.policies,
        "cells": [{"pose": s, "policy": p, **rate_json(r)} for (s, p), r in m.cells.items()],
        "pose_average": {s: rate_json(r) for s, r in m.pose_average.items()},
        "policy_average": {p: rate_json(r) for p, r in m.policy_average.items()},
        "overall": rate_json(m.overall),
    }
    return html.Section("success", "Success per pose and policy (Fig. 2a)", body, data)


def _hand_prior(c: Context) -> html.Section:
    poses, policies = c.cells.poses(), c.cells.policies()
    title = "Hand prior: H_prior and H_target (Fig. 2b, 2c)"
    if not poses:
        return _unavailable("hand_prior", title, "No full-observation episode.")
    h_prior, h_target = analyses.score_matrix(c.cells, "h_prior"), analyses.score_matrix(c.cells, "h_target")
    body = html.paragraph(f"HandPriorScore over the initial decision {c.window}. H_prior > 0: residual right-hand "
                          "bias after averaging the left- and right-target conditions; H_target > 0: the early hand "
                          "preference moves toward the apple's side. Colour scales are centred at 0.")
    body += html.figure(figures.score_heatmaps(poses, policies, h_prior, h_target, f"T = {c.result.params.window}"),
                        "H_prior and H_target heatmaps",
                        "The paper's Fig. 2b and 2c: the residual directional bias H_prior and the target-location "
                        "responsiveness H_target per initial pose and policy, over a window of T = 120.")
    body += html.details("H_prior per cell with intervals", tables.score_table(c.cells, "h_prior", "H_prior"))
    body += html.details("H_target per cell with intervals", tables.score_table(c.cells, "h_target", "H_target"))
    data = {"window_steps": c.result.params.window, "t0": c.result.params.t0,
            "window_s": c.result.params.window / c.control_hz if c.control_hz else None, "control_hz": c.control_hz,
            "poses": poses, "policies": policies, "h_prior": h_prior.tolist(), "h_target": h_target.tolist()}
    return html.Section("hand_prior", title, body, data)


def _pose_groups(c: Context) -> html.Section:
    title = "All poses, diversified poses, diagnostic poses"
    groups = [g for g in c.result.groups if g.condition == "none"]
    if not groups:
        return _unavailable("pose_groups", title, "No full-observation episode.")
    body = html.paragraph("The paper's split: every pose; the eight diversified training poses pose01–pose08; the "
                          "diagnostic reference poses (the rest). μ, H_prior and H_target of a group are means over "
                          "its poses; its rates pool the episode indices every pose of the group has (a probe's "
                          "further episodes at one pose count in its cell, not in the group).")
    body += tables.groups_table(c.cells)
    data = {"groups": [{"policy": g.policy, "group": g.group, "poses": list(g.poses), "n_episodes": g.stats.n_episodes,
                        "success": rate_json(g.stats.success), "h_prior": g.stats.h_prior,
                        "h_prior_ci95": list(g.stats.h_prior_ci95), "h_target": g.stats.h_target,
                        "h_target_ci95": list(g.stats.h_target_ci95)} for g in groups]}
    return html.Section("pose_groups", title, body, data)


BEHAVIOUR = (("right-hand attempts on left-target episodes", "right_hand_left_target"),
             ("left-hand attempts on right-target episodes", "left_hand_right_target"),
             ("wrong-hand crossing", "wrong_hand"), ("bimanual indecision", "bimanual_indecision"))


def _behaviour(c: Context) -> html.Section:
    title = "Hand attempts, wrong-hand crossing, bimanual indecision"
    poses, policies = c.cells.poses(), c.cells.policies()
    if not poses:
        return _unavailable("behaviour", title, "No full-observation episode.")
    panels = [(label, [[getattr(c.cells.get(p, s), field) if c.cells.get(p, s) else None for p in policies]
                       for s in poses]) for label, field in BEHAVIOUR]
    body = html.figure(figures.rate_heatmaps(poses, policies, panels), "behaviour rate heatmaps",
                       "Cells: k/n. Hand attempts count the episodes at that apple side in which a hand attempted.")
    body += html.details("Per pose and policy, with Wilson intervals", tables.behaviour_table(c.cells), open_=True)
    data = {"cells": [{"pose": s, "policy": p, **{field: rate_json(getattr(c.cells.get(p, s), field))
                                                   for _, field in BEHAVIOUR}}
                      for s in poses for p in policies if c.cells.get(p, s)]}
    return html.Section("behaviour", title, body, data)


def _interventions(c: Context) -> html.Section:
    title = "Joint-level interventions"
    rows = c.interventions
    if not rows:
        return _unavailable("interventions", title, "No pose intervention in the runs (evaluate one with "
                            "`handprior eval --interventions swaps.json`).")
    body = html.paragraph(
        "Values are the hand-attempt rate that shows the base pose's residual bias: the right-hand rate on "
        "left-target episodes, or, where the base pose's H_prior is negative (left-handed), the left-hand rate on "
        "right-target episodes; the Measure column says which. p: exact McNemar test against the base pose's own "
        "episodes, matched on policy, base pose, apple location and episode index.")
    for policy in sorted({r.policy for r in rows}):
        bases = [r for r in rows if r.policy == policy and r.condition == "none"]
        body += html.bullet_list([html.escape(
            f"{r.base}: H_prior = {tables.signed_interval(*_h_prior(c, policy, r.base))} → "
            f"{tables.MEASURE_LABELS[r.measure]}") for r in bases], "note")
        body += tables.intervention_table([r for r in rows if r.policy == policy], policy)
    return html.Section("interventions", title, body, {"rows": [intervention_json(r) for r in rows]})


def _h_prior(c: Context, policy: str, pose: str) -> tuple[float, tuple[float, float]]:
    stats = c.cells.get(policy, pose)
    return (stats.h_prior, stats.h_prior_ci95) if stats else (math.nan, (math.nan, math.nan))


def _transfer(c: Context) -> html.Section:
    title = "Cross-policy transfer of interventions (Table IV)"
    rows = analyses.transfer_rows(c.interventions)
    if not rows:
        return _unavailable("transfer", title, "No pose intervention in the runs.")
    n_policies = {cond: len({r.after.policy for r in rows if r.after.condition == cond}) for cond in
                  {r.after.condition for r in rows}}
    body = html.paragraph("The same intervention for every policy that ran it: the base pose's rate (original) and "
                          "the rate after the swap, with the paired test.")
    single = sorted(cond for cond, n in n_policies.items() if n == 1)
    if single:
        body += html.paragraph("Run by one policy only (no transfer to test): " + ", ".join(single) + ".", "note")
    data = {"rows": [{"intervention": r.after.condition, "policy": r.after.policy, "base": r.after.base,
                      "source": r.after.source, "measure": r.after.measure, "original": rate_json(r.original.rate),
                      "after": rate_json(r.after.rate), "test": test_json(r.after.test)} for r in rows]}
    return html.Section("transfer", title, body + tables.transfer_table(rows), data)


def _wrist_masks(c: Context) -> html.Section:
    title = "Wrist-camera masks (Fig. 6)"
    rows, curves = c.masks, c.curves
    if not rows and not curves:
        return _unavailable("wrist_masks", title, "No wrist-mask condition and no representation rows in the runs "
                            "(evaluate with `--mask none,left,right,both`; representations need a policy exposing "
                            "representations() and a wrist camera).")
    body = ""
    if rows:
        units = sorted({(r.policy, r.pose) for r in rows})
        series = [(condition, [next((r.stats.success for r in rows if (r.policy, r.pose, r.condition) ==
                                     (*unit, condition)), Rate(0, 0)) for unit in units])
                  for condition in analyses.MASK_CONDITIONS]
        body += html.figure(figures.interval_bars([f"{p} @ {s}" for p, s in units], series,
                                                  "Closed-loop success per wrist-mask condition"),
                            "success per mask", "Error bars: Wilson 95 % intervals; bar labels k/n. The paper's Fig. 6 "
                            "shows, for A2 at teleop_default, the cosine distance of the visual, token and action "
                            "representations from the full-observation baseline under both-, left- and right-wrist "
                            "masks, per apple side, over 0–20 s (the curves below).")
        body += tables.mask_table(rows)
    else:
        body += html.missing("No closed-loop wrist-mask condition in the runs.")
    if curves:
        body += html.paragraph("Open loop, at every query of each baseline episode, the policy also ran on the same "
                               "observation with wrist images zero-filled; curves are the mean cosine distance to the "
                               "full-observation representation over episodes.")
        for policy, pose in sorted({(k.policy, k.pose) for k in curves}):
            unit = [k for k in curves if (k.policy, k.pose) == (policy, pose)]
            body += html.figure(figures.distance_figure(unit, c.control_hz, f"{policy} at {pose}: cosine distance "
                                                        "from the full-observation representation"),
                                f"cosine distance curves {policy} {pose}")
        names = tuple(n for n in REPRESENTATION_NAMES if any(k.name == n for k in curves))
        body += tables.distance_table(curves, names)
    else:
        body += html.missing("No representation rows (reps table) in the runs: the policy exposes no "
                             "representations() or no wrist camera was rendered.")
    data = {
        "conditions": [{"policy": r.policy, "pose": r.pose, "condition": r.condition,
                        "success": rate_json(r.stats.success), "success_test": test_json(r.test),
                        "measure": r.measure, "hand_rate": rate_json(analyses.measured_rate(r.stats, r.measure)),
                        "hand_test": test_json(r.hand_test)} for r in rows],
        "curves": [{"policy": k.policy, "pose": k.pose, "mask": k.mask, "apple_location": k.location, "name": k.name,
                    "t_steps": k.t.tolist(), "t_s": (k.t / c.control_hz).tolist() if c.control_hz else None,
                    "mean_distance": k.mean.tolist(), "n": k.n.tolist()} for k in curves],
    }
    return html.Section("wrist_masks", title, body, data)


def _pca(c: Context) -> html.Section:
    title = "PCA pose map (Fig. 3)"
    png, doc = read_pca_map(c.study)
    if png is None and doc is None:
        return _unavailable("pca", title, "The study names no PCA map (study.json: pca_png, pca_json; "
                            "`handprior poses pca` writes both).")
    caption = (f"{c.study.pca_png}. The paper's Fig. 3 projects the evaluation poses (blue diamonds: the 8 diversified "
               "training poses; circles: the others) and the task-level initial-state means of the pick-type and "
               "non-pick real datasets (yellow, grey) on the first two PCs.")
    body = html.figure(png, "PCA pose map", caption, max_width=PCA_WIDTH) if png else html.missing(
        "No pca_png given.")
    if doc:
        body += tables.points_table(doc["points"], c.matrix.pose_average)
    return html.Section("pca", title, body, {"png": str(c.study.pca_png) if png else None, "map": doc})


def _diversification(c: Context) -> html.Section:
    title = "Pose diversification: success before and after (Fig. 4)"
    comparisons = c.diversification
    if not comparisons:
        return _unavailable("diversification", title, "The study names no diversification (study.json: "
                            "diversification.before / after / poses).")
    groups = [pc.pose for pc in comparisons[0].per_pose] + ["mean"]
    series = [(f"{label}: {policy}", [getattr(pc, label) for pc in k.per_pose] + [getattr(k, f"{label}_mean")])
              for k in comparisons for label, policy in (("before", k.before), ("after", k.after))]
    body = html.figure(figures.interval_bars(groups, series, "Success before vs after pose diversification"),
                       "diversification bars", "Error bars: Wilson 95 % intervals; 'mean' pools the poses' episodes. "
                       "The paper's Fig. 4 shows A1 and A2 trained on the two-pose pre-diversification data and on the "
                       "eight-pose diversified data, per evaluation pose.")
    body += tables.comparison_table(comparisons)
    return html.Section("diversification", title, body, {"comparisons": [comparison_json(k) for k in comparisons]})


def _augmentation(c: Context) -> html.Section:
    title = "Targeted pose augmentation: success before and after (Fig. 5c)"
    if c.augmentation is None:
        return _unavailable("augmentation", title, "The study names no augmentation (study.json: augmentation.pose "
                            "/ before / after).")
    at_pose, everywhere = c.augmentation
    groups = [f"at {c.study.augmentation.pose}", f"all {len(everywhere.per_pose)} shared poses"]
    series = [(f"before: {at_pose.before}", [at_pose.before_mean, everywhere.before_mean]),
              (f"after: {at_pose.after}", [at_pose.after_mean, everywhere.after_mean])]
    body = html.figure(figures.interval_bars(groups, series, "Success before vs after targeted augmentation"),
                       "augmentation bars", "Error bars: Wilson 95 % intervals. The paper's Fig. 5c shows the "
                       "success at right_real of A1 trained on the eight-pose dataset and on the augmented ten-pose one.")
    body += tables.comparison_table([at_pose, everywhere])
    return html.Section("augmentation", title, body,
                        {"at_pose": comparison_json(at_pose), "all_poses": comparison_json(everywhere)})


def _stages(c: Context) -> html.Section:
    title = "Failure stages"
    counts = analyses.stage_counts(c.runs)
    statuses = analyses.status_counts(c.runs)
    if not counts and not statuses:
        return _unavailable("stages", title, "No RUN_DIR among the sources (datasets carry no stage labels).")
    seen = {stage for counter in counts.values() for stage in counter}
    stages = [s for s in STAGES if s in seen] + sorted(seen - set(STAGES))
    body = ""
    if counts:
        body += html.figure(figures.stage_bars(counts, stages), "failure stages",
                            "Stage: the furthest an episode got (reach → transport → release → lift → done).")
        body += tables.counts_table(counts, stages, "Episodes per furthest stage (full observation, ok episodes)")
    seen_status = {s for counter in statuses.values() for s in counter}
    body += tables.counts_table(statuses, [s for s in STATUSES if s in seen_status] + sorted(
        seen_status - set(STATUSES)), "Episodes per status, every condition (only ok episodes are scored)")
    errors = _frequent_errors(c.runs)
    if errors:
        body += html.table(["policy", "status", "episodes", "error (first of its kind)"],
                           [[p, s, str(n), e] for (p, s, e), n in errors],
                           "The most frequent reasons episodes were not ok", keys=2)
    data = {"stages": {p: dict(k) for p, k in counts.items()}, "statuses": {p: dict(k) for p, k in statuses.items()},
            "errors": [{"policy": p, "status": s, "error": e, "episodes": n} for (p, s, e), n in errors]}
    return html.Section("stages", title, body, data)


def _frequent_errors(runs: list[RunRecords], limit: int = 10) -> list[tuple[tuple[str, str, str], int]]:
    """The ``limit`` most frequent (policy, status, error) of the episodes that are not ok, errors cut to 300
    characters (a reason names its server or episode, so near-identical reasons still differ)."""
    counter = Counter((e["policy"], e["status"], (e.get("error") or "")[:300])
                      for run in runs for e in run.episodes if e["status"] != "ok")
    return counter.most_common(limit)


def _manifests(c: Context) -> html.Section:
    title = "Manifests and provenance"
    body = html.paragraph("Everything needed to reproduce these runs: the policies and their provenance, the "
                          "pose-set hash, the rollout settings, the package version and git commit.", "note")
    for run in c.runs:
        body += html.heading(str(run.path))
        if not run.is_run:
            body += html.missing("A LeRobot dataset: no manifest.")
            continue
        m = run.manifest
        facts = [(key, _text(m.get(key))) for key in ("schema", "created", "package_version", "git_commit", "seed",
                                                      "pose_set_hash", "episodes", "locations", "masks")]
        facts.append(("settings", _text(m.get("settings"))))
        facts.append(("poses", ", ".join(m.get("poses", {}))))
        facts.append(("interventions", "; ".join(f"{name} (base {iv.get('base')})"
                                                 for name, iv in m.get("interventions", {}).items()) or "none"))
        body += tables.key_value_table(facts)
        body += html.table(["policy", "spec", "provenance"],
                           [[name, info.get("spec", ""), _text({k: v for k, v in info.items() if k != "spec"})]
                            for name, info in m.get("policies", {}).items()], "Policies", keys=3)
        body += html.details("manifest.json", html.preformatted(json.dumps(m, indent=1)))
    seeds = {json.dumps(run.manifest.get("seed")) for run in c.runs if run.is_run}
    if len(seeds) > 1:
        body += html.missing("The runs used different seeds: pairs across them match episode indices, not seeds.")
    data = {"runs": [{"path": str(run.path), "manifest": run.manifest} for run in c.runs], "report_version": __version__}
    return html.Section("manifests", title, body, data)


def _text(value) -> str:
    return "—" if value is None else value if isinstance(value, str) else json.dumps(value)


def _unavailable(section_id: str, title: str, reason: str) -> html.Section:
    return html.Section(section_id, title, html.missing(reason), {"note": reason}, available=False)


SECTIONS = (_overview, findings_section, reading_section, table1_section, table2_section, fig1_section, _success,
            _hand_prior, window_curve_section, _pose_groups, _behaviour, _interventions, table3_section, fig7_section,
            _transfer, _wrist_masks, _pca, _diversification, fig5a_section, fig5b_section, _augmentation, composition_section,
            _stages, drilldown.section, _manifests, pose_sensitivity)
"""In page order (the findings use the analyses the later sections show; :class:`Context` computes each once)."""

# --- JSON ------------------------------------------------------------------------------------------------------


def rate_json(rate: Rate) -> dict:
    """k, n, k/n and the Wilson 95 % interval (rate and interval ``None`` when n = 0)."""
    if not int(rate.n):
        return {"k": int(rate.k), "n": 0, "rate": None, "ci95": None}
    lo, hi = rate.ci95
    return {"k": int(rate.k), "n": int(rate.n), "rate": float(rate.value), "ci95": [float(lo), float(hi)]}


def test_json(test: McNemarResult | None) -> dict | None:
    if test is None:
        return None
    return {"n_pairs": test.n_pairs, "baseline_only": test.baseline_only, "treatment_only": test.treatment_only,
            "p_value": test.p_value}


def intervention_json(r: InterventionRow) -> dict:
    return {"policy": r.policy, "base": r.base, "intervention": r.condition, "source": r.source, "measure": r.measure,
            "control": r.control, **rate_json(r.rate), "test": test_json(r.test)}


def comparison_json(k: Comparison) -> dict:
    return {
        "before": k.before, "after": k.after,
        "poses": [{"pose": pc.pose, "before": rate_json(pc.before), "after": rate_json(pc.after),
                   "test": test_json(pc.test)} for pc in k.per_pose],
        "before_mean": rate_json(k.before_mean), "after_mean": rate_json(k.after_mean), "test": test_json(k.test),
        "paired_difference": None if k.difference is None else {
            "mean": k.difference.mean, "ci95": list(k.difference.ci95), "n_pairs": k.difference.n_pairs},
    }


def json_ready(value):
    """``value`` with NaN/inf as ``None`` and numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def check_report_path(out: Path) -> None:
    """Refuse an ``--out`` the report cannot be written to without losing something (``ValueError``)."""
    out = Path(out)
    if out.suffix == ".json":
        raise ValueError(f"--out {out}: the HTML report must not end in .json (report.json is written beside it)")
    for path in (out, out.with_suffix(".json")):
        if path.is_dir():
            raise ValueError(f"--out {out}: {path} is a directory; give the HTML file's path, e.g. {path / 'report.html'}")
