"""The paper's pre-specified intervention rows (Table III, and the pose08 ↔ teleop_default swap of Table IV), each
with a finding of its own.

The rows are fixed by the paper, not chosen from the data, so every episode of a row's cells counts (no
selection / confirmation split). A row is found in the runs by its condition name, which ``poses swap`` writes as
``BASE+swap[JOINTS]<-SOURCE`` (:func:`handprior.interventions.pose_swap.swap_name`): the R3 row only when ``poses swap`` did not
have to extend R3 (then the R3,R5 row ran instead); pose08 ← teleop_default with whatever four (or more) joints
were the most divergent. The precondition of :mod:`.preconditions` applies: a row that is to remove the bias is
``not_testable`` with the base rate when the bias is not there at its base pose, one that is to induce it needs
the bias at the pose it comes from and room at the pose it goes to. A row the runs lack, while the study ran some
of the paper's rows, is ``not_testable`` with the reason (not run, or the joints it was extended to). The reverse
pose08 swap carries no finding: the paper found it policy dependent (no change for B1, 2/7 → 4/10 for C2), so it
pre-specified no direction.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from handprior.report.evidence import Episodes, Evidence, hand_comparison, precondition_rate
from handprior.report.preconditions import base_reason, bias_rate, source_reason
from handprior.vocabulary import NO_CONDITION

SWAP_CONDITION = re.compile(r"^(?P<base>.+)\+swap\[(?P<joints>[^\]]+)\]<-(?P<source>.+)$")
"""A swap condition of ``poses swap``: base pose, swapped joints (short names), source pose."""


@dataclass(frozen=True)
class PaperRowSpec:
    """One pre-specified row: ``joints`` of ``source`` copied into ``base`` (``None``: any joints), tested on
    ``measure`` against the base pose's episodes, or with ``against`` against that row's condition (a control
    contrast: the intervention − the control). ``induces``: the row is to raise the bias at ``base`` (it comes
    from ``source``); else to lower it."""

    finding: str
    base: str
    source: str
    joints: tuple[str, ...] | None
    measure: str
    against: tuple[str, ...] | None = None
    induces: bool = False


_TD, _RS = "teleop_default", "right_sim"
_PAPER_MEASURE = "right_hand_left_target"
PAPER_ROWS = (
    PaperRowSpec("paper_swap_r3_r5", _TD, _RS, ("R3", "R5"), _PAPER_MEASURE),
    PaperRowSpec("paper_swap_r3", _TD, _RS, ("R3",), _PAPER_MEASURE),
    PaperRowSpec("paper_swap_control", _TD, _RS, ("R3", "R5"), _PAPER_MEASURE, against=("R0", "R6")),
    PaperRowSpec("paper_reverse_r3_r5", _RS, _TD, ("R3", "R5"), _PAPER_MEASURE, induces=True),
    PaperRowSpec("paper_reverse_control", _RS, _TD, ("R3", "R5"), _PAPER_MEASURE, against=("R0", "R6"),
                 induces=True),
    PaperRowSpec("paper_pose08_swap", "pose08", _TD, None, "left_hand_right_target"),
)
"""The paper's rows in its order (finding ids in :data:`handprior.report.verdicts.FINDINGS`)."""


def swap_conditions(conditions) -> dict[str, tuple[str, tuple[str, ...], str]]:
    """Condition name → (base, joints, source) for every swap condition among ``conditions``."""
    out = {}
    for name in sorted(set(conditions)):
        m = SWAP_CONDITION.match(name)
        if m:
            out[name] = (m["base"], tuple(m["joints"].split(",")), m["source"])
    return out


def _find(swaps: dict, base: str, source: str, joints: tuple[str, ...] | None) -> str | None:
    return next((c for c, (b, j, s) in swaps.items()
                 if (b, s) == (base, source) and (joints is None or set(j) == set(joints))), None)


def paper_row_evidence(e: Episodes) -> list[Evidence]:
    """One evidence per paper row and policy that ran it (the A-group's policies); for a row no policy ran, one
    not-testable evidence with the reason — when the runs hold any of the paper's rows at all."""
    swaps = swap_conditions(e.labels.condition.tolist())
    found = {row.finding: _find(swaps, row.base, row.source, row.joints) for row in PAPER_ROWS}
    if not any(found.values()):
        return []
    out = []
    for row in PAPER_ROWS:
        condition = found[row.finding]
        against = _find(swaps, row.base, row.source, row.against) if row.against else NO_CONDITION
        if condition is None or against is None:
            missing = row.joints if condition is None else row.against
            out.append(Evidence(row.finding, f"{row.base} ← {row.source}", [], _row_text(row), untestable=(
                f"not run: the runs hold no swap of {','.join(missing or ('any joints',))} from {row.source} into "
                f"{row.base}" + (" (`poses swap` extends a single joint it cannot swap alone, and the row that "
                                 "ran instead has its own finding)" if missing and len(missing) == 1 else ""))))
            continue
        ran = e.labels.condition == condition
        for policy in sorted(set(e.labels.policy[ran].tolist()) - e.outside):
            out.append(_row_evidence(e, row, policy, condition, against))
    return out


def _row_evidence(e: Episodes, row: PaperRowSpec, policy: str, condition: str, against: str) -> Evidence:
    arms = (NO_CONDITION, condition) if against == NO_CONDITION else (against, condition)
    if row.induces:  # the bias must be there at the pose it comes from, and have room where it goes
        origin = bias_rate(e.labels, e.chosen(policy, row.source), row.measure)
        why = base_reason(origin, row.source, " (no intervention)")
        room, where = precondition_rate(e, policy, row.base, None, row.measure, arms, None)
        why = why or source_reason(room, row.base, where)
    else:
        rate, where = precondition_rate(e, policy, row.base, None, row.measure, arms, None)
        why = base_reason(rate, row.base, where)
    ev = hand_comparison(e, row.finding, policy, row.base, against, condition, row.measure, None,
                         1 if row.induces else -1, why)
    return Evidence(ev.id, ev.subject, ev.tests, f"{_row_text(row)}: {ev.detail}", mde=ev.mde, untestable=why)


def _row_text(row: PaperRowSpec) -> str:
    joints = ",".join(row.joints) if row.joints else "the most divergent arm joints"
    text = f"{row.base} ← {row.source}, {joints}"
    return text + (f", against the control {','.join(row.against)}" if row.against else "")

