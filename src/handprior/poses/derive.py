"""Derivations of evaluation poses, as pure functions of poses and initial states.

The paper's "Initial-Pose Set and Evaluation Protocol": ``pose_mean`` is the joint-wise mean of pose01–08;
``zero`` the all-zero configuration; ``right_sim`` (``left_sim``) the joint-wise mean of the right-target
(left-target) first frames of the coupled dataset; ``teleop_default`` one right-target episode's first frame (the
one farthest from that mean in the right arm: the start from the teleoperation system's default posture);
``dataset_mean`` the mean first frame of the coupled dataset; ``left_real`` / ``right_real`` chosen first frames of
the real dataset; ``synthetic_unseen`` pose_mean's arm joints extrapolated along a principal direction of the
training initial states beyond the data range.

A "left-target" episode is one whose apple was on the left (``apple_location == "left"``). Feasibility is an
argument (``feasible(q)`` returns the reasons ``q`` cannot be a start pose, empty when it can), so this module never
needs the simulator. Every function returns a :class:`~handprior.poses.posefile.Pose` whose provenance names its
inputs and parameters (never a 28-number array). Values are radians, layout order.
"""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np

from handprior.errors import InputError
from handprior.embodiment import DOF, group_slice
from handprior.poses.initial_states import InitialStates
from handprior.poses.pca import fit_pca
from handprior.poses.posefile import Pose

Feasibility = Callable[[np.ndarray], list[str]]
"""``feasible(q)``: every reason the 28-D pose ``q`` cannot be a start pose (empty when it can)."""

ADJUSTMENT_STEP = 0.01
"""Resolution of the fraction by which an infeasible pose is moved towards a feasible one."""


def mean_pose(name: str, poses: Mapping[str, np.ndarray]) -> Pose:
    """The joint-wise mean of ``poses`` (``pose_mean`` of pose01–08)."""
    if not poses:
        raise InputError(f"{name}: no poses to average")
    values = np.mean([np.asarray(v, dtype=float) for v in poses.values()], axis=0)
    return Pose(name, values, {"method": "mean", "of": list(poses)})


def zero_pose(feasible: Feasibility, toward: np.ndarray, toward_name: str, name: str = "zero") -> Pose:
    """All joints at 0; if that is infeasible, the smallest move towards the feasible pose ``toward`` that is not.

    The move is along the straight line from zero to ``toward`` in joint space, in steps of
    :data:`ADJUSTMENT_STEP` of the way; provenance records the fraction and what was wrong at zero.
    """
    zero = np.zeros(DOF)
    problems = feasible(zero)
    if not problems:
        return Pose(name, zero, {"method": "zero", "adjusted": False})
    values, fraction = _first_feasible_on_line(zero, np.asarray(toward, dtype=float), feasible, name)
    provenance = {
        "method": "zero",
        "adjusted": True,
        "toward": toward_name,
        "fraction": fraction,
        "problems_at_zero": problems,
    }
    return Pose(name, values, provenance)


def initial_state_mean(name: str, states: InitialStates, location: str | None = None) -> Pose:
    """Joint-wise mean of the first frames of the episodes with the apple at ``location`` (all when ``None``).

    ``right_sim``: the coupled dataset's right-target episodes; ``dataset_mean``: all its episodes.
    """
    chosen = states if location is None else states.at_location(location)
    if not len(chosen):
        where = "episodes" if location is None else f"episodes with apple_location {location!r}"
        raise InputError(f"{name}: {states.name} has no {where}")
    provenance = {
        "method": "initial_state_mean",
        "dataset": states.name,
        "target": location or "all",
        "episodes": len(chosen),
    }
    return Pose(name, chosen.states.mean(axis=0), provenance)


