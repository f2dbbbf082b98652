"""Report section: training composition — the Table II configurations side by side (the paper's Fig. 2 with its
nine columns, "Effects of Auxiliary Data, Wrist Observations, and Simulation Ratio").

Which policy is which configuration comes from the study (``composition.configurations``; the demo writes it).
Per configuration: the success and H_prior / H_target heatmaps over the poses, the pose-group means (all,
diversified pose01–pose08, diagnostic) with their intervals, the behaviour rates (wrong-hand crossing, bimanual
indecision) by pose group and at teleop_default, each configuration's mixture (from its checkpoint's
``mixture.json``, as in Table II), and the composition findings with their calibrated verdicts
(:mod:`handprior.report.composition_findings`). Every caption says what the paper showed.
"""

from __future__ import annotations

import numpy as np

from handprior.metrics.rates import Rate
from handprior.report import figures, html, tables
from handprior.report.analyses import success_matrix
from handprior.report.evidence import PAPER_BIAS_POSE
from handprior.report.findings import judged_composition
from handprior.report.verdict_sections import finding_list
from handprior.sources import policy_mixtures
from handprior.vocabulary import NO_CONDITION

TITLE = "Training composition: the Table II configurations (Fig. 2, nine columns)"
PAPER_OVERALL = {"A1": 0.615, "A2": 0.768, "B1": 0.629, "B2": 0.403, "B3": 0.326, "C1": 0.809, "D": 0.615,
                 "E": 0.724}
"""The paper's mean success over its 17 poses (340 rollouts per policy); C2 is not given in its text."""
PAPER_DIVERSIFIED = {"A1": 0.569, "A2": 0.812, "B1": 0.656, "B2": 0.456, "B3": 0.400, "C1": 0.788, "D": 0.744}
"""The paper's mean success over the eight diversified poses (E: "similar" to D's)."""
FLOOR = 0.10
"""Below this success for every configuration, the findings' "absent" is a floor effect, and the section says so."""
GROUPS = (("all", "all poses"), ("diversified", "diversified"), ("diagnostic", "diagnostic"))
PAPER_CAPTION = ("The paper (GR00T N1.5 fine-tuned on the real Unitree data, 20 rollouts per pose): overall "
                 "success A1 61.5 %, A2 76.8 %, B1 62.9 %, B2 40.3 %, B3 32.6 %, C1 80.9 %, D 61.5 %, E 72.4 %; "
                 "diversified-pose means A1 56.9 %, B1 65.6 %, B2 45.6 %, B3 40.0 %, D 74.4 %, C1 78.8 %, E similar "
                 "to D; B2 showed more bimanual indecision, B3 the strongest right-hand prior at teleop_default, "
                 "and D at teleop_default stayed at 20 % with wrong-hand crossing rising from 0 to 58 %.")


def composition_section(c) -> html.Section:
    """The section; ``c`` is the report's Context."""
    composition = c.study.composition
    if composition is None:
        return _unavailable("The study names no Table II configurations (study.json: composition.configurations, "
                            "which `handprior demo --configs …` writes).")
    present = set(c.cells.policies())
    # A recipe of several checkpoints (study.json seeds) shows its first; its findings use all of them.
    chosen = [(cfg, c.study.checkpoints(policy)[0]) for cfg, policy in composition.configurations.items()
              if c.study.checkpoints(policy)[0] in present]
    if not chosen:
        return _unavailable("None of the study's configurations has full-observation episodes in the runs.")
    policies = [policy for _, policy in chosen]
    poses = [s for s in c.cells.poses() if any(c.cells.get(p, s) for p in policies)]
    labels = {policy: cfg if cfg == policy else f"{cfg} ({policy})" for cfg, policy in chosen}
    body = html.paragraph(
        "The paper's Table II configurations side by side: A1/A2 (P_sim, high camera / high + wrist), B1–B3 (P_sim "
        "plus P_real, 7-task, 13-common under natural sampling, high camera), C1/C2 (wrist streams where recorded, "
        "zero-filled elsewhere), D/E (P_sim + 7-task reweighted to a 45.5 % sim ratio). Columns: "
        + ", ".join(labels[p] for p in policies) + ".")
    body += _mixture_table(c, chosen)
    body += _heatmaps(c, poses, policies)
    body += _group_means(c, chosen)
    body += _behaviour(c, chosen)
    findings = judged_composition(c.labels, c.result.scores.h, c.study)
    body += html.heading("Findings")
    rates = [_group(c, policy, "all").success for policy in policies]
    best = max((float(r.value) for r in rates if int(r.n)), default=0.0)
    if best < FLOOR:
        body += html.paragraph(
            f"Every configuration succeeds in under {FLOOR:.0%} of its episodes here (best {best:.0%}): an "
            "'absent' below means these policies fail alike (a floor effect), not that the data mix would not "
            "matter for policies that succeed.", "note")
    body += finding_list(findings)
    if not findings:
        body += html.missing("No composition finding could be tested: each needs its configurations in the runs "
                             "(three of A1, B1, B2, B3 for the trend; B2 and D; B1 and C1 or D and E; D and E).")
    return html.Section("composition", TITLE, body, _data(c, chosen, poses, findings))


