"""Two studies side by side (``handprior report A B --compare``): a policy before and after a remedy, or two
training recipes.

Cells are (policy, pose, condition); a policy of A is paired with the policy of B of the same name, or, when the
two stores share no name and each holds one policy, with that one. Within a cell, episode k at an apple location
of A is paired with episode k at the same location of B (both ok and with a success label), as the report pairs
before/after everywhere. Per cell: the paired success difference B − A (exact McNemar p, Agresti–Min 95 %
interval, :func:`handprior.metrics.significance.paired_proportions`), Holm-adjusted over every compared cell (one
family: "which cells changed"), and the H_prior difference with a bootstrap 95 % interval (the pairs' H
differences resampled within apple location; shown, not tested). Then both studies' findings with what changed.

Numerics: each manifest carries a ``numerics`` record (:mod:`handprior.numerics`: precision, CPU, BLAS); when both
do and they differ, the page warns that the two runs' numbers may differ for that reason too. Without a record on
both sides nothing is shown.
"""

from __future__ import annotations

import datetime
import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from handprior.errors import InputError
from handprior import __version__, fileio
from handprior.numerics import numerics_differences, parse_numerics
from handprior.metrics.bootstrap import DEFAULT_N_BOOT, DEFAULT_SEED, percentile_interval, resample_stratum_means
from handprior.metrics.cells import EpisodeLabels, MetricParams, compute_metrics
from handprior.metrics.paired import match_pairs
from handprior.metrics.significance import holm, paired_proportions
from handprior.report import html
from handprior.report.context import json_ready
from handprior.report.finding_index import effect_text, interval_text
from handprior.report.evidence import study_sigma_pool
from handprior.report.findings import Finding, study_findings
from handprior.report.study import Study
from handprior.sources import reference_policies, load_sources
from handprior.report.verdicts import ALPHA

SCHEMA = "handprior.comparison/1"


@dataclass(frozen=True)
class Side:
    """One study of the comparison: its path, manifest, per-episode labels and H (aligned), and its findings."""

    path: Path
    manifest: dict
    labels: EpisodeLabels
    h: np.ndarray
    findings: list[Finding]


@dataclass(frozen=True)
class CellChange:
    policy: str
    """A's policy name (``A_NAME → B_NAME`` when the pair's names differ)."""
    pose: str
    condition: str
    n_pairs: int
    success_a: float
    success_b: float
    difference: float
    ci95: tuple[float, float]
    p_value: float
    p_adjusted: float
    h_prior_difference: float
    h_prior_ci95: tuple[float, float]

    @property
    def significant(self) -> bool:
        return bool(np.isfinite(self.p_adjusted) and self.p_adjusted < ALPHA)


def policy_pairs(a: EpisodeLabels, b: EpisodeLabels) -> list[tuple[str, str]]:
    """(A policy, B policy) pairs: the shared names, or the only policy of each (``ValueError`` otherwise)."""
    names_a, names_b = list(dict.fromkeys(a.policy)), list(dict.fromkeys(b.policy))
    shared = [p for p in names_a if p in set(names_b)]
    if shared:
        return [(p, p) for p in shared]
    if len(names_a) == 1 and len(names_b) == 1:
        return [(names_a[0], names_b[0])]
    raise InputError(f"the two studies share no policy name (A: {', '.join(names_a)}; B: {', '.join(names_b)}) "
                     "and do not hold one policy each: nothing to pair")


def cell_changes(a: Side, b: Side, n_boot: int = DEFAULT_N_BOOT, seed: int = DEFAULT_SEED) -> list[CellChange]:
    """Every (policy pair, pose, condition) both studies ran, with its paired differences (module docstring)."""
    rows = []
    for pa, pb in policy_pairs(a.labels, b.labels):
        units_a = {(s, c) for p, s, c in zip(a.labels.policy, a.labels.pose, a.labels.condition) if p == pa}
        units_b = {(s, c) for p, s, c in zip(b.labels.policy, b.labels.pose, b.labels.condition) if p == pb}
        for pose, condition in sorted(units_a & units_b):
            rows.append(_cell(a, b, pa, pb, pose, condition, n_boot, seed))
    adjusted = holm([r["test"].p_value for r in rows])
    return [CellChange(r["policy"], r["pose"], r["condition"], r["test"].n, r["success_a"], r["success_b"],
                       r["test"].estimate, r["test"].ci95, r["test"].p_value, float(p), *r["h"])
            for r, p in zip(rows, adjusted)]