def chosen_initial_state(name: str, states: InitialStates, location: str, position: int = 0) -> Pose:
    """The first frame of the ``position``-th episode (0-based, dataset order) with the apple at ``location``.

    The rule is fixed in advance (the paper does not say how its episode was picked): ``teleop_default`` is the first
    right-target episode of the coupled dataset, ``left_real`` / ``right_real`` the first left / right-target
    episodes of the real dataset.
    """
    chosen = states.at_location(location)
    if position >= len(chosen):
        raise InputError(
            f"{name}: {states.name} has {len(chosen)} episodes with apple_location {location!r}, "
            f"so there is no episode at position {position}"
        )
    ref = chosen.episodes[position]
    provenance = {
        "method": "initial_state",
        "dataset": states.name,
        "target": location,
        "rule": f"episode at position {position} among the {location}-target episodes, in dataset order",
        "episode": ref.as_json(),
    }
    return Pose(name, chosen.states[position].copy(), provenance)


def outlying_initial_state(name: str, states: InitialStates, location: str, side: str) -> Pose:
    """The first frame, among the episodes with the apple at ``location``, farthest from their mean in ``side``'s arm.

    Distance: Euclidean over the 7 arm joints of ``side`` (radians); ties go to the earlier episode. The paper's
    ``teleop_default`` is "an initial configuration selected from one right-target demonstration" whose right arm
    differs sharply from ``right_sim`` on two joints: among the coupled dataset's right-target starts, most lie near
    the nominal posture and some at the teleoperation system's default posture, and this rule picks one of the
    latter without naming it.
    """
    chosen = states.at_location(location)
    if not len(chosen):
        raise InputError(f"{name}: {states.name} has no episodes with apple_location {location!r}")
    arm = group_slice(side, "arm")
    distance = np.linalg.norm(chosen.states[:, arm] - chosen.states[:, arm].mean(axis=0), axis=1)
    position = int(np.argmax(distance))
    provenance = {
        "method": "initial_state",
        "dataset": states.name,
        "target": location,
        "rule": f"the {location}-target episode whose first frame is farthest from their mean in the {side} arm",
        "distance_rad": round(float(distance[position]), 6),
        "episode": chosen.episodes[position].as_json(),
    }
    return Pose(name, chosen.states[position].copy(), provenance)


def pca_extrapolation(
    name: str,
    base: Pose,
    training: InitialStates,
    feasible: Feasibility,
    component: int = 1,
    factor: float = 1.5,
) -> Pose:
    """``base``'s 14 arm joints moved along an arm-only principal direction of ``training`` beyond the data range.

    The target coordinate on the component is ``factor`` times the training state farthest from the training mean
    along it (sign included, so the result does not depend on the component's sign convention); the hands keep
    ``base``'s values. If the target is infeasible, the pose backs off towards ``base`` in steps of
    :data:`ADJUSTMENT_STEP` of the way until it is feasible; the factor reached is recorded. Backing off into the
    data range (factor ≤ 1) is an error: the pose would no longer be unseen.
    """
    fit = fit_pca(training.states, arms_only=True)
    coordinates = fit.project(training.states)[:, component - 1]
    extreme = float(coordinates[np.argmax(np.abs(coordinates))])
    start = float(fit.project(base.values)[component - 1])
    target = base.values + (factor * extreme - start) * fit.direction(component)
    values, fraction = _first_feasible_on_line(target, base.values, feasible, name)
    reached = (start + (1.0 - fraction) * (factor * extreme - start)) / extreme
    if reached <= 1.0:
        raise InputError(
            f"{name}: every extrapolation of {base.name} beyond the range of {training.name} along PC{component} "
            "is infeasible"
        )
    provenance = {
        "method": "pca_extrapolation",
        "base": base.name,
        "fit": training.name,
        "fit_episodes": len(training),
        "space": fit.space,
        "component": component,
        "factor": factor,
        "factor_reached": round(reached, 6),
        "backed_off": fraction > 0,
    }
    return Pose(name, values, provenance)


def _first_feasible_on_line(start: np.ndarray, end: np.ndarray, feasible: Feasibility, name: str):
    """The first feasible point of ``start + t (end - start)``, t = 0, step, 2 step, …, 1, and its t."""
    steps = int(round(1.0 / ADJUSTMENT_STEP))
    for i in range(steps + 1):
        t = i / steps
        q = start + t * (end - start)
        if not feasible(q):
            return q, t
    raise InputError(f"{name}: no feasible pose on the line towards the reference: {'; '.join(feasible(end))}")