def _unavailable(reason: str) -> html.Section:
    return html.Section("composition", TITLE, html.missing(reason), {"note": reason}, available=False)


def _mixture_table(c, chosen) -> str:
    mixtures = policy_mixtures(c.runs)
    rows = []
    for cfg, policy in chosen:
        m = mixtures.get(policy) or {}
        recorded = (m.get("configuration") or {}).get("name")
        share = m.get("target_share")
        natural = m.get("natural_target_share")
        rows.append([cfg, policy, (m.get("configuration") or {}).get("training_data", "—"),
                     (m.get("configuration") or {}).get("camera", "—"),
                     "—" if share is None else f"{share:.1%}" + (f" (α; natural {natural:.1%})"
                                                                 if m.get("mode") == "reweighted" else " (N)"),
                     tables.percent(PAPER_OVERALL[cfg], 1) if cfg in PAPER_OVERALL else "—",
                     "" if recorded in (None, cfg) else f"checkpoint says {recorded}"])
    return html.table(["configuration", "policy", "training data", "camera", "sim ratio (target share)",
                       "paper: success", "note"], rows,
                      "Each configuration's mixture from its checkpoint's mixture.json (— : not a built-in "
                      "checkpoint). The paper's natural sim ratios: B1/C1 45 %, B2 9.4 %, B3/C2 4.6 %.", keys=2)


def _heatmaps(c, poses: list[str], policies: list[str]) -> str:
    matrix = success_matrix(c.cells, poses, policies)
    body = html.figure(figures.success_heatmap(matrix), "composition success heatmap",
                       "Success per pose and configuration; the last row and column are pooled averages. "
                       + PAPER_CAPTION)
    h = {field: [[getattr(c.cells.get(p, s), field) if c.cells.get(p, s) else float("nan") for p in policies]
                 for s in poses] for field in ("h_prior", "h_target")}
    body += html.figure(figures.score_heatmaps(poses, policies, np.array(h["h_prior"]), np.array(h["h_target"]),
                                               f"T = {c.result.params.window}"),
                        "composition H_prior and H_target heatmaps",
                        "H_prior (residual hand bias) and H_target (target responsiveness) per pose and configuration. "
                        "The paper: over the diversified poses H_prior stayed near 0 for A1/A2; reweighting (B2 → D) "
                        "raised H_target from 0.13 to 0.18; B3 had the strongest right-hand prior at teleop_default.")
    return body