def _cell(a: Side, b: Side, pa: str, pb: str, pose: str, condition: str, n_boot: int, seed: int) -> dict:
    def select(side: Side, policy: str) -> np.ndarray:
        lab = side.labels
        return np.flatnonzero((lab.policy == policy) & (lab.pose == pose) & (lab.condition == condition) & lab.ok
                              & np.isfinite(lab.success))

    ia, ib = select(a, pa), select(b, pb)
    ka, kb = match_pairs([a.labels.apple_location[ia], a.labels.episode_index[ia]],
                         [b.labels.apple_location[ib], b.labels.episode_index[ib]])
    ia, ib = ia[ka], ib[kb]
    test = paired_proportions(a.labels.success[ia] > 0.5, b.labels.success[ib] > 0.5)
    return {"policy": pa if pa == pb else f"{pa} → {pb}", "pose": pose, "condition": condition, "test": test,
            "success_a": float(np.mean(a.labels.success[ia])) if len(ia) else float("nan"),
            "success_b": float(np.mean(b.labels.success[ib])) if len(ib) else float("nan"),
            "h": _h_prior_difference(a.h[ia], b.h[ib], a.labels.apple_location[ia], n_boot, seed)}


def _h_prior_difference(h_a: np.ndarray, h_b: np.ndarray, location: np.ndarray, n_boot: int,
                        seed: int) -> tuple[float, tuple[float, float]]:
    """ΔH_prior = ½ (d̄_left + d̄_right) over the pairs' H differences, bootstrap within apple location."""
    d = h_b - h_a
    keep = np.isfinite(d) & np.isin(location, ("left", "right"))
    stratum = (location[keep] == "right").astype(np.int64)
    if len(set(stratum.tolist())) < 2:
        return float("nan"), (float("nan"), float("nan"))
    mean = 0.5 * (d[keep][stratum == 0].mean() + d[keep][stratum == 1].mean())
    replicates = resample_stratum_means(d[keep], stratum, 2, n_boot, np.random.default_rng(seed)).mean(axis=1)
    lo, hi = percentile_interval(replicates)
    return float(mean), (float(lo), float(hi))


def finding_changes(a: Side, b: Side) -> list[dict]:
    """The findings of both, matched on (id, subject) with B's policy names read as their A partners."""
    rename = {pb: pa for pa, pb in policy_pairs(a.labels, b.labels) if pa != pb}

    def key(f: Finding, names: dict) -> tuple[str, str]:
        subject = f.subject
        for old, new in names.items():
            subject = " ".join(new if token == old else token for token in subject.split(" "))
        return f.id, subject

    before = {key(f, {}): f for f in a.findings}
    after = {key(f, rename): f for f in b.findings}
    out = []
    for k in list(dict.fromkeys([*before, *after])):
        fa, fb = before.get(k), after.get(k)
        out.append({"id": k[0], "subject": k[1], "a": None if fa is None else fa.json(),
                    "b": None if fb is None else fb.json(),
                    "changed": (fa is None) != (fb is None) or (fa is not None and fa.verdict != fb.verdict)})
    return out


def load_side(path: Path, params_for: Callable[[float | None], MetricParams], study: Study) -> Side:
    """One study as the report reads it: the same sources, metrics and findings ``handprior report PATH`` has
    (``params_for``: the metric parameters at the sources' control rate, as the report's window gives them)."""
    sources = load_sources([Path(path)])
    outside = reference_policies(run.manifest for run in sources.runs)
    params = replace(params_for(sources.control_hz), sigma_pool=study_sigma_pool(study, outside))
    result = compute_metrics(sources.labels, sources.steps, params)
    manifest = sources.runs[0].manifest if sources.runs else {}
    return Side(Path(path), manifest, result.labels, result.scores.h,
                study_findings(result.labels, result.scores.h, study, outside=outside))


