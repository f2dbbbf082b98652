"""The "Pose sensitivity" section: the open-loop joint ranking, its closed-loop validation, distance to the training
support against success, and the sweep's heat maps — read from the files the commands wrote (named in the study
file's ``sensitivity``), never recomputed from the simulator.

Validation (pre-specified; the swaps come from ``handprior sensitivity --validation-swaps``): for every validated
joint j, the measured closed-loop change ΔH_prior = H_prior(base with j from the source) − H_prior(base), and the
open-loop prediction ∂H_prior/∂q_j · Δq_j. Two one-sided exact tests form one family (Holm):

* rank agreement: Spearman's ρ between prediction and measurement > 0, p from every permutation of the
  measurements (n = 6 joints: the smallest attainable p is 1/720);
* separation: the top-ranked joints' mean |ΔH_prior| exceeds the bottom-ranked joints', p from every split of the
  six into two groups of three (the smallest attainable p is 1/20).

The verdict vocabulary of :mod:`handprior.report.findings` is not applied here yet: every figure carries
``measured``, and the tests carry their p values and the α they would be judged at.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np

from handprior.report import html, tables
from handprior.metrics.significance import holm
from handprior.report.analyses import Cells
from handprior.report.study import PNG_SIGNATURE, Study, StudyError
from handprior.report.verdicts import ALPHA, MEASURED

TITLE = "Pose sensitivity"
PNG_WIDTH = 900


def build_section(context) -> html.Section:
    """The section of a :class:`handprior.report.build.Context` (its study and cells)."""
    return section(context.study, context.cells)


def section(study: Study, cells: Cells) -> html.Section:
    """The section's HTML and its numbers."""
    files = study.sensitivity
    if files is None or not any((files.open_loop, files.risk, files.sweep)):
        return html.Section("sensitivity", TITLE, html.missing(
            "The study names no sensitivity results (study.json: sensitivity.open_loop / risk / sweep, written by "
            "`handprior sensitivity`, `handprior poses risk` and `handprior sweep`)."), {"note": "not given"},
            available=False)
    body, data = "", {}
    if files.open_loop:
        doc = _read_json(study, files.open_loop, "sensitivity.open_loop", "handprior.sensitivity/1")
        part, data["open_loop"] = _open_loop(doc, files.open_loop)
        body += part
        if "validation" in doc:
            part, data["validation"] = _validation(doc, cells)
            body += part
    if files.risk:
        part, data["risk"] = _risk(_read_json(study, files.risk, "sensitivity.risk", "handprior.risk/1"), files.risk)
        body += part
    if files.sweep:
        part, data["sweep"] = _sweep(_read_json(study, files.sweep, "sensitivity.sweep", "handprior.sweep/1"),
                                     files.sweep)
        body += part
    return html.Section("sensitivity", TITLE, body, data)


def _open_loop(doc: dict, path: Path) -> tuple[str, dict]:
    s = doc["settings"]
    facts = [("policy", doc["policy"]), ("base pose", doc["pose"]),
             ("δ", ", ".join(f"{d:g}°" for d in s["deltas_deg"])),
             ("samples per probe pose", f"{len(s['seeds'])} seeds × apple {'/'.join(s['locations'])}"),
             ("queries", f"{doc['n_queries']} ({s['queries']} per sample) in {doc['seconds']:.0f} s"),
             ("H at the base pose", _signed(doc["base"].get("h")))]
    body = html.heading(f"Open-loop joint sensitivity of {doc['policy']} at {doc['pose']}")
    body += tables.key_value_table(facts)
    body += _figure(path.with_suffix(".png"), "sensitivity bars")
    joints = doc["by_delta"][0]["joints"]
    rows = [[str(rank), f"{j['short']} {j['joint']}", j["method"], _with_ci(j["dH"], j["dH_ci95"]),
             _with_ci(j["dH_prior"], j["dH_prior_ci95"]), _with_ci(j["dH_target"], j["dH_target_ci95"])]
            for rank, j in enumerate(joints, 1)]
    body += html.table(["rank", "joint", "difference", "∂H/∂q_j", "∂H_prior/∂q_j", "∂H_target/∂q_j"], rows,
                       f"per radian, 95 % bootstrap intervals over seeds ({MEASURED})", keys=2)
    return body, {"policy": doc["policy"], "pose": doc["pose"], "ranking": doc["ranking"], "joints": joints,
                  "verdict": MEASURED}