def _group_means(c, chosen) -> str:
    names = [cfg for cfg, _ in chosen]
    series = [(label, [_group(c, policy, group).success for _, policy in chosen]) for group, label in GROUPS]
    body = html.figure(figures.interval_bars(names, series, "Success by pose group and configuration"),
                       "composition pose-group means",
                       "Pooled episodes of each pose group (all; diversified pose01–pose08; diagnostic: the rest), "
                       "Wilson 95 % intervals; the paper's means are in the table below.")
    rows = []
    for cfg, policy in chosen:
        row = [cfg]
        for group, _ in GROUPS:
            s = _group(c, policy, group)
            row += [tables.rate_with_interval(s.success), tables.signed_interval(s.h_prior, s.h_prior_ci95)]
        row.insert(2, tables.percent(PAPER_OVERALL[cfg], 1) if cfg in PAPER_OVERALL else "—")
        row.insert(5, tables.percent(PAPER_DIVERSIFIED[cfg], 1) if cfg in PAPER_DIVERSIFIED else "—")
        rows.append(row)
    header = ["configuration", "all: success", "paper", "all: H_prior", "diversified: success", "paper",
              "diversified: H_prior", "diagnostic: success", "diagnostic: H_prior"]
    return body + html.table(header, rows, "Pose-group means: success (Wilson 95 %) and H_prior (mean over the "
                             "group's poses, bootstrap 95 %), beside the paper's", keys=1)


def _group(c, policy: str, group: str):
    summary = c.cells.groups.get((policy, NO_CONDITION, group))
    return summary.stats if summary is not None else _EMPTY


class _Empty:
    success = wrong_hand = bimanual_indecision = Rate(0, 0)
    h_prior, h_prior_ci95 = float("nan"), (float("nan"), float("nan"))


_EMPTY = _Empty()


BEHAVIOUR_GROUPS = GROUPS[1:]
"""The paper reads behaviour on the diversified poses and at the diagnostic ones (teleop_default apart)."""


def _behaviour(c, chosen) -> str:
    rows = []
    for cfg, policy in chosen:
        at_pose = c.cells.get(policy, PAPER_BIAS_POSE)
        row = [cfg]
        for group, _ in BEHAVIOUR_GROUPS:
            s = _group(c, policy, group)
            row += [tables.rate_cell(s.wrong_hand), tables.rate_cell(s.bimanual_indecision)]
        row += [tables.rate_cell(at_pose.wrong_hand) if at_pose else "—",
                tables.rate_cell(at_pose.bimanual_indecision) if at_pose else "—"]
        rows.append(row)
    header = ["configuration", *(f"{label}: {rate}" for _, label in BEHAVIOUR_GROUPS
                                 for rate in ("crossing", "indecision")),
              f"{PAPER_BIAS_POSE}: crossing", f"{PAPER_BIAS_POSE}: indecision"]
    return html.table(header, rows, "Wrong-hand crossing and bimanual indecision per configuration (k/n, hover: "
                      "Wilson 95 %), pooled over the episode indices every pose of the group has. The paper: B2 "
                      "showed more bimanual indecision; reweighting (D) removed it on the diversified poses; at "
                      "teleop_default D's crossing rose from 0 % (B2) to 58 %, and A2's was 33 % against A1's 6 %.",
                      keys=1)


def _data(c, chosen, poses: list[str], findings) -> dict:
    def group_json(policy: str, group: str) -> dict:
        s = _group(c, policy, group)
        return {"success": s.success.as_json(), "h_prior": s.h_prior, "h_prior_ci95": list(s.h_prior_ci95),
                "wrong_hand": s.wrong_hand.as_json(), "bimanual_indecision": s.bimanual_indecision.as_json()}

    def cell(policy: str, pose: str) -> dict | None:
        s = c.cells.get(policy, pose)
        return None if s is None else {"success": s.success.as_json(), "h_prior": s.h_prior, "h_target": s.h_target,
                                       "wrong_hand": s.wrong_hand.as_json(),
                                       "bimanual_indecision": s.bimanual_indecision.as_json()}

    return {
        "poses": poses,
        "configurations": [{"configuration": cfg, "policy": policy, "paper_success": PAPER_OVERALL.get(cfg),
                            "paper_diversified_success": PAPER_DIVERSIFIED.get(cfg),
                            "groups": {group: group_json(policy, group) for group, _ in GROUPS},
                            "cells": {pose: cell(policy, pose) for pose in poses}} for cfg, policy in chosen],
        "findings": [f.json() for f in findings],
    }
