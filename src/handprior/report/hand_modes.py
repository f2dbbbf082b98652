"""Report section: early hand modes per cell, the paper's hand rates on them, and what makes H.

The early hand mode (left / right / bimanual / undecided: which grasp site first moved towards the apple within
the decision window, docs/metrics.md "Early hand mode") is read from each RUN_DIR's episodes table; stores
written before it was recorded show ``unknown``. H is recomputed per episode with the report's σ, window and λ
(the quantities :mod:`handprior.metrics.handprior_score` uses), so each joint's share of A_L and A_R can be shown
beside the hand modes. :data:`PAPER_DIFFERENCES` is the paragraph on what still differs from the paper, for the
"How to read the verdicts" section.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handprior.embodiment import group_slice, short_name
from handprior.evaluation.store import read_episodes
from handprior.metrics.grouping import group_codes
from handprior.metrics.hand_modes import (
    activity_bias_without_hand_bias,
    h_sign_agreement,
    hand_mode_counts,
    joint_contributions,
    paper_hand_rate,
)
from handprior.metrics.handprior_score import DecisionWindow, score_episodes
from handprior.metrics.rates import hand_attempt_rate
from handprior.report import html
from handprior.vocabulary import APPLE_LOCATIONS, HAND_LABELS, HAND_MODE_UNKNOWN, HAND_MODES, NO_CONDITION, OK, SIDES

SECTION_ID = "hand_modes"
TITLE = "Early hand modes, the paper's hand rates, and what makes H"
TOP_JOINTS = 3
"""Joints named per side in the H table (all 14 per side are in the JSON)."""
PAPER_DIFFERENCES = (
    "What remains different from the paper. The paper's policies are fine-tuned GR00T models, pretrained on large "
    "robot corpora; handprior's built-in policies are small networks trained from scratch on the simulated "
    "datasets, so whatever prior a pretrained VLA brings to teleop_default cannot arise here. And the paper's "
    "policies had seen teleop_default-like starts (its demonstrations began there), whereas handprior's diversified "
    "policies never saw teleop_default: it lies far from every diversified training start, so a policy may pull "
    "its right arm back towards its training range whatever the apple's side. Per finding: teleop_default_bias and "
    "residual_bias measure H, which such a pull raises without any hand choice (see 'activity bias without a hand "
    "bias' in the hand-mode section); swap_intervention, swap_reverse and swap_contrast test a hand rate and can "
    "only come out supported when the base pose's bias hand is actually used — at a rate at the floor they say "
    "nothing about the R3,R5 handle; wrist_mask_same_side likewise needs the bias hand in use; the success "
    "findings (pose_dependence, diversification, augmentation, wrist_benefit and the composition findings) compare "
    "policies of one architecture trained here, not the paper's models. The scripted controls with a known prior "
    "show what the swap test finds when a prior is there."
)
"""The "How to read the verdicts" paragraph on what differs from the paper (docs/report.md says the same)."""


@dataclass(frozen=True)
class RunEpisodes:
    """The episodes of every RUN_DIR of the report, in the sources' order (that of the report's steps)."""

    policy: np.ndarray
    pose: np.ndarray
    condition: np.ndarray
    location: np.ndarray
    ok: np.ndarray
    hand: np.ndarray
    hand_mode: np.ndarray
    episode_index: np.ndarray

    def canonical_order(self) -> np.ndarray:
        """The permutation :func:`handprior.metrics.cells.compute_metrics` puts the episodes in (policy, pose,
        condition, apple location, episode index; stable), which the report's labels are in."""
        return np.lexsort((self.episode_index, self.location, self.condition, self.pose, self.policy))


def run_episodes(runs) -> RunEpisodes:
    """The runs' episode rows with their early hand mode (``unknown`` where a store lacks it)."""
    columns: dict[str, list] = {name: [] for name in RunEpisodes.__dataclass_fields__}
    for run in runs:
        if not run.is_run:
            continue
        modes = dict(zip(*read_episodes(run.path).select(["episode_id", "hand_mode"]).to_pydict().values()))
        for e in run.episodes:
            columns["policy"].append(e.policy)
            columns["pose"].append(e.pose)
            columns["condition"].append(e.condition)
            columns["location"].append(e.apple_location)
            columns["ok"].append(e.status == OK)
            columns["hand"].append(e.hand or "")
            columns["hand_mode"].append(modes.get(e.episode_id) or HAND_MODE_UNKNOWN)
            columns["episode_index"].append(int(e.episode_index))
    dtypes = {"ok": bool, "episode_index": np.int64}
    return RunEpisodes(**{k: np.asarray(v, dtype=dtypes.get(k, str)) for k, v in columns.items()})


