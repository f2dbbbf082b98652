"""Joint-swap counterfactuals: a base pose with selected joints copied from a source pose.

The paper's joint-level intervention ("Joint-level intervention"): rank the joints of one arm by the absolute
difference |A − B| between base A and source B (radians); the intervention copies the k most divergent joints of
B into A; the control copies the k least divergent (among the joints that differ at all, so the control does
perturb the pose); the reverse direction copies the same joints of A into B. If a result is infeasible, the set
of joints is extended by the next most divergent arm joints — of either arm — until every requested direction is
feasible (the paper's pose08 ↔ teleop_default swap needed R3, R5, L0 and L6); a control is extended by the next
least divergent ones. Joints are named as in the paper, zero-based within a group: ``R3`` is
``right_elbow_joint``.

A result is named ``<base>+swap[R3,R5]<-<source>``; its provenance is
``{"method": "swap", "base", "source", "joints", "control", "extended"}``, so an evaluation can treat it as a
condition of its base pose.

The intervention (which joints, the control, the extension until feasible, the name and provenance) lives here
beside the wrist masks; the arithmetic it uses — per-joint divergence, ranking, copying joints — is pose maths
in :mod:`handprior.poses.divergence`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from handprior.errors import InputError
from handprior.embodiment import ARM_INDICES, group_indices, short_name
from handprior.poses.divergence import most_divergent_arm, ranked, swapped
from handprior.poses.posefile import Pose
from handprior.vocabulary import SIDES, Side

Feasibility = Callable[[np.ndarray], list[str]]


@dataclass(frozen=True)
class SwapPlan:
    """Which joints a swap copies (28-D indices, ascending) and why.

    Attributes:
        joints: the swapped joints.
        requested: the joints chosen before any extension (the top or bottom k, or the ones named).
        control: the plan swaps the least divergent joints.
        extended: joints were added because a swapped pose was infeasible.
    """

    joints: tuple[int, ...]
    requested: tuple[int, ...]
    control: bool
    extended: bool

    @property
    def short_names(self) -> list[str]:
        return [short_name(i) for i in self.joints]


def plan_swap(
    a: np.ndarray,
    b: np.ndarray,
    k: int = 2,
    joints: Sequence[int] | None = None,
    control: bool = False,
    feasible: Feasibility | None = None,
    both_directions: bool = False,
) -> SwapPlan:
    """Choose the joints to swap between base ``a`` and source ``b``.

    Args:
        k: how many joints (ignored for the intervention when ``joints`` is given).
        joints: the intervention's joints (28-D indices); default: the k most divergent joints of the arm with the
            largest total divergence. The control then takes as many of that arm's least divergent other joints.
        control: plan the control swap instead of the intervention.
        feasible: when given, extend the joints until every swapped pose is feasible.
        both_directions: feasibility must hold for a ← b and for b ← a.
    """
    if joints is not None:
        requested = [int(j) for j in dict.fromkeys(joints)]
        side: Side = max(SIDES, key=lambda s: sum(j in group_indices(s, "arm") for j in requested))
        k = len(requested)
    else:
        if k < 1:
            raise InputError(f"k must be at least 1, got {k}")
        side = most_divergent_arm(a, b)
        requested = ranked(a, b, group_indices(side, "arm"))[:k]
    if control:
        requested = [j for j in ranked(a, b, group_indices(side, "arm"), descending=False) if j not in requested][:k]
    if not requested:
        raise InputError("the two poses do not differ on any joint that could be swapped")

    chosen = list(requested)
    # Extension order: the remaining arm joints of both arms, most divergent first (least divergent for a control).
    candidates = [j for j in ranked(a, b, ARM_INDICES, descending=not control) if j not in chosen]
    while feasible is not None and _problems(a, b, chosen, feasible, both_directions):
        if not candidates:
            raise InputError(
                "no feasible swap: even with every differing arm joint swapped — "
                + "; ".join(_problems(a, b, chosen, feasible, both_directions))
            )
        chosen.append(candidates.pop(0))
    # Index order, so that the same joints always give the same name.
    return SwapPlan(tuple(sorted(chosen)), tuple(sorted(requested)), control, extended=len(chosen) > len(requested))


def swap_name(base: str, source: str, joints: Sequence[int]) -> str:
    """``teleop_default+swap[R3,R5]<-right_sim``."""
    return f"{base}+swap[{','.join(short_name(j) for j in joints)}]<-{source}"


def swap_poses(
    base: Pose,
    source: Pose,
    k: int = 2,
    joints: Sequence[int] | None = None,
    control: bool = False,
    both_directions: bool = False,
    feasible: Feasibility | None = None,
) -> list[Pose]:
    """The intervention (and, with ``control``, the control) swap poses, base ← source and optionally the reverse.

    Order: intervention base ← source, [intervention source ← base], [control base ← source, [control reverse]].
    """
    plans = [plan_swap(base.values, source.values, k, joints, False, feasible, both_directions)]
    if control:
        plans.append(plan_swap(base.values, source.values, k, joints, True, feasible, both_directions))
    directions = [(base, source), (source, base)] if both_directions else [(base, source)]
    out = []
    for plan in plans:
        for into, donor in directions:
            provenance = {
                "method": "swap",
                "base": into.name,
                "source": donor.name,
                "joints": plan.short_names,
                "control": plan.control,
                "extended": plan.extended,
            }
            if plan.extended:
                provenance["requested"] = [short_name(j) for j in plan.requested]
            values = swapped(into.values, donor.values, plan.joints)
            out.append(Pose(swap_name(into.name, donor.name, plan.joints), values, provenance))
    return out


def swap_conditions_on(poses: Iterable[Pose], base: str) -> dict[str, str]:
    """``{"intervention": name, "control": name}`` of the swaps among ``poses`` (as :func:`swap_poses` wrote them)
    whose base pose is ``base``; a kind that is not there is left out."""
    names = {}
    for pose in poses:
        if pose.provenance.get("method") == "swap" and pose.provenance.get("base") == base:
            names["control" if pose.provenance.get("control") else "intervention"] = pose.name
    return names


def _problems(a, b, joints, feasible: Feasibility, both_directions: bool) -> list[str]:
    problems = [f"base←source: {p}" for p in feasible(swapped(a, b, joints))]
    if both_directions:
        problems += [f"source←base: {p}" for p in feasible(swapped(b, a, joints))]
    return problems
