"""The "Pose sensitivity" section: the open-loop joint ranking, its closed-loop validation, distance to the training
support against success, and the sweep's heat maps — read from the files the commands wrote (named in the study
file's ``sensitivity``), never recomputed from the simulator.

Two pre-specified one-sided tests form the section's family (Holm over both; each judged at α = 0.05, so under no
effect the section claims either with probability ≤ 0.05):

* **rank agreement** (open loop vs closed loop; the swaps come from ``handprior sensitivity --validation-swaps``):
  for every validated joint j (the top-3 and bottom-3 of the ranking), the measured closed-loop change
  ΔH_prior = H_prior(base with j from the source) − H_prior(base) against the open-loop prediction
  ∂H_prior/∂q_j · Δq_j. Claim: Spearman's ρ(predicted, measured) > 0; p exact, from every permutation of the
  measurements (six joints: the smallest attainable p is 1/720).
* **distance predicts held-out success** (``handprior poses risk --held-out``, e.g. the sweep's points): claim:
  Spearman's ρ(distance to the training support, success rate) < 0 over the held-out start poses, with the fit's
  own distance; p from :data:`PERMUTATIONS` random permutations of the success rates, (1 + #{ρ* ≤ ρ}) / (1 + B).

A test whose Holm-adjusted p < α is ``supported``; otherwise ``inconclusive`` (no equivalence margin, so never
``absent``). Everything else in the section is ``measured`` — descriptive, no claim: the ranking and its bootstrap
intervals, the separation of the top and bottom joints' |ΔH_prior| (with three joints a side its exact p cannot go
below 1/20 = α, so it is not tested), the logistic fit, the in-sample rank correlations, the held-out Brier score.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from handprior.report import html, tables
from handprior.metrics.significance import holm, spearman_exact_test, spearman_permutation_test
from handprior.report.analyses import Cells
from handprior.report.study import PNG_SIGNATURE, Study, StudyError
from handprior.report.verdicts import ALPHA, INCONCLUSIVE, MEASURED, SUPPORTED

TITLE = "Pose sensitivity"
PNG_WIDTH = 900
PERMUTATIONS = 9999
"""Random permutations of the held-out distance test (its smallest attainable p is 1 / (1 + PERMUTATIONS))."""
PERMUTATION_SEED = 0
TESTS = {"rank_agreement": "rank agreement: Spearman ρ(predicted ΔH_prior, measured ΔH_prior) > 0 over the "
                           "validated joints",
         "distance_held_out": "distance predicts held-out success: Spearman ρ(distance, success rate) < 0 over the "
                              "held-out start poses"}
"""The section's pre-specified tests (one Holm family), each a one-sided claim."""


def build_section(context) -> html.Section:
    """The section of a :class:`handprior.report.context.Context` (its study and cells)."""
    return section(context.study, context.cells)


def section(study: Study, cells: Cells) -> html.Section:
    """The section's HTML and its numbers."""
    files = study.sensitivity
    if files is None or not any((files.open_loop, files.risk, files.sweep)):
        return html.Section("sensitivity", TITLE, html.missing(
            "The study names no sensitivity results (study.json: sensitivity.open_loop / risk / sweep, written by "
            "`handprior sensitivity`, `handprior poses risk` and `handprior sweep`)."), {"note": "not given"},
            available=False)
    open_loop = files.open_loop and _read_json(study, files.open_loop, "sensitivity.open_loop",
                                               "handprior.sensitivity/1")
    risk = files.risk and _read_json(study, files.risk, "sensitivity.risk", "handprior.risk/1")
    rows = validation_rows(open_loop, cells) if open_loop and "validation" in open_loop else None
    tests = section_tests(rows, risk)
    body, data = html.heading("Pre-specified tests") + _tests_list(tests), {"tests": tests}
    if open_loop:
        part, data["open_loop"] = _open_loop(open_loop, files.open_loop)
        body += part
        if rows is not None:
            part, data["validation"] = _validation(open_loop, rows, tests["rank_agreement"])
            body += part
    if risk:
        part, data["risk"] = _risk(risk, files.risk, tests["distance_held_out"])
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
                    "n_episodes": 0 if swap is None else swap.n_episodes,
                    "base_h_prior": None if baseline is None else _finite(baseline.h_prior),
                    "base_n_episodes": 0 if baseline is None else baseline.n_episodes})
    return out


