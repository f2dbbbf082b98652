"""The default 17-pose evaluation set: shipped as package data, and how it is derived again.

The set (the paper's 17 poses): pose01–08, pose_mean, zero, left_sim, right_sim, teleop_default, dataset_mean,
left_real, right_real, synthetic_unseen. It is a pure function (:func:`derive_default_set`) of three
:class:`~handprior.poses.initial_states.InitialStates` roles:

``coupled``   the coupled two-pose dataset → left_sim, right_sim (means of the left / right-target first frames),
              teleop_default (the right-target first frame farthest from right_sim in the right arm: a start
              from the teleoperation system's default posture), dataset_mean (mean of all first frames, the
              paper's sim-neutral candidate);
``real``      the (stand-in) real dataset → left_real / right_real (first left / right-target episodes);
``training``  the diversified training dataset → the arm-only PCA along whose first component synthetic_unseen
              extrapolates pose_mean (1.5 × the farthest training state).

``default_poses.json`` is the set derived from the built-in designs of :mod:`handprior.poses.builtin_datasets` at
their derivation sizes (collected with fixed seeds and no cameras; the coupled design's derivation size is its full
size, so its poses are those of the dataset the demo trains on); ``default_initial_states.json`` holds those
first frames, so the shipped set can be re-derived without the simulator's rollouts.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from handprior.errors import InputError
from handprior.embodiment import DEFAULT_POSE, group_indices, short_name
from handprior.poses import derive
from handprior.poses.builtin_datasets import COUPLED, DIVERSIFIED, REAL, DemonstrationDesign
from handprior.poses.diversified import DIVERSIFIED as DIVERSIFIED_POSES
from handprior.poses.initial_states import InitialStates, load_initial_states, read_initial_states
from handprior.poses.posefile import Pose, PoseSet, load_pose_set

SHIPPED_FILE = "default_poses.json"
DEFAULT_POSE_NAMES = (
    *DIVERSIFIED_POSES,
    "pose_mean",
    "zero",
    "left_sim",
    "right_sim",
    "teleop_default",
    "dataset_mean",
    "left_real",
    "right_real",
    "synthetic_unseen",
)
"""The 17 poses, in the order the set lists them."""
ROLES = ("coupled", "real", "training")
REAL_EPISODE = 0
"""left_real / right_real are the first frames of the left / right-target episodes at this position."""
SYNTHETIC_FACTOR = 1.5
"""synthetic_unseen sits at this multiple of the farthest training state along PC1."""
BUILTIN_ROLE_DESIGNS: dict[str, DemonstrationDesign] = {"coupled": COUPLED, "real": REAL, "training": DIVERSIFIED}
REDERIVATION_TOLERANCE_RAD = 1e-9
"""How far a re-derived joint value may lie from the shipped one and still count as the same derivation.

synthetic_unseen goes through an SVD, whose last bits depend on the BLAS kernels the CPU gets (an AVX2-only CPU
gives -0.024683561754723318 where the shipped set, derived with AVX-512, has -0.02468356175472397: 6e-16 rad).
1e-9 rad is six orders of magnitude above that noise and far below anything a derivation change moves (a
different episode, factor or PC moves a joint by 1e-3 rad or more; ``ADJUSTMENT_STEP`` is 1 % of the way) and
below the float32 spacing (1.2e-7 at 1 rad) in which datasets and policies see a pose."""


@dataclass(frozen=True)
class DerivationInputs:
    """The initial states each role of :func:`derive_default_set` reads (see the module docstring)."""

    coupled: InitialStates
    real: InitialStates
    training: InitialStates

    def as_roles(self) -> dict[str, InitialStates]:
        return {role: getattr(self, role) for role in ROLES}


def derive_default_set(inputs: DerivationInputs, feasible: derive.Feasibility) -> PoseSet:
    """The 17-pose set from the three roles' initial states; ``feasible(q)`` lists why ``q`` is infeasible."""
    diversified = [
        Pose(name, values.copy(), {"method": "diversified", "description": description})
        for name, (values, description) in DIVERSIFIED_POSES.items()
    ]
    pose_mean = derive.mean_pose("pose_mean", {p.name: p.values for p in diversified})
    coupled, real = inputs.coupled, inputs.real
    return PoseSet(
        [
            *diversified,
            pose_mean,
            derive.zero_pose(feasible, toward=DEFAULT_POSE, toward_name="default"),
            derive.initial_state_mean("left_sim", coupled, "left"),
            derive.initial_state_mean("right_sim", coupled, "right"),
            derive.outlying_initial_state("teleop_default", coupled, "right", "right"),
            derive.initial_state_mean("dataset_mean", coupled),
            derive.chosen_initial_state("left_real", real, "left", REAL_EPISODE),
            derive.chosen_initial_state("right_real", real, "right", REAL_EPISODE),
            derive.pca_extrapolation("synthetic_unseen", pose_mean, inputs.training, feasible, 1, SYNTHETIC_FACTOR),
        ]
    )