def validation_rows(doc: dict, cells: Cells) -> list[dict]:
    """The validation joints with their measured closed-loop ΔH_prior (``None`` where a cell is missing)."""
    policy, base = doc["policy"], doc["pose"]
    baseline = cells.get(policy, base)
    out = []
    for row in doc["validation"]["joints"]:
        swap = None if "refused" in row else cells.get(policy, base, row["condition"])
        measured = None
        if swap is not None and baseline is not None and math.isfinite(swap.h_prior) and \
                math.isfinite(baseline.h_prior):
            measured = swap.h_prior - baseline.h_prior
        out.append({**row, "measured_dH_prior": measured,
                    "swap_h_prior": None if swap is None else _finite(swap.h_prior),
                    "swap_h_prior_ci95": None if swap is None else [_finite(v) for v in swap.h_prior_ci95],
                    "n_episodes": 0 if swap is None else swap.n_episodes})
    return out


def agreement_tests(rows: list[dict]) -> dict:
    """The two pre-specified exact tests over the rows with a prediction and a measurement, Holm-adjusted."""
    usable = [r for r in rows if r["measured_dH_prior"] is not None and r["predicted_dH_prior"] is not None]
    predicted = np.array([r["predicted_dH_prior"] for r in usable])
    measured = np.array([r["measured_dH_prior"] for r in usable])
    top = np.array([r["group"] == "top" for r in usable])
    tests = {"rank_agreement": _spearman_exact(predicted, measured),
             "separation": _separation_exact(np.abs(measured), top)}
    p_values = [np.nan if t["p"] is None else t["p"] for t in tests.values()]
    for name, adjusted in zip(tests, holm(p_values)):
        tests[name]["p_holm"] = float(adjusted) if np.isfinite(adjusted) else None
        tests[name]["alpha"] = ALPHA
    return tests


def _validation(doc: dict, cells: Cells) -> tuple[str, dict]:
    rows = validation_rows(doc, cells)
    tests = agreement_tests(rows)
    body = html.heading(f"Does the open-loop ranking predict closed-loop single-joint swaps? ({doc['pose']} ← "
                        f"{doc['validation']['source']})")
    table_rows = [[r["group"], str(r["rank"]), f"{r['short']} {r['joint']}", f"{r['delta_q']:+.3f}",
                   _signed(r["predicted_dH_prior"]),
                   r.get("refused", "") and "refused: " + r["refused"] or _signed(r["measured_dH_prior"]),
                   str(r["n_episodes"])] for r in rows]
    body += html.table(["group", "open-loop rank", "joint", "Δq_j (rad)", "predicted ΔH_prior", "measured ΔH_prior",
                        "swap episodes"], table_rows,
                       f"predicted = ∂H_prior/∂q_j · Δq_j; measured = closed-loop H_prior(swap) − H_prior({doc['pose']})"
                       f" ({MEASURED})", keys=3)
    items = []
    for name, label, claim in (("rank_agreement", "rank agreement", "Spearman ρ(predicted, measured) > 0"),
                               ("separation", "separation", "mean |ΔH_prior| of the top joints > of the bottom")):
        t = tests[name]
        if t["p"] is None:
            items.append(html.escape(f"{label}: not testable ({t['reason']})"))
            continue
        items.append(html.escape(
            f"{label} — one-sided exact test of {claim}: statistic {t['statistic']:+.3f}, p = {t['p']:.3g} (smallest "
            f"attainable {t['p_min']:.3g}), Holm-adjusted p = {t['p_holm']:.3g} over these 2 tests, judged at "
            f"α = {ALPHA:g} (false-positive rate {ALPHA:g} under no agreement); verdict: {MEASURED}"))
    body += html.bullet_list(items)
    return body, {"rows": rows, "tests": tests, "verdict": MEASURED}