def _rate_text(k, n) -> str:
    return f"{int(k)}/{int(n)} ({100 * int(k) / int(n):.0f} %)" if int(n) else f"{int(k)}/0"


def _mode_rows(e: RunEpisodes, cell: np.ndarray, keys: list[tuple]) -> tuple[list, list]:
    """The four-category table beside the arrival label, per cell and apple location."""
    counts = hand_mode_counts(e.hand_mode, e.location, cell, len(keys))
    rows, data = [], []
    for c, (policy, pose, condition) in enumerate(keys):
        for i, place in enumerate(APPLE_LOCATIONS):
            at = (cell == c) & (e.location == place)
            if not at.any():
                continue
            arrival = {label: int((e.hand[at] == label).sum()) for label in HAND_LABELS}
            modes = dict(zip(HAND_MODES, counts.counts[c, i].tolist()))
            rows.append([policy, pose, condition, place, *modes.values(), int(counts.unknown[c, i]),
                         " / ".join(str(arrival[label]) for label in HAND_LABELS)])
            data.append({"policy": policy, "pose": pose, "condition": condition, "apple_location": place,
                         "hand_modes": modes, HAND_MODE_UNKNOWN: int(counts.unknown[c, i]), "arrival": arrival})
    return rows, data


def _paper_rate_rows(e: RunEpisodes, cell: np.ndarray, keys: list[tuple]) -> tuple[list, list]:
    """Per cell: the paper's two hand rates on early modes (left-out episodes shown) beside the arrival rate."""
    rows, data = [], []
    measures = (("right", "left"), ("left", "right"))
    rates = {m: paper_hand_rate(e.hand_mode, e.location, hand_side=m[0], apple_side=m[1], group=cell,
                                n_groups=len(keys)) for m in measures}
    arrival = {m: hand_attempt_rate(e.hand, e.location, hand_side=m[0], apple_side=m[1], group=cell,
                                    n_groups=len(keys)) for m in measures}
    for c, (policy, pose, condition) in enumerate(keys):
        row, entry = [policy, pose, condition], {"policy": policy, "pose": pose, "condition": condition}
        for m in measures:
            r = rates[m]
            row += [_rate_text(r.rate.k[c], r.rate.n[c]), f"{r.bimanual[c]} / {r.undecided[c]} / {r.unknown[c]}",
                    _rate_text(arrival[m].k[c], arrival[m].n[c])]
            entry[f"{m[0]}_hand_{m[1]}_target"] = {
                "k": int(r.rate.k[c]), "n": int(r.rate.n[c]), "bimanual": int(r.bimanual[c]),
                "undecided": int(r.undecided[c]), HAND_MODE_UNKNOWN: int(r.unknown[c]),
                "arrival": {"k": int(arrival[m].k[c]), "n": int(arrival[m].n[c])}}
        rows.append(row)
        data.append(entry)
    return rows, data


def _h_rows(c, e: RunEpisodes, cell: np.ndarray, keys: list[tuple]) -> tuple[list, list]:
    """Per cell: mean A_L, A_R, the joints that make them, and H's sign against the early hand mode."""
    p = c.result.params
    window = DecisionWindow(T=p.window, t0=p.t0)
    scores = score_episodes(c.steps, c.result.sigma, window, p.lam, p.eps)
    parts = joint_contributions(c.steps, c.result.sigma, window, p.lam, p.eps)
    h = np.where(e.ok, scores.h, np.nan)
    agreement = h_sign_agreement(h, e.hand_mode, cell, len(keys))
    rows, data = [], []
    for k, (policy, pose, condition) in enumerate(keys):
        scored = (cell == k) & e.ok & np.isfinite(scores.h)
        if not scored.any():
            continue
        mean_parts = parts[scored].mean(axis=0)
        activity = scores.activity[scored].mean(axis=0)
        row, entry = [policy, pose, condition], {"policy": policy, "pose": pose, "condition": condition}
        for i, side in enumerate(SIDES):
            joints = np.r_[group_slice(side, "arm"), group_slice(side, "hand")]
            top = joints[np.argsort(mean_parts[joints])[::-1][:TOP_JOINTS]]
            share = mean_parts[top] / activity[i] if activity[i] > 0 else np.zeros(len(top))
            row += [f"{activity[i]:.3f}", ", ".join(f"{short_name(j)} {100 * s:.0f} %" for j, s in zip(top, share))]
            entry[f"A_{side[0].upper()}"] = float(activity[i])
            entry[f"contributions_{side}"] = {short_name(j): float(mean_parts[j]) for j in joints}
        row.append(_rate_text(agreement.k[k], agreement.n[k]))
        entry["h_sign_agrees_with_hand_mode"] = {"k": int(agreement.k[k]), "n": int(agreement.n[k])}
        rows.append(row)
        data.append(entry)
    return rows, data


