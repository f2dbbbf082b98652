"""Report sections: the paper's joint-level interventions as it lists them (Table III, with the single-joint R3
row) and a Fig. 7-style diagram of which joints each intervention in the runs swaps.

Which joints an intervention swaps is read from the runs, never from its name: a run's manifest records each
intervention's base pose and its 28 values, and its base pose's values; the swapped joints are where they
differ. A paper row the runs lack is still shown, with why: when a pose file of ``handprior poses swap`` that
the study names (study.json ``swap_files``) records that these joints were requested but had to be extended
(a swapped pose was infeasible), the row says so and names the swap that ran instead.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from handprior.embodiment import ARM_INDICES, short_name
from handprior.report import html, tables
from handprior.report.analyses import InterventionRow
from handprior.report.figures import png_bytes

TABLE3_TITLE = "The paper's joint-level interventions (Table III)"
FIG7_TITLE = "Which joints each intervention swaps (Fig. 7)"
SWAP_TOLERANCE = 1e-6
"""Radians: an intervention's joint counts as swapped when it differs from its base pose by more than this."""


@dataclass(frozen=True)
class PaperRow:
    """One row of the paper's Table III: ``joints`` of ``source`` copied into ``base``."""

    label: str
    base: str
    source: str
    joints: tuple[str, ...]


def paper_rows() -> list[PaperRow]:
    """The paper's Table III (A2, teleop_default ↔ right_sim) in its order; the single-joint row is forward only."""
    forward, reverse = ("teleop_default", "right_sim"), ("right_sim", "teleop_default")
    return [PaperRow("single joint", *forward, ("R3",)), PaperRow("intervention", *forward, ("R3", "R5")),
            PaperRow("control", *forward, ("R0", "R6")), PaperRow("intervention", *reverse, ("R3", "R5")),
            PaperRow("control", *reverse, ("R0", "R6"))]


@dataclass(frozen=True)
class SwapRecord:
    """An intervention of the runs: its base pose, source pose and the joints it changes (short names)."""

    condition: str
    base: str
    source: str | None
    joints: tuple[str, ...]
    deltas: dict[str, float]
    """Short joint name → intervention value − base value, radians."""


def swap_records(runs, sources: dict[str, str | None]) -> dict[str, SwapRecord]:
    """Condition → its record, over every run's manifest; ``sources``: condition → source pose."""
    out = {}
    for run in runs:
        poses = run.manifest.get("poses", {})
        for name, iv in run.manifest.get("interventions", {}).items():
            base = poses.get(iv.get("base"))
            if base is None or name in out:
                continue
            delta = np.asarray(iv["values"], dtype=float) - np.asarray(base, dtype=float)
            changed = [i for i in range(len(delta)) if abs(delta[i]) > SWAP_TOLERANCE]
            out[name] = SwapRecord(name, iv["base"], sources.get(name), tuple(short_name(i) for i in changed),
                                   {short_name(i): float(delta[i]) for i in changed})
    return out


def extensions(study) -> dict[tuple[str, str, tuple[str, ...]], tuple[str, ...]]:
    """(base, source, requested joints) → the joints ``poses swap`` extended them to, from the study's swap files."""
    out = {}
    for path in study.swap_files:
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        for pose in doc.get("poses", []):
            p = pose.get("provenance", {})
            if p.get("method") == "swap" and p.get("extended"):
                out[(p["base"], p["source"], tuple(sorted(p["requested"])))] = tuple(p["joints"])
    return out


def table3_section(c) -> html.Section:
    rows = c.interventions
    records = swap_records(c.runs, {r.condition: r.source for r in rows})
    extended = extensions(c.study)
    body_rows, data = [], []
    for paper in paper_rows():
        matches = [r for r in rows if r.condition in records and _is(records[r.condition], paper)]
        if not matches:
            reason = _why_missing(paper, extended)
            body_rows.append([f"{paper.base} ← {paper.source}", ",".join(paper.joints), paper.label, "—", "not run",
                              "", "", reason])
            data.append({**_paper_json(paper), "run": False, "reason": reason})
            continue
        for r in matches:
            body_rows.append([f"{paper.base} ← {paper.source}", ",".join(paper.joints), paper.label, r.policy,
                              tables.SHORT_MEASURE[r.measure], tables.rate_cell(_baseline(rows, r).rate),
                              tables.rate_cell(r.rate), tables.p_text(r.test)])
            data.append({**_paper_json(paper), "run": True, "policy": r.policy, "condition": r.condition,
                         "measure": r.measure, "baseline": _rate(_baseline(rows, r).rate), "after": _rate(r.rate),
                         "p_value": None if r.test is None else r.test.p_value})
    body = html.paragraph(
        "The paper's Table III (A2, right-hand attempts on left-target episodes): at teleop_default (7/8), swapping "
        "R3 alone from right_sim gave 3/10, R3,R5 (the two most divergent right-arm joints) 0/4 and the control R0,R6 "
        "9/9; the reverse R3,R5 swap raised right_sim from 0/12 to 7/7, its control stayed at 0/12. Here every paper "
        "row is listed whether or not the runs hold it, and a row not run says why. Base pose and after swap: the "
        "measure at the base pose and after the swap; p: exact McNemar test against the base pose's episodes.")
    body += html.table(["Swap (base ← source)", "Joints", "Row", "Policy", "Measure", "Base pose", "After swap",
                        "McNemar p / reason"], body_rows,
                       "The paper's interventions, in its order", keys=3)
    return html.Section("paper_interventions", TABLE3_TITLE, body, {"rows": data})


