"""Findings: each a pre-specified test (:mod:`.evidence`) with a verdict by one rule (:mod:`.verdicts`).

For every finding id, the p-values of all its tests in the report form one family and are Holm-adjusted together;
the verdict follows from the adjusted p, the sign of the effect and the 90 % interval against the id's margin
(:func:`handprior.report.verdicts.decide`). Each finding carries its effect, 95 % interval, p, adjusted p, n and
the minimum effect detectable at 80 % power at that n (at the first Holm step's level α/m), and when it is
inconclusive, the n that would detect the paper's effect. A few findings are descriptive (``measured``).
:func:`study_findings` is everything the report writes; the calibration benchmark calls it on simulated studies.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from handprior.metrics.cells import EpisodeLabels
from handprior.metrics.significance import holm
from handprior.report.analyses import DistanceCurve, mean_distance
from handprior.report.composition_findings import composition_evidence
from handprior.report.evidence import Episodes, Evidence, collect
from handprior.report.paper_row_findings import paper_row_evidence
from handprior.report.recipes import recipe_evidence
from handprior.report.seed_records import CHECKPOINT, RecipeDetail
from handprior.report.study import Study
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
    decide,
)


@dataclass(frozen=True)
class Finding:
    """One finding as the report writes it (``report.json["sections"]["findings"]["findings"]``)."""

    id: str
    topic: str
    verdict: str
    text: str
    subject: str = ""
    family: str = "—"
    effect: float | None = None
    ci95: tuple[float, float] | None = None
    p_value: float | None = None
    p_adjusted: float | None = None
    n: int | None = None
    mde: float | None = None
    margin: float | None = None
    unit: str = ""
    scope: str = CHECKPOINT
    """What the finding is about: one trained ``checkpoint``, or a training ``recipe``."""
    recipe: RecipeDetail | None = None
    """A recipe finding's checkpoints, its test's unit and its seeds (:mod:`.recipes`)."""

    @property
    def test_unit(self) -> str:
        """The unit of the finding's test: ``checkpoint`` (a recipe finding over K ≥ 2 checkpoints per recipe) or
        ``episode`` (pairs of episodes, or episodes)."""
        return self.recipe.unit if self.recipe is not None else "episode"

    def json(self) -> dict:
        return {"id": self.id, "verdict": self.verdict, "topic": self.topic, "subject": self.subject,
                "text": self.text, "effect": self.effect, "ci95": None if self.ci95 is None else list(self.ci95),
                "p_value": self.p_value, "p_adjusted": self.p_adjusted, "n": self.n, "mde": self.mde,
                "margin": self.margin, "unit": self.unit, "family": self.family, "scope": self.scope,
                "test_unit": self.test_unit, "recipe": None if self.recipe is None else self.recipe.json()}


def study_findings(labels: EpisodeLabels, h: np.ndarray, study: Study, curves: list[DistanceCurve] = (),
                   with_mde: bool = True, outside: frozenset[str] = frozenset(),
                   hand_mode: np.ndarray | None = None) -> list[Finding]:
    """Every finding of a study: the sample, the tested findings, the descriptive ones.

    ``h``: per-episode HandPriorScore aligned with ``labels`` (NaN where not scored). ``with_mde=False`` skips the
    power computations (they do not change a verdict; the calibration leaves them out for speed). ``outside``:
    policies kept out of the A-group's families (:func:`handprior.sources.reference_policies`; the study's controls
    are kept out too). ``hand_mode``: per
    episode, its early hand mode, aligned with ``labels`` (``None``: unknown; then no finding can say H leans
    without a hand).
    """
    # The study's controls (policies with a known prior) are judged in the report's Controls section, never here.
    episodes = Episodes(labels, np.where(labels.ok, h, np.nan), study, frozenset(outside) | study.control_policies,
                        hand_mode)
    evidence = [*collect(episodes), *recipe_evidence(episodes), *paper_row_evidence(episodes),
                *composition_evidence(episodes)]
    order = list(FINDINGS)
    evidence.sort(key=lambda ev: order.index(ev.id))  # report order: the ids' (a stable sort keeps the subjects')
    return [sample_finding(labels, study.quick), *judge(evidence, with_mde), *distance_findings(curves)]


def judge(evidence: list[Evidence], with_mde: bool = True) -> list[Finding]:
    """Holm within each id, then one verdict per evidence. A not-testable evidence is not run as a test, so it is
    not in its family either."""
    adjusted: dict[int, np.ndarray] = {i: np.full(len(ev.tests), np.nan) for i, ev in enumerate(evidence)}
    family_size: Counter = Counter()
    for finding_id in dict.fromkeys(ev.id for ev in evidence):
        members = [i for i, ev in enumerate(evidence) if ev.id == finding_id and not ev.untestable]
        p = np.concatenate([[t.p_value for t in evidence[i].tests] for i in members] + [np.zeros(0)])
        flat = holm(p)
        family_size[finding_id] = int(np.isfinite(p).sum())
        start = 0
        for i in members:
            adjusted[i] = flat[start:start + len(evidence[i].tests)]
            start += len(evidence[i].tests)
    return [_finding(ev, adjusted[i], family_size[ev.id], with_mde) for i, ev in enumerate(evidence)]


def _finding(ev: Evidence, adjusted: np.ndarray, family_size: int, with_mde: bool) -> Finding:
    spec = FINDINGS[ev.id]
    if not ev.tests and ev.untestable:  # a pre-specified row the runs lack
        return Finding(ev.id, spec.topic, NOT_TESTABLE, f"The paper: {spec.claim}. {ev.detail}. Not testable: "
                       f"{ev.untestable}.", ev.subject, spec.family, margin=spec.margin, unit=spec.unit)
    if not ev.tests:
        return Finding(ev.id, spec.topic, MEASURED, ev.detail + " (shown apart: not a test).", ev.subject,
                       unit=spec.unit, scope=ev.scope)
    if ev.untestable:
        test = ev.tests[0]
        return Finding(ev.id, spec.topic, NOT_TESTABLE,
                       (f"The paper: {spec.claim}. " if spec.claim else "") + ev.detail + f". Not testable: "
                       f"{ev.untestable}. The difference is shown for the record; it is no evidence for or against "
                       "the claim, and it is not in the family.", ev.subject, spec.family,
                       effect=_number(test.estimate), ci95=None if test.ci95 is None else tuple(map(_number, test.ci95)),
                       p_value=_number(test.p_value), n=int(test.n), margin=spec.margin, unit=spec.unit)
    raw = np.array([t.p_value for t in ev.tests])
    # The lead test: the smallest adjusted p, ties (Holm caps at 1) broken by the raw p; NaN last.
    lead = int(np.lexsort((np.nan_to_num(raw, nan=np.inf), np.nan_to_num(adjusted, nan=np.inf)))[0])
    test = ev.tests[lead]
    p_adjusted = float(adjusted[lead])
    intervals = [t.ci90 for t in ev.tests if t.ci90 is not None]
    ci90 = (min(c[0] for c in intervals), max(c[1] for c in intervals)) if intervals else None
    if ci90 is not None and not all(math.isfinite(x) for x in ci90):
        ci90 = None
    verdict = decide(spec, test.estimate, p_adjusted, ci90)
    level = ALPHA / max(family_size, 1)
    mde = ev.mde(level) if (with_mde and ev.mde is not None) else None
    mde = None if mde is None or not math.isfinite(mde) else float(mde)
    where = f" (at {ev.labels[lead]})" if len(ev.tests) > 1 else ""
    text = (f"The paper: {spec.claim}. " if spec.claim else "") + ev.detail + ". "
    text += _verdict_text(verdict, spec, test.p_value, p_adjusted, family_size, where)
    text += _size_text(verdict, spec, test.estimate)
    checkpoints = ev.recipe is not None and ev.recipe.k >= 2
    text += _power_text(verdict, spec, mde, test.n, family_size, " checkpoints" if checkpoints else "")
    if verdict in (SUPPORTED, CONTRADICTED) and ev.caveats and ev.caveats[lead]:
        text += " " + ev.caveats[lead]
    return Finding(
        id=ev.id, topic=spec.topic, verdict=verdict, text=text, subject=ev.subject, family=spec.family,
        effect=_number(test.estimate), ci95=None if test.ci95 is None else tuple(map(_number, test.ci95)),
        p_value=_number(test.p_value), p_adjusted=_number(p_adjusted), n=int(test.n), mde=mde,
        margin=spec.margin, unit=spec.unit, scope=ev.scope, recipe=ev.recipe,
    )


def _verdict_text(verdict: str, spec, p: float, p_adjusted: float, m: int, where: str) -> str:
    tested = (f"p {_p(p)}{where}, Holm-adjusted over {m} test{'s' if m != 1 else ''} ({spec.family}): "
              f"p {_p(p_adjusted)}")
    margin = "" if spec.margin is None else _effect(spec.margin, spec.unit)
    if verdict == SUPPORTED:
        return f"Supported: significant in the paper's direction ({tested})."
    if verdict == CONTRADICTED:
        return f"Contradicted: significant against the paper's direction ({tested})."
    if verdict == ABSENT:
        return (f"Absent: not significant ({tested}), and the 90 % interval lies within ±{margin} (equivalence, "
                "two one-sided tests at 5 %).")
    if not math.isfinite(p):
        return "Inconclusive: too few episodes for the test."
    shown = f"; not shown smaller than ±{margin}" if margin else ""
    return f"Inconclusive: not significant ({tested}){shown}: the sample cannot tell."


MUCH_SMALLER = 0.5
"""A claimed effect below this fraction of the paper's is called much smaller than the paper's."""


def _size_text(verdict: str, spec, estimate: float) -> str:
    """For a claim: the effect as a fraction of the paper's (omnibus findings: their sizes compare unsigned)."""
    target = spec.paper_effect
    if verdict not in (SUPPORTED, CONTRADICTED) or not target or not math.isfinite(estimate):
        return ""
    # The paper's effect is stored as a size; its sign is the finding's direction (a swap's effect is negative).
    fraction = estimate / math.copysign(abs(target), spec.direction) if spec.direction else abs(estimate) / abs(target)
    size = (f" The effect is {fraction:.0%} of the paper's ({_effect(target, spec.unit)})"
            if spec.direction == 0 or verdict == SUPPORTED else
            f" The effect is {abs(fraction):.0%} of the paper's size ({_effect(target, spec.unit)}), in the other "
            "direction")
    if verdict == SUPPORTED and abs(fraction) < MUCH_SMALLER:
        size += ": much smaller than the paper's, so this supports the direction, not the size"
    return size + "."


