"""Closed-loop validation of an open-loop sensitivity ranking: single-joint swaps of its top and bottom joints.

At the base pose of a sensitivity result, each of the ``k`` highest- and ``k`` lowest-ranked joints (by |∂H/∂q_j|,
among the joints whose value differs between the base and the source pose) is swapped alone: the base pose with
that one joint taken from the source pose (:func:`handprior.interventions.pose_swap.swap_poses`, never extended — an
infeasible single-joint swap is refused with its reason). Each swap's linearised prediction is ∂X/∂q_j · Δq_j with
Δq_j = source_j − base_j, for X = H and H_prior. The swaps go to ``handprior eval --interventions``; the report
compares the predictions with the measured closed-loop changes.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from handprior.errors import InputError
from handprior.embodiment import JOINT_NAMES, short_name
from handprior.poses.posefile import Pose, PoseSet
from handprior.sensitivity.openloop import SensitivityResult
from handprior.interventions.pose_swap import swap_poses
from handprior.poses.divergence import SAME, divergence

DEFAULT_K = 3


def validation_swaps(result: SensitivityResult, base: Pose, source: Pose, problems: Callable[[object], list[str]],
                     k: int = DEFAULT_K) -> tuple[PoseSet, list[dict]]:
    """The swap poses (with the base and source, as ``poses swap`` writes them) and one row per chosen joint:
    ``joint``, ``short``, ``rank`` (1 = largest |∂H/∂q_j|), ``group`` (top / bottom), ``condition`` (the swap's
    name), ``delta_q`` (rad), ``predicted_dH``, ``predicted_dH_prior`` and ``refused`` (a reason, or absent)."""
    d = divergence(base.values, source.values)
    ranked = [(rank, js) for rank, js in enumerate(result.ranked(), 1)
              if math.isfinite(js.derivative.get("h", math.nan)) and d[js.joint] > SAME]
    if len(ranked) < 2 * k:
        raise InputError(f"{base.name} and {source.name} differ on only {len(ranked)} ranked joints with a derivative; "
                         f"the validation needs {2 * k} (use a smaller k or another source)")
    chosen = [("top", r) for r in ranked[:k]] + [("bottom", r) for r in ranked[-k:]]
    poses, rows = PoseSet([base, source]), []
    for group, (rank, js) in chosen:
        swap = swap_poses(base, source, joints=[js.joint])[0]
        delta_q = float(source.values[js.joint] - base.values[js.joint])
        row = {"joint": JOINT_NAMES[js.joint], "short": short_name(js.joint), "rank": rank, "group": group,
               "condition": swap.name, "delta_q": delta_q,
               "predicted_dH": js.derivative["h"] * delta_q,
               "predicted_dH_prior": _times(js.derivative.get("h_prior"), delta_q)}
        why = problems(swap.values)
        if why:
            row["refused"] = "; ".join(why)
        else:
            poses.add(swap)
        rows.append(row)
    return poses, rows


def _times(x: float | None, y: float) -> float | None:
    return None if x is None or not math.isfinite(x) else x * y
