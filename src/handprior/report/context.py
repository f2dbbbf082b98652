"""The bottom of the report: :class:`Context` (its inputs and the analyses several sections share, each computed
once) and the JSON forms of the analyses' records. Every section module imports this one; it imports no section.
"""

from __future__ import annotations

import math
from functools import cached_property
from pathlib import Path

import numpy as np

from handprior.metrics.cells import MetricsResult
from handprior.metrics.handprior_score import RaggedSteps
from handprior.metrics.paired import McNemarResult
from handprior.report import analyses, html
from handprior.report.analyses import Cells, Comparison, InterventionRow
from handprior.report.findings import Finding, study_findings
from handprior.report.hand_modes import run_episodes
from handprior.report.recipes import seed_pairs
from handprior.report.runs import read_representations
from handprior.report.study import Study
from handprior.sources import reference_policies, RunRecords


class Context:
    """The report's inputs and the analyses that several sections share (each computed once)."""

    def __init__(self, result: MetricsResult, control_hz: float | None, runs: list[RunRecords], study: Study,
                 steps: RaggedSteps | None = None):
        self.result, self.control_hz, self.runs, self.study = result, control_hz, runs, study
        self.out: Path | None = None
        """Where the page is written (set by :func:`handprior.report.build.build_report`)."""
        self.built: dict[str, html.Section] = {}
        """The sections built so far, by id (the summaries at the top of the page are built last and read them)."""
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
    def findings(self) -> list[Finding]:
        """Every finding of the study (:func:`handprior.report.findings.study_findings`), the scripted-kind policies
        of the manifests kept out of the A-group's families."""
        return study_findings(self.labels, self.result.scores.h, self.study, self.curves,
                              outside=reference_policies(run.manifest for run in self.runs),
                              hand_mode=self.hand_mode)

    @cached_property
    def hand_mode(self) -> np.ndarray | None:
        """Per episode (aligned with :attr:`labels`), its early hand mode; ``None`` when a LeRobot dataset is among
        the sources (its episodes have none, and the runs' rows then do not line up with the labels)."""
        episodes = run_episodes(self.runs)
        if len(episodes.hand_mode) != len(self.labels) or not all(run.is_run for run in self.runs):
            return None
        # The runs list episodes in the sources' order; the labels are in compute_metrics' canonical order.
        return episodes.hand_mode[episodes.canonical_order()]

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
        """Per before/after pair of recipes, each seed's checkpoints (:func:`handprior.report.recipes.seed_pairs`)."""
        d = self.study.diversification
        if d is None:
            return []
        pairs = [pair for b, a in zip(d.before, d.after)
                 for pair in seed_pairs(self.study.checkpoints(b), self.study.checkpoints(a))]
        policies = [p for pair in pairs for p in pair]
        poses = list(d.poses or (s for s in self.cells.poses() if all(self.cells.get(p, s) for p in policies)))
        return [analyses.compare_policies(self.cells, self.labels, b, a, poses) for b, a in pairs]

    @cached_property
    def augmentation(self) -> tuple[Comparison, Comparison] | None:
        """At the augmented pose, and over every pose both policies ran: the first seed's checkpoints of the
        verdict (the seeds section shows every seed)."""
        a = self.study.augmentation
        if a is None:
            return None
        before, after = self.study.verdict_checkpoints(a.before)[0], self.study.checkpoints(a.after)[0]
        return (analyses.compare_policies(self.cells, self.labels, before, after, [a.pose]),
                analyses.compare_policies(self.cells, self.labels, before, after))


def unavailable(section_id: str, title: str, reason: str) -> html.Section:
    return html.Section(section_id, title, html.missing(reason), {"note": reason}, available=False)


# --- JSON -------------------------------------------------------------------------------------------------------


def test_json(test: McNemarResult | None) -> dict | None:
    if test is None:
        return None
    return {"n_pairs": test.n_pairs, "baseline_only": test.baseline_only, "treatment_only": test.treatment_only,
            "p_value": test.p_value}


def intervention_json(r: InterventionRow) -> dict:
    return {"policy": r.policy, "base": r.base, "intervention": r.condition, "source": r.source, "measure": r.measure,
            "control": r.control, **r.rate.as_json(), "test": test_json(r.test)}


def comparison_json(k: Comparison) -> dict:
    return {
        "before": k.before, "after": k.after,
        "poses": [{"pose": pc.pose, "before": pc.before.as_json(), "after": pc.after.as_json(),
                   "test": test_json(pc.test)} for pc in k.per_pose],
        "before_mean": k.before_mean.as_json(), "after_mean": k.after_mean.as_json(), "test": test_json(k.test),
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
