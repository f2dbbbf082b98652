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
    collect: Callable, root: Path | None = None, workers: int = 1, on_part: Callable[[str], None] | None = None
) -> DerivationInputs:
    """Collect the built-in designs at their derivation sizes (no cameras) and read their first frames.

    Args:
        collect: ``handprior.evaluation.collect.collect_dataset`` (an argument: the runner is downstream of poses).
        root: where the datasets go (default: a temporary directory, removed afterwards).
        workers: collect's worker processes.
        on_part: called with each part's directory before it is collected (progress messages).
    """
    if root is None:
        with tempfile.TemporaryDirectory(prefix="handprior-poses-") as tmp:
            return collect_builtin_inputs(collect, Path(tmp), workers, on_part)
    states = {}
    for role, design in BUILTIN_ROLE_DESIGNS.items():
        for config in design.collect_configs(root, size="derivation", cameras="none", workers=workers):
            if on_part is not None:
                on_part(str(config.out))
            collect(config)
        states[role] = builtin_states(design, root)
    return DerivationInputs(**states)


def inputs_from_datasets(roles: Mapping[str, list[Path]], fallback: DerivationInputs) -> DerivationInputs:
    """Initial states of the user's datasets per role; roles not given keep ``fallback``'s (the built-in ones)."""
    unknown = set(roles) - set(ROLES)
    if unknown:
        raise ValueError(f"unknown dataset role(s) {', '.join(sorted(unknown))}: use {', '.join(ROLES)}")
    read = {role: read_initial_states(dirs) for role, dirs in roles.items()}
    return replace(fallback, **read)