def section_tests(rows: list[dict] | None, risk: dict | None) -> dict[str, dict]:
    """The section's two pre-specified tests (:data:`TESTS`), Holm-adjusted together, each with its verdict.

    ``rows``: :func:`validation_rows` (``None``: no validation); ``risk``: a ``handprior.risk/1`` document."""
    usable = [r for r in rows or [] if r["measured_dH_prior"] is not None and r["predicted_dH_prior"] is not None]
    tests = {"rank_agreement": _spearman_exact(np.array([r["predicted_dH_prior"] for r in usable]),
                                               np.array([r["measured_dH_prior"] for r in usable]))
             if rows is not None else _untestable(0, "no validation swaps in the sensitivity result"),
             "distance_held_out": _distance_test(risk)}
    p_values = [np.nan if t["p"] is None else t["p"] for t in tests.values()]
    for name, adjusted in zip(tests, holm(p_values)):
        t = tests[name]
        t.update(claim=TESTS[name], alpha=ALPHA, p_holm=float(adjusted) if np.isfinite(adjusted) else None)
        t["verdict"] = SUPPORTED if t["p_holm"] is not None and t["p_holm"] < ALPHA else INCONCLUSIVE
    return tests


def separation(rows: list[dict]) -> dict:
    """Mean |ΔH_prior| of the measured top joints minus that of the bottom joints (``measured``: not tested)."""
    measured = {g: [abs(r["measured_dH_prior"]) for r in rows if r["group"] == g and r["measured_dH_prior"] is not None]
                for g in ("top", "bottom")}
    means = {g: float(np.mean(v)) if v else None for g, v in measured.items()}
    difference = None if None in means.values() else means["top"] - means["bottom"]
    return {"top_mean_abs": means["top"], "bottom_mean_abs": means["bottom"], "difference": difference,
            "n_top": len(measured["top"]), "n_bottom": len(measured["bottom"]), "verdict": MEASURED}


def _tests_list(tests: dict[str, dict]) -> str:
    items = []
    for t in tests.values():
        if t["p"] is None:
            items.append(html.escape(f"{t['claim']}: not testable ({t['reason']}); verdict: {t['verdict']}"))
            continue
        items.append(html.escape(
            f"{t['claim']}: ρ = {t['statistic']:+.3f} over n = {t['n']}, one-sided p = {t['p']:.3g} (smallest "
            f"attainable {t['p_min']:.2g}), Holm-adjusted over these {len(tests)} tests p = {t['p_holm']:.3g}, "
            f"α = {ALPHA:g}; verdict: {t['verdict']}"))
    return html.bullet_list(items) + html.paragraph(
        "Both tests are one-sided and fixed before the data (module docstring of report/sensitivity.py): under no "
        f"agreement and no distance effect the section claims either with probability ≤ {ALPHA:g}. Every other "
        f"figure below is {MEASURED}: descriptive, no claim.", "note")


def _validation(doc: dict, rows: list[dict], test: dict) -> tuple[str, dict]:
    body = html.heading(f"Does the open-loop ranking predict closed-loop single-joint swaps? ({doc['pose']} ← "
                        f"{doc['validation']['source']})")
    # a refusal lists every link in contact: the reason goes in the tooltip, so the table keeps its width
    table_rows = [[r["group"], str(r["rank"]), f"{r['short']} {r['joint']}", f"{r['delta_q']:+.3f}",
                   _signed(r["predicted_dH_prior"]),
                   html.Cell("refused: infeasible", title=r["refused"]) if "refused" in r
                   else _signed(r["measured_dH_prior"]), str(r["n_episodes"])] for r in rows]
    body += html.table(["group", "open-loop rank", "joint", "Δq_j (rad)", "predicted ΔH_prior", "measured ΔH_prior",
                        "swap episodes"], table_rows,
                       f"predicted = ∂H_prior/∂q_j · Δq_j; measured = closed-loop H_prior(swap) − H_prior({doc['pose']})"
                       f" ({MEASURED})", keys=3)
    if rows:
        body += html.paragraph(f"Closed loop at {doc['pose']} itself: H_prior = {_signed(rows[0]['base_h_prior'])} from "
                               f"{rows[0]['base_n_episodes']} episodes.", "note")
    sep = separation(rows)
    agreement = ("not testable" if test["p"] is None else
                 f"ρ = {test['statistic']:+.3f}, Holm-adjusted p = {test['p_holm']:.3g}")
    spread = ("—" if sep["difference"] is None else
              f"top {sep['top_mean_abs']:.3f} vs bottom {sep['bottom_mean_abs']:.3f} (difference "
              f"{sep['difference']:+.3f}; {sep['n_top']} + {sep['n_bottom']} joints)")
    body += html.bullet_list([html.escape(f"rank agreement (pre-specified test): {agreement}; verdict: "
                                          f"{test['verdict']}"),
                              html.escape(f"mean |measured ΔH_prior|: {spread} ({MEASURED}; not tested: with three "
                                          "joints a side no split can reach p < α)")])
    return body, {"rows": rows, "rank_agreement": test, "separation": sep, "verdict": test["verdict"]}