def _power_text(verdict: str, spec, mde: float | None, n: int, m: int, units: str = "") -> str:
    """The MDE, and for an inconclusive finding the n that would detect the paper's effect (``units``: what n
    counts when it is not episodes or pairs, e.g. " checkpoints")."""
    if mde is None:
        return ""
    text = f" MDE at {POWER:.0%} power and level {ALPHA:g}/{m}: {_effect(mde, spec.unit)} at n = {n}{units}."
    target = spec.paper_effect
    if verdict == INCONCLUSIVE and target and mde > target:
        needed = math.ceil(n * (mde / target) ** 2)
        text += f" To detect the paper's effect ({_effect(target, spec.unit)}) you would need n ≈ {needed}{units}"
        text += " in all (`handprior plan --seeds` trades them against episodes)." if units else "."
    return text


def _effect(x: float, unit: str) -> str:
    return f"{100 * x:.0f} points" if unit == "rate" else f"{x:.2f}"


def _p(p: float) -> str:
    if not math.isfinite(p):
        return "= —"
    return "< 0.001" if p < 0.001 else f"= {p:.3g}"


def _number(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


# --- descriptive findings --------------------------------------------------------------------------------------


def sample_finding(labels: EpisodeLabels, quick: bool) -> Finding:
    cells = Counter(zip(labels.policy[labels.ok].tolist(), labels.pose[labels.ok].tolist(),
                        labels.condition[labels.ok].tolist()))
    n = np.array(list(cells.values()) or [0])
    text = (f"{len(cells)} cells (policy × pose × condition), {int(n.sum())} scored episodes; episodes per cell: "
            f"median {np.median(n):g}, range {n.min()}–{n.max()} (the paper ran 20 rollouts per pose). Each verdict "
            "below comes from a pre-specified test with its own power: small samples make findings inconclusive, "
            "not wrong.")
    if quick:
        text += " This is a quick-mode study: its policies may be weak."
    return Finding("sample_size", FINDINGS["sample_size"].topic, MEASURED, text, n=int(n.sum()), unit="episodes")


def distance_findings(curves: list[DistanceCurve]) -> list[Finding]:
    """The paper's orderings of representation distances under wrist masks: descriptive (no interval)."""
    out = []
    for policy, pose in sorted({(c.policy, c.pose) for c in curves}):
        mean = {}
        for mask in ("both", "right", "left"):
            for name in ("action", "action_delta"):
                chosen = [c for c in curves if (c.policy, c.pose, c.mask, c.name) == (policy, pose, mask, name)]
                if chosen:
                    mean[(mask, name)] = float(np.mean([mean_distance(c) for c in chosen]))
        deltas = {m: mean[(m, "action_delta")] for m in ("both", "right", "left") if (m, "action_delta") in mean}
        if deltas:
            order = sorted(deltas, key=deltas.get, reverse=True)
            out.append(Finding("mask_ordering", FINDINGS["mask_ordering"].topic, MEASURED,
                               f"The paper saw the action-delta chunk move most with both wrists masked, then the "
                               f"right, then the left. {policy} at {pose} (mean cosine distance): "
                               + ", ".join(f"{m} {deltas[m]:.4f}" for m in order)
                               + " (descriptive: no interval, no test).", f"{policy} at {pose}", unit="distance"))
        pairs = [m for m in deltas if (m, "action") in mean]
        if pairs:
            out.append(Finding("action_vs_action_delta", FINDINGS["action_vs_action_delta"].topic, MEASURED,
                               "The paper saw the absolute action chunk move less than the action-delta chunk. "
                               f"{policy} at {pose}: " + "; ".join(
                                   f"{m}: action {mean[(m, 'action')]:.4f} vs action-delta "
                                   f"{mean[(m, 'action_delta')]:.4f}" for m in pairs)
                               + " (descriptive: no interval, no test).", f"{policy} at {pose}", unit="distance"))
    return out


def judged_composition(labels, h: np.ndarray, study, with_mde: bool = True) -> list:
    """The composition findings as the report judges them (:func:`study_findings` includes them; no other evidence
    shares their ids, so Holm within each id gives the same verdicts here)."""
    return judge(composition_evidence(Episodes(labels, np.where(labels.ok, h, np.nan), study)), with_mde)