def _is(record: SwapRecord, paper: PaperRow) -> bool:
    return (record.base, record.source, set(record.joints)) == (paper.base, paper.source, set(paper.joints))


def _why_missing(paper: PaperRow, extended: dict) -> str:
    into = extended.get((paper.base, paper.source, tuple(sorted(paper.joints))))
    if into:
        return (f"infeasible alone: `poses swap` had to extend {','.join(paper.joints)} to {','.join(into)} (a "
                f"swapped pose failed the feasibility check), so the {','.join(into)} swap ran instead")
    return "not in the runs (no intervention with exactly these joints between these poses)"


def _baseline(rows: list[InterventionRow], r: InterventionRow) -> InterventionRow:
    return next(b for b in rows if (b.policy, b.base, b.condition) == (r.policy, r.base, "none"))


def _rate(rate) -> dict:
    return {"k": int(rate.k), "n": int(rate.n)}


def _paper_json(paper: PaperRow) -> dict:
    return {"label": paper.label, "base": paper.base, "source": paper.source, "joints": list(paper.joints)}


def fig7_section(c) -> html.Section:
    records = list(swap_records(c.runs, {r.condition: r.source for r in c.interventions}).values())
    if not records:
        reason = "No pose intervention in the runs (evaluate one with `handprior eval --interventions swaps.json`)."
        return html.Section("intervention_diagram", FIG7_TITLE, html.missing(reason), {"note": reason}, available=False)
    records.sort(key=lambda r: (r.base, r.source or "", len(r.joints), r.joints))
    caption = ("Rows: the interventions of the runs (base ← source); columns: the 14 arm joints (zero-based, L/R "
               "arm); a filled cell is a swapped joint, labelled with the change it makes to the base pose (rad). "
               "The paper's Fig. 7 draws, for A2, the teleop_default ↔ right_sim swap of R3,R5 and its control R0,R6, "
               "and the four-joint pose08 ↔ teleop_default swap, as arrows labelled with arm and joint index.")
    swap = c.study.swap
    controls = {swap.control, swap.reverse_control} - {None} if swap else set()
    body = html.figure(_diagram_png(records, controls), "intervention diagram", caption)
    other = sorted({j for r in records for j in r.joints if j not in {short_name(i) for i in ARM_INDICES}})
    if other:
        body += html.paragraph("Also changed (hand joints, not drawn): " + ", ".join(other) + ".", "note")
    data = {"interventions": [{"condition": r.condition, "base": r.base, "source": r.source, "joints": list(r.joints),
                               "deltas": r.deltas, "control": r.condition in controls} for r in records]}
    return html.Section("intervention_diagram", FIG7_TITLE, body, data)


def _diagram_png(records: list[SwapRecord], controls: set[str]) -> bytes:
    names = [short_name(i) for i in ARM_INDICES]
    fig = Figure(figsize=(9.5, max(2.2, 0.9 + 0.42 * len(records))))
    ax = fig.add_subplot(1, 1, 1)
    for row, record in enumerate(records):
        for col, name in enumerate(names):
            swapped = name in record.deltas
            ax.add_patch(_cell(col, row, "#c8541c" if swapped else "#f2f2f2"))
            if swapped:
                ax.text(col + 0.5, row + 0.5, f"{record.deltas[name]:+.2f}", ha="center", va="center", fontsize=7,
                        color="white")
    ax.set_xlim(0, len(names))
    ax.set_ylim(len(records), 0)
    ax.set_xticks(np.arange(len(names)) + 0.5, names, fontsize=8)
    ax.set_yticks(np.arange(len(records)) + 0.5, [f"{r.base} ← {r.source or '?'}" + (" (control)" if r.condition in controls else "")
                                                for r in records], fontsize=7.5)
    ax.axvline(7, color="black", linewidth=1.2)
    ax.tick_params(length=0)
    ax.set_title("Swapped arm joints per intervention (left arm | right arm)", fontsize=9)
    fig.tight_layout()
    return png_bytes(fig)


def _cell(x: int, y: int, colour: str):
    from matplotlib.patches import Rectangle

    return Rectangle((x + 0.04, y + 0.06), 0.92, 0.88, color=colour, linewidth=0)
