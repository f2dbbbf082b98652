"""Controls: the swap findings of policies whose hand prior is known (the study's ``controls`` key), and the
learned prior's dose–response.

Each control's swap findings (``swap_intervention``, ``swap_contrast``, ``swap_reverse``) come from the same
evidence and the same verdict rule as the study's (:func:`handprior.report.evidence.swaps`,
:func:`handprior.report.findings.judge`), but each control is a family of its own — one experiment per control —
and none of them enters the findings list or the A-group's families: they calibrate the test, they are not results
about the policies under study.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from handprior.metrics.rates import wilson_interval
from handprior.report import html
from handprior.report.analyses import select
from handprior.report.context import Context, unavailable
from handprior.report.evidence import Episodes, bias_rate_at, swaps
from handprior.report.findings import Finding, judge
from handprior.report.preconditions import BIAS_FLOOR, PAPER_MEASURE, BiasRate
from handprior.report.verdicts import SUPPORTED
from handprior.vocabulary import HAND_MODES, NO_CONDITION

TITLE = "Controls: policies with a known hand prior"
PRIOR_SIDE = "left"
"""The apple side on which the planted prior shows: the right hand on left targets (the paper's measure)."""
SWAP_IDS = ("swap_intervention", "swap_reverse", "swap_contrast")
"""The swap findings a control is judged on, in table order."""


@dataclass(frozen=True)
class ControlResult:
    """One control: its swap findings by id and the paper's bias measure at the base pose (no intervention)."""

    policy: str
    kind: str
    """``scripted`` or ``learned_prior``."""
    label: str
    """What a scripted control must show; for a learned prior, its share."""
    share: float | None
    base_rate: BiasRate
    findings: dict[str, Finding]
    early: dict[str, tuple[int, int]]
    """Per arm (``base``, ``swap``, ``control``, ``source``, ``reverse``): left-target episodes whose early hand mode
    is the right hand, of those with a known mode (descriptive; the findings use the arrival label)."""


def control_results(c: Context) -> list[ControlResult]:
    """Every control of the study that the runs hold, scripted ones first, learned priors by share."""
    controls = c.study.controls
    present = set(c.labels.policy.tolist())
    h = np.where(c.labels.ok, c.result.scores.h, np.nan)
    kinds = [(p, "scripted", text, None) for p, text in controls.scripted.items()]
    kinds += [(p, "learned_prior", f"{100 * share:.0f} % right-hand demonstrations", share)
              for p, share in sorted(controls.learned_prior.items(), key=lambda item: item[1])]
    out = []
    for policy, kind, label, share in kinds:
        if policy not in present:
            continue
        study = replace(c.study, swap=replace(controls.swap, policy=policy))
        episodes = Episodes(c.labels, h, study, frozenset(), c.hand_mode)
        findings = {f.id: f for f in judge(swaps(episodes)) if f.id in SWAP_IDS}
        rate = bias_rate_at(episodes, policy, controls.swap.base, controls.swap.confirmation_episodes, PAPER_MEASURE)
        out.append(ControlResult(policy, kind, label, share, rate, findings, _early(c, policy)))
    return out


def _early(c: Context, policy: str) -> dict[str, tuple[int, int]]:
    s, modes = c.study.controls.swap, c.hand_mode
    if modes is None:
        return {}
    arms = {"base": (s.base, NO_CONDITION), "swap": (s.base, s.intervention), "control": (s.base, s.control),
            "source": (s.source, NO_CONDITION), "reverse": (s.source, s.reverse)}
    out = {}
    for arm, (pose, condition) in arms.items():
        if pose is None or condition is None:
            continue
        at = (select(c.labels, policy, pose, condition) & (c.labels.apple_location == PRIOR_SIDE)
              & np.isin(modes, HAND_MODES))
        if at.any():
            out[arm] = (int(np.sum(at & (modes == "right"))), int(np.sum(at)))
    return out


def _early_text(early: dict[str, tuple[int, int]]) -> str:
    def arm(name: str) -> str:
        return f"{early[name][0]}/{early[name][1]}" if name in early else "—"

    return (f"{arm('base')} → swap {arm('swap')} (control {arm('control')}); source {arm('source')} → reverse "
            f"{arm('reverse')}")


def _verdict(f: Finding | None) -> html.Cell:
    if f is None:
        return html.Cell("—", "not run")
    effect = "" if f.effect is None else f" ({100 * f.effect:+.0f} points, n = {f.n})"
    return html.Cell(f"{f.verdict}{effect}", f.text)


def _rate(r: BiasRate) -> str:
    return f"{r.k}/{r.n}" + (f" = {100 * r.rate:.0f} %" if r.n else "")


def dose_response_conclusion(rows: list[ControlResult]) -> str:
    """What the dose–response says about the swap test's reach (``rows``: the learned priors by share): whether
    the top share's swap is supported, and if not, whether training planted the prior at all — by the early hand
    mode (which hand moves first) and by the arrival label the test counts."""
    if not rows:
        return ""
    top = rows[-1]
    swap = top.findings.get("swap_intervention")
    share = f"{100 * top.share:.0f} %"
    if swap is not None and swap.verdict == SUPPORTED:
        return f"The swap test sees the learned prior: at {share} right-hand demonstrations its swap is supported."
    others = [i for i in SWAP_IDS[1:] if i in top.findings and top.findings[i].verdict == SUPPORTED]
    text = (f"Even the {share} policy's swap is {swap.verdict if swap else 'not run'}"
            + (f" ({', '.join(others)} supported)" if others else "")
            + ": the swap test cannot see a learned prior here by its suppression.")
    pairs = f"{swap.n} pair{'s' if swap.n != 1 else ''}" if swap is not None and swap.n is not None else "no pairs"
    arrival = (f"the arrival label the test counts leaves {pairs} in which a hand reached the apple in both arms "
               f"(at the base pose: {top.base_rate.text()})")
    k, n = top.early.get("base", (0, 0))
    if n and wilson_interval(k, n)[0] >= BIAS_FLOOR:
        after = top.early.get("swap")
        moved = f", after the swap {after[0]}/{after[1]}" if after else ""
        return (text + f" Training did plant it: the right hand moves first on {k}/{n} left-target episodes at the "
                f"base pose{moved} (early hand mode); but {arrival}.")
    planted = top.base_rate.n and top.base_rate.lower >= BIAS_FLOOR
    return text + (f" The prior is there by arrival; {arrival}." if planted else
                   f" Training did not plant it ({arrival}; early right-hand mode {k}/{n}).")


def section(c: Context) -> html.Section:
    controls = c.study.controls
    if controls is None:
        return unavailable("controls", TITLE, "The study names no controls (study.json key `controls`; "
                           "`handprior.demo.controls` runs them).")
    results = control_results(c)
    if not results:
        return unavailable("controls", TITLE, "None of the study's control policies is in the runs: "
                           + ", ".join(sorted(controls.policies)) + ".")
    s = controls.swap
    body = html.paragraph(
        f"Controls, not findings: each policy below has a hand prior known in advance and ran the swap "
        f"{s.intervention} (control {s.control or '—'}, reverse {s.reverse or '—'}). Their verdicts show what the "
        "swap test can see; each control is a Holm family of its own, and none is in the A-group's families or the "
        "findings list. Base rate: the right hand on left-target episodes at the base pose, no intervention, by the "
        "arrival label the findings use (a hand within 6 cm of the apple; episodes where no hand arrived are left "
        "out). The last column is descriptive: left-target episodes whose early hand mode is the right hand, of "
        "those with a known mode, per arm of the swap.")
    header = ["control", "kind", "expected / share", "base rate", *SWAP_IDS, "early right-hand mode"]
    rows = [[r.policy, r.kind, r.label, html.Cell(_rate(r.base_rate), r.base_rate.text()),
             *(_verdict(r.findings.get(i)) for i in SWAP_IDS), _early_text(r.early)] for r in results]
    body += html.table(header, rows, "Swap findings per control (hover a verdict for its text)")
    learned = [r for r in results if r.kind == "learned_prior"]
    conclusion = dose_response_conclusion(learned)
    if learned:
        body += html.heading("Learned prior: dose–response")
        body += html.table(["share", "policy", "base rate", "swap effect", "swap verdict"], [
            [f"{100 * r.share:.0f} %", r.policy, html.Cell(_rate(r.base_rate), r.base_rate.text()),
             _effect(r.findings.get("swap_intervention")),
             _verdict_only(r.findings.get("swap_intervention"))] for r in learned])
        body += html.paragraph(conclusion)
    data = {"swap": {"base": s.base, "source": s.source, "intervention": s.intervention, "control": s.control,
                     "reverse": s.reverse},
            "controls": [_json(r) for r in results], "dose_response_conclusion": conclusion}
    return html.Section("controls", TITLE, body, data)


def _verdict_only(f: Finding | None) -> html.Cell:
    return html.Cell("—", "not run") if f is None else html.Cell(f.verdict, f.text)


def _effect(f: Finding | None) -> str:
    return "—" if f is None or f.effect is None else f"{100 * f.effect:+.0f} points over {f.n} pairs"


def _json(r: ControlResult) -> dict:
    rate = r.base_rate
    return {"policy": r.policy, "kind": r.kind, "label": r.label, "share": r.share,
            "base_rate": {"measure": rate.measure, "k": rate.k, "n": rate.n, "ci95": [rate.lower, rate.upper],
                          "condition": NO_CONDITION},
            "findings": {i: f.json() for i, f in r.findings.items()},
            "early_right_mode": {arm: {"k": k, "n": n} for arm, (k, n) in r.early.items()}}