def _risk(doc: dict, path: Path) -> tuple[str, dict]:
    fit = doc["fit"]
    body = html.heading("Distance to the training initial states against success")
    body += _figure(path.with_suffix(".png"), "distance vs success")
    slope = "none (one outcome only)" if fit["slope"] is None else f"{fit['slope']:+.4f}"
    facts = [("support", f"{doc['support']['n_states']} training first frames, {doc['support']['space']}, "
                         f"Ledoit–Wolf shrinkage {doc['support']['shrinkage']:.3f}, kNN k = {doc['support']['k']}"),
             ("logistic fit", f"P(success) = σ({fit['intercept']:+.3f} + slope · d_{fit['distance']}), slope {slope}; "
                              f"{fit['n_episodes']} episodes at {fit['n_poses']} start poses ({MEASURED})")]
    for key, c in doc["rank_correlation"].items():
        text = "n/a" if c["rho"] is None else f"ρ = {c['rho']:+.3f}, two-sided p = {c['p']:.3g}, n = {c['n']}"
        facts.append((f"Spearman {key.replace('_vs_', ' vs ')}", text + f" ({MEASURED})"))
    held = doc.get("held_out")
    if held and held.get("brier") is not None:
        skill = "n/a" if held["skill"] is None else f"{held['skill']:+.3f}"
        facts.append(("held-out poses", f"{held['n_episodes']} episodes: Brier {held['brier']:.3f} vs "
                                        f"{held['brier_base_rate']:.3f} for their own base rate (skill {skill}); "
                                        f"Spearman {_rho(held['rank_correlation'])} ({MEASURED})"))
    body += tables.key_value_table(facts)
    return body, {"fit": fit, "rank_correlation": doc["rank_correlation"], "held_out": held, "verdict": MEASURED}


def _sweep(doc: dict, path: Path) -> tuple[str, dict]:
    refused = [p for p in doc["points"] if "refused" in p]
    body = html.heading(f"Pose-space map of {doc.get('policy', '')} over {' × '.join(doc['axes'])}")
    body += html.paragraph(f"{len(doc['points'])} grid points, {len(refused)} refused as infeasible, "
                           f"{doc.get('episodes')} episode(s) per point and apple side.", "note")
    for name in ("success.png", "h_prior.png"):
        body += _figure(path.parent / name, name, PNG_WIDTH // 2 + 200)
    return body, {"axes": doc["axes"], "points": doc["points"]}


def _spearman_exact(x: np.ndarray, y: np.ndarray) -> dict:
    from scipy.stats import rankdata

    n = len(x)
    if n < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return {"statistic": None, "p": None, "p_min": None, "n": n, "reason": f"{n} joints with both numbers"}
    rx, ry = rankdata(x), rankdata(y)
    observed = float(np.corrcoef(rx, ry)[0, 1])
    null = np.array([np.corrcoef(rx, ry[list(p)])[0, 1] for p in itertools.permutations(range(n))])
    return {"statistic": observed, "p": float(np.mean(null >= observed - 1e-12)), "p_min": 1 / math.factorial(n),
            "n": n}


def _separation_exact(values: np.ndarray, top: np.ndarray) -> dict:
    n, k = len(values), int(top.sum())
    if k == 0 or k == n:
        return {"statistic": None, "p": None, "p_min": None, "n": n, "reason": "both groups need a measured joint"}
    observed = float(values[top].mean() - values[~top].mean())
    splits = [np.isin(np.arange(n), c) for c in itertools.combinations(range(n), k)]
    null = np.array([values[s].mean() - values[~s].mean() for s in splits])
    return {"statistic": observed, "p": float(np.mean(null >= observed - 1e-12)), "p_min": 1 / len(splits), "n": n}


def _read_json(study: Study, path: Path, field: str, schema: str) -> dict:
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise StudyError(f"{study.path}: {field} {path} cannot be read ({exc.strerror})") from None
    except ValueError as exc:
        raise StudyError(f"{study.path}: {field} {path} is not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != schema:
        raise StudyError(f"{study.path}: {field} {path} is not a {schema} document")
    return doc


def _finite(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def _signed(x) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:+.3f}"


def _with_ci(x, ci) -> str:
    if x is None:
        return "—"
    return f"{x:+.3f} [{ci[0]:+.3f}, {ci[1]:+.3f}]" if ci and None not in ci else f"{x:+.3f}"


def _rho(c: dict) -> str:
    return "n/a" if c["rho"] is None else f"ρ = {c['rho']:+.3f} (p = {c['p']:.3g}, n = {c['n']})"


def _figure(png: Path, alt: str, width: int = PNG_WIDTH) -> str:
    """The PNG a command wrote beside its result, embedded; nothing when it is absent or not a PNG."""
    if not png.is_file():
        return ""
    data = png.read_bytes()
    return html.figure(data, alt, str(png), max_width=width) if data.startswith(PNG_SIGNATURE) else ""