def build_comparison(a: Side, b: Side, out: Path) -> tuple[Path, Path]:
    """Write the comparison page ``out`` and its JSON beside it; returns both paths."""
    cells, findings = cell_changes(a, b), finding_changes(a, b)
    numerics = numerics_warnings(a.manifest, b.manifest)
    sections = [_cells_section(a, b, cells), _findings_section(findings)]
    if numerics:
        sections.insert(0, html.Section("numerics", "Numerics differ", html.missing(
            "The two runs' numerics differ, so their numbers may differ for that reason too: " + "; ".join(numerics)
            + "."), {"differences": numerics}))
    document = {"schema": SCHEMA, "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                "package_version": __version__, "a": str(a.path), "b": str(b.path),
                "sections": {s.id: {"title": s.title, **s.data} for s in sections}}
    out = Path(out)
    fileio.write_text(out, html.page(f"{a.path.name} → {b.path.name}", [f"A: {a.path}", f"B: {b.path}",
                                                                       f"handprior {__version__}"], sections))
    json_path = out.with_suffix(".json")
    fileio.write_text(json_path, json.dumps(json_ready(document), indent=1, allow_nan=False) + "\n")
    return out, json_path


def numerics_warnings(a: dict, b: dict) -> list[str]:
    """How manifests ``a`` and ``b``'s numerics records differ; empty unless both have a readable one."""
    left, right = parse_numerics(a.get("numerics")), parse_numerics(b.get("numerics"))
    if left is None or right is None:
        return []
    return numerics_differences(left, right)


def _cells_section(a: Side, b: Side, cells: list[CellChange]) -> html.Section:
    changed = [c for c in cells if c.significant]
    body = html.paragraph(
        f"B − A per cell, episode k at each apple location paired. Success: exact McNemar, Agresti–Min 95 % "
        f"interval, Holm over the {len(cells)} cells (adjusted p < {ALPHA:g} marked); H_prior: bootstrap 95 % "
        "interval of the pairs' differences within apple location (shown, not tested).", "note")
    body += html.paragraph(("Changed significantly: " + ", ".join(f"{c.policy} at {c.pose}" + (
        "" if c.condition == "none" else f" ({c.condition})") for c in changed) + ".") if changed else
        "No cell changed significantly.")
    rows = []
    for c in cells:
        mark = "significant" if c.significant else ""
        rows.append([c.policy, c.pose, c.condition, str(c.n_pairs), _pct(c.success_a), _pct(c.success_b),
                     html.Cell(f"{effect_text(c.difference, 'rate')} {interval_text(c.ci95, 'rate')}", css=mark),
                     f"{c.p_value:.3g}", html.Cell(f"{c.p_adjusted:.3g}", css=mark),
                     f"{effect_text(c.h_prior_difference, 'H')} {interval_text(c.h_prior_ci95, 'H')}".strip()])
    body += html.table(["policy", "pose", "condition", "pairs", "success A", "success B", "Δ success [95 %]", "p",
                        "Holm p", "ΔH_prior [95 %]"], rows, f"A: {a.path} · B: {b.path}", keys=3)
    data = {"cells": [{"policy": c.policy, "pose": c.pose, "condition": c.condition, "n_pairs": c.n_pairs,
                       "success_a": c.success_a, "success_b": c.success_b, "difference": c.difference,
                       "ci95": list(c.ci95), "p_value": c.p_value, "p_adjusted": c.p_adjusted,
                       "significant": c.significant, "h_prior_difference": c.h_prior_difference,
                       "h_prior_ci95": list(c.h_prior_ci95)} for c in cells]}
    return html.Section("cells", "Cell by cell: B − A", body, data)


def _findings_section(changes: list[dict]) -> html.Section:
    def verdict(f: dict | None) -> str:
        return "—" if f is None else f["verdict"]

    def effect(f: dict | None) -> str:
        return "—" if f is None else f"{effect_text(f['effect'], f['unit'])} {interval_text(f['ci95'], f['unit'])}"

    rows = [[ch["id"], ch["subject"] or "—", verdict(ch["a"]), verdict(ch["b"]), effect(ch["a"]).strip(),
             effect(ch["b"]).strip(), html.Cell("changed" if ch["changed"] else "", css="significant"
                                                if ch["changed"] else "")] for ch in changes]
    body = html.table(["finding", "subject", "verdict A", "verdict B", "effect A [95 %]", "effect B [95 %]", ""],
                      rows, "The findings of both studies (B's policy names read as their A partners)", keys=2)
    return html.Section("findings", "Findings of A and B", body, {"findings": changes})


def _pct(x: float) -> str:
    return "—" if not np.isfinite(x) else f"{100 * x:.0f} %"
