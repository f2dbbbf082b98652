"""The report's findings section and its "How to read the verdicts" section (rules, margins, families and the
measured calibration of the verdicts).

The calibration table is ``calibration.json`` beside this module, written by ``benchmarks/verdict_calibration.py
--write`` (simulated null and planted studies through :func:`handprior.report.findings.study_findings`); the
section says when and at which sizes it was measured.
"""

from __future__ import annotations

import json
from pathlib import Path

from handprior.report import html
from handprior.report.findings import study_findings
from handprior.report.verdicts import (
    ABSENT,
    ALPHA,
    CONTRADICTED,
    FINDINGS,
    INCONCLUSIVE,
    MEASURED,
    POWER,
    SUPPORTED,
    TESTED,
)

CALIBRATION_FILE = Path(__file__).with_name("calibration.json")
RULES = {
    SUPPORTED: f"the paper's effect, in its direction, significant after Holm correction within its family "
               f"(adjusted p < {ALPHA:g}, two-sided)",
    CONTRADICTED: "significant after correction, against the paper's direction",
    ABSENT: "not significant, and an equivalence test (two one-sided tests at 5 %: the 90 % interval inside "
            "±margin) shows the effect is smaller than the stated margin",
    INCONCLUSIVE: "none of these: the sample cannot tell (the finding says what n would)",
    MEASURED: "descriptive only, no test",
}


def findings_section(c) -> html.Section:
    """Every finding with its verdict; ``c`` is the report's Context."""
    items = study_findings(c.labels, c.result.scores.h, c.study, c.curves)
    body = html.paragraph("Every statement below is a pre-specified test computed from the runs (see “How to read "
                          "the verdicts”): " + "; ".join(f"{v}: {RULES[v]}" for v in (SUPPORTED, CONTRADICTED,
                                                                                        ABSENT, INCONCLUSIVE,
                                                                                        MEASURED)) + ".", "note")
    body += finding_list(items)
    return html.Section("findings", "Findings", body, {"findings": [f.json() for f in items]})


def finding_list(items) -> str:
    """Findings as a list: verdict badge, topic, id, text."""
    return html.bullet_list([f'<span class="verdict {f.verdict}">{html.escape(f.verdict)}</span>'
                             f"<b>{html.escape(f.topic)}</b> <code>{f.id}</code>. {html.escape(f.text)}"
                             for f in items], "findings")


def reading_section(c) -> html.Section:
    """The rules, the margins, the families and the calibration table."""
    title = "How to read the verdicts"
    body = html.table(["verdict", "rule"], [[v, RULES[v]] for v in RULES], "The five verdicts", keys=1)
    rows = [[spec.id, spec.claim or "—", spec.test, spec.family,
             "—" if spec.margin is None else (f"±{100 * spec.margin:.0f} points" if spec.unit == "rate"
                                              else f"±{spec.margin:.2f}")] for spec in FINDINGS.values()]
    body += html.table(["id", "the paper's claim", "test", "family (Holm)", "equivalence margin"], rows,
                       "Pre-specified findings", keys=1)
    body += html.paragraph(
        f"MDE: the smallest effect the test detects with {POWER:.0%} power at the finding's n and at the first Holm "
        f"step's level {ALPHA:g}/m (m: tests in the family). Paired tests pair episode k of two cells (same seed and "
        "placement). A pose chosen from the data is tested on fresh (confirmation) episodes only; the episodes that "
        "chose it are shown apart (selection_episodes). `handprior plan` gives the n for a target effect.", "note")
    calibration = read_calibration()
    data = {"rules": RULES, "findings": {k: {"claim": s.claim, "test": s.test, "family": s.family,
                                             "margin": s.margin, "unit": s.unit, "direction": s.direction}
                                         for k, s in FINDINGS.items()},
            "calibration": calibration}
    if calibration is None:
        body += html.missing(f"No calibration table ({CALIBRATION_FILE.name}): run benchmarks/verdict_calibration.py "
                             "--write.")
    else:
        body += calibration_table(calibration)
    return html.Section("verdicts", title, body, data)


def read_calibration() -> dict | None:
    try:
        return json.loads(CALIBRATION_FILE.read_text())
    except (OSError, ValueError):
        return None


def calibration_table(calibration: dict) -> str:
    rates = calibration["rates"]
    rows = []
    for finding_id in TESTED:
        r = rates.get(finding_id)
        if r is None:
            continue
        rows.append([finding_id, _pct(r.get("null_supported")), _pct(r.get("null_contradicted")),
                     _pct(r.get("null_claim")), _pct(r.get("planted_supported"))])
    caption = (f"Calibration, measured: {calibration['null_studies']} null and {calibration['planted_studies']} "
               f"planted simulated studies at sizes {json.dumps(calibration['sizes'])} "
               f"({calibration.get('created', '')}). Null: any instance of the id claims; planted: share of planted "
               "instances supported.")
    if calibration.get("composition"):
        design = calibration["composition"]
        caption += (f" Composition findings: {design['null_studies']} + {design['planted_studies']} studies of their "
                    f"own design, {design.get('design', '')} ({design.get('created', '')}).")
    return html.table(["id", "null: supported", "null: contradicted", "null: any claim", "planted: supported"], rows,
                      caption, keys=1)


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.1f}%"