def _risk(doc: dict, path: Path, test: dict) -> tuple[str, dict]:
    fit, support = doc["fit"], doc["support"]
    body = html.heading("Distance to the training initial states against success")
    body += _figure(path.with_suffix(".png"), "distance vs success")
    slope = "none (one outcome only)" if fit["slope"] is None else f"{fit['slope']:+.4f} per unit of distance"
    facts = [("training support", f"{support['n_states']} first frames, {support['space']}"),
             ("Mahalanobis", f"Ledoit–Wolf shrinkage {support['shrinkage']:.3f} (unitless: training SDs)"),
             ("kNN", f"mean distance to the k = {support['k']} nearest first frames (rad)"),
             ("logistic fit", f"P(success) = σ(a + b · d_{fit['distance']}) ({MEASURED})"),
             ("intercept a", f"{fit['intercept']:+.3f}"), ("slope b", slope),
             ("fitted on", f"{fit['n_episodes']} episodes ({fit['n_success']} successes) at {fit['n_poses']} "
                           "(policy, start pose) points")]
    for key, c in doc["rank_correlation"].items():
        facts.append((f"Spearman {key.replace('_vs_', ' vs ')}", _rho(c) + f" ({MEASURED}, in sample)"))
    held = doc.get("held_out")
    if held and held.get("brier") is not None:
        skill = "n/a" if held["skill"] is None else f"{held['skill']:+.3f}"
        facts += [("held-out episodes", f"{held['n_episodes']} ({held.get('n_success', '?')} successes) at "
                                        f"{len(held.get('points', []))} start poses"),
                  ("held-out Brier", f"{held['brier']:.3f} vs {held['brier_base_rate']:.3f} for their own base rate "
                                     f"(skill {skill}; {MEASURED})"),
                  ("held-out Spearman", ("not testable" if test["p"] is None else
                                         f"ρ = {test['statistic']:+.3f}, Holm-adjusted p = {test['p_holm']:.3g}")
                   + f" (pre-specified test; verdict: {test['verdict']})")]
    body += tables.key_value_table(facts)
    return body, {"fit": fit, "rank_correlation": doc["rank_correlation"], "held_out": held,
                  "distance_held_out": test, "verdict": test["verdict"]}


def _sweep(doc: dict, path: Path) -> tuple[str, dict]:
    refused = [p for p in doc["points"] if "refused" in p]
    body = html.heading(f"Pose-space map of {doc.get('policy', '')} over {' × '.join(doc['axes'])}")
    body += html.paragraph(f"{len(doc['points'])} grid points, {len(refused)} refused as infeasible, "
                           f"{doc.get('episodes')} episode(s) per point and apple side.", "note")
    for name in ("success.png", "h_prior.png"):
        body += _figure(path.parent / name, name, PNG_WIDTH // 2 + 200)
    return body, {"axes": doc["axes"], "points": doc["points"]}


def _spearman_exact(x: np.ndarray, y: np.ndarray) -> dict:
    n = len(x)
    if n < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return _untestable(n, f"{n} validated joints with a prediction and a measurement"
                           + (", without spread" if n >= 3 else ""))
    test = spearman_exact_test(x, y)
    return {"statistic": test.rho, "p": test.p, "p_min": test.p_min, "n": test.n}


def _distance_test(risk: dict | None) -> dict:
    """One-sided permutation test of Spearman ρ(distance, success rate) < 0 over the held-out start poses."""
    if risk is None:
        return _untestable(0, "no risk result (handprior poses risk)")
    points = (risk.get("held_out") or {}).get("points") or []
    if not points:
        return _untestable(0, "no held-out poses (handprior poses risk --held-out)")
    kind = risk["fit"]["distance"]
    d = np.array([p[kind] for p in points], dtype=float)
    success = np.array([p["success_rate"] for p in points], dtype=float)
    if len(points) < 3 or np.ptp(d) == 0 or np.ptp(success) == 0:
        return _untestable(len(points), f"{len(points)} held-out start poses, "
                           + ("every one with the same success rate" if np.ptp(success) == 0 else "too few"))
    test = spearman_permutation_test(d, success, PERMUTATIONS, PERMUTATION_SEED)
    return {"statistic": test.rho, "p": test.p, "p_min": test.p_min, "n": test.n, "distance": kind}


def _untestable(n: int, reason: str) -> dict:
    return {"statistic": None, "p": None, "p_min": None, "n": n, "reason": reason}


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
    """Three significant digits: a derivative of a joint the policy barely reads is small, not zero."""
    if x is None:
        return "—"
    return f"{x:+.3g} [{ci[0]:+.3g}, {ci[1]:+.3g}]" if ci and None not in ci else f"{x:+.3g}"


def _rho(c: dict) -> str:
    return "n/a" if c["rho"] is None else f"ρ = {c['rho']:+.3f}, n = {c['n']}"


def _figure(png: Path, alt: str, width: int = PNG_WIDTH) -> str:
    """The PNG a command wrote beside its result, embedded; nothing when it is absent or not a PNG."""
    if not png.is_file():
        return ""
    data = png.read_bytes()
    return html.figure(data, alt, str(png), max_width=width) if data.startswith(PNG_SIGNATURE) else ""