def teleop_contrast(poses: PoseSet) -> dict[str, float]:
    """|teleop_default − right_sim| per right-arm joint (``R0`` … ``R6``, radians): the paper's 1.269 / 1.389 on
    R3 / R5 and < 0.39 elsewhere are what the joint swap is built on."""
    diff = np.abs(poses["teleop_default"].values - poses["right_sim"].values)
    return {short_name(j): float(diff[j]) for j in group_indices("right", "arm")}


def shipped_default_set() -> PoseSet:
    """The default set shipped with the package (validated against the schema; no simulator needed)."""
    with resources.as_file(resources.files("handprior.poses").joinpath(SHIPPED_FILE)) as path:
        return load_pose_set(path)


def differences_from_shipped(poses: PoseSet) -> list[str]:
    """What tells ``poses`` apart from the shipped set (:meth:`PoseSet.differences` at
    :data:`REDERIVATION_TOLERANCE_RAD`); empty for a faithful re-derivation on any CPU."""
    return shipped_default_set().differences(poses, REDERIVATION_TOLERANCE_RAD)


def compare_with_shipped(poses: PoseSet) -> str:
    """``poses build --regenerate``'s verdict: "identical to the shipped default set within 1e-09 rad", or
    "differs from the shipped default set (…)" followed by one line per difference."""
    within = f"within {REDERIVATION_TOLERANCE_RAD:g} rad"
    found = differences_from_shipped(poses)
    if not found:
        return f"identical to the shipped default set {within}"
    return "\n".join([f"differs from the shipped default set ({within}):", *found])


def shipped_inputs() -> DerivationInputs:
    """The built-in first frames the shipped set was derived from."""
    roles = load_initial_states()
    return DerivationInputs(**{role: roles[role] for role in ROLES})


def builtin_states(design: DemonstrationDesign, root: Path) -> InitialStates:
    """First frames of a built-in design collected under ``root`` (see :meth:`DemonstrationDesign.part_dirs`)."""
    dirs = design.part_dirs(root)
    return read_initial_states(
        list(dirs.values()), name=f"builtin:{design.name}", labels=[f"builtin:{design.name}/{p}" for p in dirs]
    )


def collect_builtin_inputs(
    collect: Callable[[DemonstrationDesign, Path], None], root: Path | None = None
) -> DerivationInputs:
    """Collect the built-in designs at their derivation sizes (no cameras) and read their first frames.

    Args:
        collect: collects a design's parts at their derivation size under a root directory
            (:func:`handprior.designs.collect.collect_configs` run by the collection runner; an argument, because
            the runner is downstream of poses).
        root: where the datasets go (default: a temporary directory, removed afterwards).
    """
    if root is None:
        with tempfile.TemporaryDirectory(prefix="handprior-poses-") as tmp:
            return collect_builtin_inputs(collect, Path(tmp))
    states = {}
    for role, design in BUILTIN_ROLE_DESIGNS.items():
        collect(design, root)
        states[role] = builtin_states(design, root)
    return DerivationInputs(**states)


def inputs_from_datasets(roles: Mapping[str, list[Path]], fallback: DerivationInputs) -> DerivationInputs:
    """Initial states of the user's datasets per role; roles not given keep ``fallback``'s (the built-in ones)."""
    unknown = set(roles) - set(ROLES)
    if unknown:
        raise InputError(f"unknown dataset role(s) {', '.join(sorted(unknown))}: use {', '.join(ROLES)}")
    read = {role: read_initial_states(dirs) for role, dirs in roles.items()}
    return replace(fallback, **read)
