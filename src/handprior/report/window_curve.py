"""Report section: H_prior and H_target at the diagnostic poses as a function of the window length T.

The paper reports HandPriorScore for one window (T = 120 steps of its robot). What the window covers depends on
the control rate and on how fast a policy reaches the apple, so the report recomputes the metrics for a range of
T (every other parameter as in the report's own call, σ re-pooled per T as ``handprior metrics --window T``
would) and draws, per policy, the diagnostic pose group's H_prior and H_target with bootstrap intervals. The
report's own T is marked, so the choice of window is visible.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from matplotlib.figure import Figure

from handprior.evaluation.grid import NO_CONDITION
from handprior.metrics.cells import POSE_GROUPS, MetricsResult, compute_metrics
from handprior.metrics.handprior_score import RaggedSteps
from handprior import PAPER_WINDOW
from handprior.report import html
from handprior.report.figures import SERIES_COLOURS, png_bytes

SWEEP_STEPS = (5, 10, 15, 20, 30, 40, 60, 80, 100, PAPER_WINDOW)
"""Window lengths T (control steps) of the sweep, up to the paper's T; the report's own T is added."""
SWEEP_BOOTSTRAP = 400
"""Bootstrap replicates per T (the curve's bands; the report's main tables use the full count)."""
DIAGNOSTIC_GROUP = POSE_GROUPS[2]
TITLE = "H_prior and H_target as a function of the window T (diagnostic poses)"


@dataclass(frozen=True)
class CurvePoint:
    """One policy's diagnostic-group scores at one window length."""

    policy: str
    window: int
    h_prior: float
    h_prior_ci95: tuple[float, float]
    h_target: float
    h_target_ci95: tuple[float, float]


def window_sweep(result: MetricsResult, steps: RaggedSteps, windows: tuple[int, ...]) -> list[CurvePoint]:
    """The diagnostic group's H_prior / H_target per full-observation policy for every T in ``windows``."""
    points = []
    for window in sorted(set(windows)):
        params = replace(result.params, window=window, n_boot=SWEEP_BOOTSTRAP)
        # result.labels are in canonical order, the steps in the sources' order: pair them as they came in.
        swept = compute_metrics(result.labels_in_source_order(), steps, params) if window != result.params.window \
            else result
        for g in swept.groups:
            if g.group == DIAGNOSTIC_GROUP and g.condition == NO_CONDITION:
                s = g.stats
                points.append(CurvePoint(g.policy, window, s.h_prior, s.h_prior_ci95, s.h_target, s.h_target_ci95))
    return points


def curve_figure(points: list[CurvePoint], chosen: int, control_hz: float | None) -> bytes:
    """Two panels (H_prior, H_target) against T, one line per policy with its 95 % band."""
    fig = Figure(figsize=(11.0, 3.8))
    axes = fig.subplots(1, 2)
    policies = sorted({p.policy for p in points})
    scale, unit = (1.0 / control_hz, "s") if control_hz else (1.0, "control steps")
    for ax, field, label in ((axes[0], "h_prior", "H_prior"), (axes[1], "h_target", "H_target")):
        for i, policy in enumerate(policies):
            rows = sorted((p for p in points if p.policy == policy), key=lambda p: p.window)
            t = np.array([p.window for p in rows]) * scale
            value = np.array([getattr(p, field) for p in rows], dtype=float)
            ci = np.array([getattr(p, f"{field}_ci95") for p in rows], dtype=float)
            colour = SERIES_COLOURS[(2 * i + 1) % len(SERIES_COLOURS)]
            ax.plot(t, value, marker="o", markersize=3, color=colour, label=policy)
            ax.fill_between(t, ci[:, 0], ci[:, 1], color=colour, alpha=0.15, linewidth=0)
        ax.axhline(0.0, color="#888888", linewidth=0.8)
        ax.axvline(chosen * scale, color="#c8541c", linestyle="--", linewidth=1.0, label=f"report's T = {chosen}")
        ax.set_xlabel(f"window length T ({unit})")
        ax.set_ylabel(label)
        ax.set_title(f"{label}, diagnostic poses", fontsize=11)
    axes[1].legend(fontsize=8, loc="best")
    fig.tight_layout()
    return png_bytes(fig)


def window_curve_section(c) -> html.Section:
    """The sweep for the report's :class:`~handprior.report.context.Context` (needs its steps)."""
    scored = bool((c.result.labels.ok & c.result.labels.full_observation).any())
    if c.steps is None or not scored or not any(g.group == DIAGNOSTIC_GROUP for g in c.result.groups):
        reason = ("The report was built without steps." if c.steps is None else
                  "No full-observation episode is ok, so there is nothing to score." if not scored else
                  "No diagnostic pose in the runs.")
        return html.Section("window_curve", TITLE, html.missing(reason), {"note": reason}, available=False)
    chosen = c.result.params.window
    points = window_sweep(c.result, c.steps, (*SWEEP_STEPS, chosen))
    hz = f" at {c.control_hz:g} Hz" if c.control_hz else ""
    body = html.paragraph(
        f"The report uses T = {chosen} steps{hz}; the paper's T is {PAPER_WINDOW} steps. Each point recomputes σ and "
        "the scores over W_T = {t0, …, t0+T−1} for that T; bands are bootstrap 95 % intervals "
        f"({SWEEP_BOOTSTRAP} replicates). A window that reaches past the grasp measures whole-episode imbalance rather "
        "than the initial hand preference (docs/metrics.md: how the default window was chosen).")
    body += html.figure(curve_figure(points, chosen, c.control_hz), "H as a function of T",
                        "Diagnostic pose group (every pose except pose01–pose08), full observation; one line per policy.")
    data = {"chosen_window": chosen, "control_hz": c.control_hz,
            "points": [{"policy": p.policy, "window_steps": p.window, "h_prior": p.h_prior,
                        "h_prior_ci95": list(p.h_prior_ci95), "h_target": p.h_target,
                        "h_target_ci95": list(p.h_target_ci95)} for p in points]}
    return html.Section("window_curve", TITLE, body, data)
