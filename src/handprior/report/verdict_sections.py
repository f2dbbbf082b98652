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
from handprior.report.calibration import DESIGN_VERSION, PLANTED
from handprior.report.verdicts import (
    ABSENT,
    ALPHA,
    CONTRADICTED,
    FINDINGS,
    INCONCLUSIVE,
    MEASURED,
    NOT_TESTABLE,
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
    NOT_TESTABLE: "the design could not have shown the effect: the bias a hand-rate finding is to change is not "
                  "there at its base pose (the bias hand's lower 95 % bound below 25 %); the finding gives the base "
                  "rate and why, its test is not in the family, and it is never read as absence",
    MEASURED: "descriptive only, no test",
}


def findings_section(c) -> html.Section:
    """Every finding with its verdict; ``c`` is the report's Context."""
    items = c.findings
    body = html.paragraph("Every statement below is a pre-specified test computed from the runs (see “How to read "
                          "the verdicts”): " + "; ".join(f"{v}: {RULES[v]}" for v in RULES) + ".", "note")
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
    body = html.table(["verdict", "rule"], [[v, RULES[v]] for v in RULES], "The six verdicts", keys=1)
    rows = [[spec.id, spec.claim or "—", spec.test, spec.family, margin_text(spec)] for spec in FINDINGS.values()]
    body += html.table(["id", "the paper's claim", "test", "family (Holm)", "equivalence margin"], rows,
                       "Pre-specified findings", keys=1)
    body += html.paragraph(
        f"MDE: the smallest effect the test detects with {POWER:.0%} power at the finding's n and at the first Holm "
        f"step's level {ALPHA:g}/m (m: tests in the family). Paired tests pair episode k of two cells (same seed and "
        "placement). A pose chosen from the data is tested on fresh (confirmation) episodes only; the episodes that "
        "chose it are shown apart (selection_episodes). `handprior plan` gives the n for a target effect. Every "
        "signed test's p and 95 % interval come from one statistic and agree: p < 0.05 exactly when the interval "
        "excludes 0 (H_prior: the permutation test of the mean inverted at its own critical value; paired rates: "
        "the exact McNemar test and its exact interval). Every margin is at most half the paper's effect, and a "
        "claim states its effect as a fraction of the paper's. Families are fixed by the design: the scripted "
        "expert, controls and the composition runs never enter the A-group's families. A hand-rate finding "
        "(swaps, same-side mask) is tested only where the bias it is to change is there: the bias hand's lower "
        "95 % bound at the base pose at least 25 % on the selection episodes (else not_testable).", "note")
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


def margin_text(spec) -> str:
    """The equivalence margin, and its share of the paper's effect."""
    if spec.margin is None:
        return "—"
    size = f"±{100 * spec.margin:.1f} points" if spec.unit == "rate" else f"±{spec.margin:.2f}"
    return size + (f" ({spec.margin / spec.paper_effect:.0%} of the paper's effect)" if spec.paper_effect else "")


def read_calibration() -> dict | None:
    try:
        return json.loads(CALIBRATION_FILE.read_text())
    except (OSError, ValueError):
        return None


def calibration_table(calibration: dict) -> str:
    """Per id: the null claim rate in each null world (in parentheses where the world does contain that id's
    effect, e.g. checkpoint differences), the share of studies where it was not testable in the floor world, and
    the planted power."""
    worlds = [w for w in calibration.get("worlds", {}) if w != PLANTED]
    rows = []
    for finding_id in TESTED:
        planted = calibration.get("planted", {}).get(finding_id)
        cells = []
        for world in worlds:
            entry = calibration["worlds"][world]
            rate = entry["claim"].get(finding_id)
            cells.append(f"({_pct(rate)})" if finding_id in entry["effects"] and rate is not None else _pct(rate))
        if planted is None and all(c == "—" for c in cells):
            continue
        floor = calibration["worlds"].get("floor", {}).get("not_testable", {}).get(finding_id)
        rows.append([finding_id, *cells, _pct(floor), _pct(planted)])
    checkpoints = calibration.get("sizes", {}).get("checkpoints")
    design = ("" if checkpoints is None else f" of the demo's design with {checkpoints} checkpoint"
              f"{'s' if checkpoints != 1 else ''} per recipe (the recipe findings' unit when there are two or more; "
              "planted checkpoints differ with an SD of 5 points)")
    caption = (f"Calibration, measured: {calibration['null_studies']} studies per null world and "
               f"{calibration['planted_studies']} planted studies{design}, sizes per checkpoint "
               f"{json.dumps(calibration['sizes'])} "
               f"({calibration.get('created', '')}). Null: the share of studies in which some instance of the id "
               "claims an effect (≤ 5 % is the design; in parentheses: the world contains that effect, e.g. two "
               "checkpoints that differ by their training draw); floor: the share not testable where the wrong "
               "hand is at the floor; planted: the share of planted instances supported. Worlds: "
               + "; ".join(f"{w}: {calibration['worlds'][w].get('description', '')}" for w in worlds) + ".")
    version = calibration.get("design_version", 1)
    if version != DESIGN_VERSION:
        caption = (f"Not this code's rates: measured on an earlier design and tests (version {version}; this code's "
                   f"is {DESIGN_VERSION}, handprior.report.calibration.DESIGN_VERSION); benchmarks/"
                   "verdict_calibration.py --write measures them again. " + caption)
    if calibration.get("composition"):
        design = calibration["composition"]
        caption += (f" Composition findings: {design['null_studies']} + {design['planted_studies']} studies of their "
                    f"own design, {design.get('design', '')} ({design.get('created', '')}).")
    level = calibration.get("recipe_level_check")
    if level:
        caption += (f" The recipe test alone (Student t on {level['checkpoints_per_recipe']} + "
                    f"{level['checkpoints_per_recipe']} checkpoint means of {level['episodes_per_checkpoint']} "
                    f"episodes, the augmentation's sizes, success ½) claims in {_pct(level['claimed'])} of "
                    f"{level['runs']:,} runs: a recipe cell's distance from that is the table's Monte-Carlo error.")
    table = html.table(["id", *(f"null: {w}" for w in worlds), "floor: not testable", "planted: supported"], rows,
                       caption, keys=1)
    return table


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.1f}%"