def _flags(c, e: RunEpisodes) -> list[dict]:
    """Every full-observation cell whose H_prior names a hand that its early hand modes do not use."""
    out = []
    for cell in c.result.cells:
        if cell.condition != NO_CONDITION:
            continue
        at = (e.policy == cell.policy) & (e.pose == cell.pose) & (e.condition == NO_CONDITION) & e.ok
        check = activity_bias_without_hand_bias(cell.stats.h_prior, e.hand_mode[at], e.location[at])
        if check.flagged:
            other = "left" if check.bias_hand == "right" else "right"
            out.append({"policy": cell.policy, "pose": cell.pose, "h_prior": check.h_prior,
                        "bias_hand": check.bias_hand, "k": int(check.rate.k), "n": int(check.rate.n),
                        "upper95": check.upper95,
                        "text": f"{cell.policy} at {cell.pose}: activity bias without a hand bias — H_prior "
                                f"{check.h_prior:+.2f} names the {check.bias_hand} hand, but its early mode takes "
                                f"{int(check.rate.k)}/{int(check.rate.n)} {other}-target episodes (95 % upper "
                                f"bound {100 * check.upper95:.0f} %)"})
    return out


def hand_modes_section(c) -> html.Section:
    """The section for the report's :class:`~handprior.report.build.Context`."""
    e = run_episodes(c.runs)
    if not len(e.policy):
        reason = "No RUN_DIR among the sources: early hand modes are recorded by `handprior eval`."
        return html.Section(SECTION_ID, TITLE, html.missing(reason), {"note": reason}, available=False)
    cell, keys = group_codes([e.policy, e.pose, e.condition])
    mode_rows, mode_data = _mode_rows(e, cell, keys)
    rate_rows, rate_data = _paper_rate_rows(e, cell, keys)
    body = html.paragraph(
        "The early hand mode of an episode is which grasp site first moved towards the apple (its distance to the "
        "apple shrinking by the margin of docs/metrics.md) within the decision window: left, right, both within a "
        "few steps (bimanual), or neither (undecided). The arrival label (the first hand within 6 cm of the apple, "
        "at any time) stays beside it. 'unknown': a store written before the hand mode was recorded.")
    body += html.details("Early hand modes per cell and apple location (every episode counted once)", html.table(
        ["policy", "pose", "condition", "apple", *HAND_MODES, HAND_MODE_UNKNOWN, "arrival " + " / ".join(HAND_LABELS)],
        mode_rows, keys=4))
    body += html.paragraph(
        "The paper's hand rates count only episodes with a clear single-hand attempt; here: episodes whose early "
        "mode is left or right. The episodes left out (bimanual / undecided / unknown) are shown beside each rate, "
        "and the rate on the arrival label for comparison.")
    body += html.table(["policy", "pose", "condition", "right hand, left target", "left out b / u / ?",
                        "arrival", "left hand, right target", "left out b / u / ?", "arrival"], rate_rows, keys=3)
    data = {"hand_modes": mode_data, "paper_hand_rates": rate_data, "paper_differences": PAPER_DIFFERENCES}
    if c.steps is None or c.steps.n_episodes != len(e.policy):
        note = ("H is not broken down: a LeRobot dataset among the sources has steps but no early hand modes."
                if c.steps is not None else
                "The report was built without steps, so H is not broken down.")
        body += html.missing(note)
        data["h_note"] = note
    else:
        h_rows, h_data = _h_rows(c, e, cell, keys)
        body += html.paragraph(
            f"What makes H: per cell the mean side activities A_L and A_R and the {TOP_JOINTS} joints with the "
            "largest share of each (each joint's exact additive part of A_S), and how often H's sign names the hand "
            "of the episode's single-hand early mode.")
        body += html.table(["policy", "pose", "condition", "A_L", "left joints", "A_R", "right joints",
                            "H sign = hand mode"], h_rows, keys=3)
        data["h_explained"] = h_data
    flags = _flags(c, e)
    body += html.heading("Activity bias without a hand bias")
    body += (html.bullet_list([html.escape(f["text"]) for f in flags]) if flags else
             html.paragraph("No full-observation cell's H_prior names a hand that its early hand modes leave unused."))
    data["activity_bias_without_hand_bias"] = flags
    body += html.paragraph(PAPER_DIFFERENCES, "note")
    return html.Section(SECTION_ID, TITLE, body, data)
