"""Rollout stores of the documented format (docs/rollout_store.md) written with pyarrow alone, with planted effects.

Each (policy, pose) cell has a success probability, a right-hand bias (the share of episodes whose first hand is
the right one whatever the apple side; the others take the apple's side) and the stage a failure stops at. The
attempting arm moves 1.2-4 times as much as the other (a factor per episode), so HandPriorScore follows it.
Outcomes come from a seeded generator keyed by the episode, so two stores written with the same plan share every
episode that their cells share (the pairs of a before/after comparison).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from stores import EPISODE_FIELDS  # the documented episodes table, spelled once for the tests

DOF = 28
N_STEPS = 24


@dataclass(frozen=True)
class CellPlan:
    success: float = 0.7
    right_bias: float = 0.0
    """Share of episodes whose first hand is the right one whatever the apple side."""
    failure_stage: str = "transport"


@dataclass
class StorePlan:
    """What one store holds: ``cells[(policy, pose)]`` for the full observation, optional extra conditions
    ``conditions[(policy, pose, condition)]`` (a pose intervention's cells, named ``<pose>+<name>``)."""

    cells: dict[tuple[str, str], CellPlan]
    episodes: int = 20
    locations: tuple[str, ...] = ("left", "center", "right")
    conditions: dict[tuple[str, str, str], CellPlan] = field(default_factory=dict)
    seed: int = 0


def _rng(seed: int, *key) -> np.random.Generator:
    digest = hashlib.sha256(json.dumps([seed, *key]).encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def write_store(root: Path, plan: StorePlan) -> Path:
    """Write ``root`` (a RUN_DIR) from ``plan``; returns ``root``."""
    for sub in ("episodes", "steps"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    poses = list(dict.fromkeys(pose for _, pose in plan.cells))
    interventions = {condition: {"base": pose, "values": [0.0] * DOF} for _, pose, condition in plan.conditions
                     if not condition.startswith("wrist_mask_")}
    policies = list(dict.fromkeys(policy for policy, _ in plan.cells))
    manifest = {"schema": "synthetic", "seed": plan.seed, "poses": {pose: [0.0] * DOF for pose in poses},
                "interventions": interventions, "policies": {p: {"spec": f"synthetic:{p}"} for p in policies},
                "episodes": plan.episodes, "locations": list(plan.locations)}
    (root / "manifest.json").write_text(json.dumps(manifest))
    units = [((policy, pose, "none"), cell) for (policy, pose), cell in plan.cells.items()]
    units += list(plan.conditions.items())
    for (policy, pose, condition), cell in units:
        for location in plan.locations:
            for k in range(plan.episodes):
                _episode(root, plan.seed, policy, pose, condition, location, k, cell)
    return root


def _episode(root: Path, seed: int, policy: str, pose: str, condition: str, location: str, k: int,
             cell: CellPlan) -> None:
    # Outcomes are drawn from uniforms keyed by (pose, condition, location, k) only, so a policy that differs from
    # another by its probabilities alone shares every other episode's draw (pairs agree where the plans agree). The
    # steps are keyed without the location and mirrored between the arms, so a left-hand episode is the mirror of
    # the right-hand one of the same index: without a planted bias, H_prior is 0 up to the σ pooling.
    u = _rng(seed, pose, condition, location, k).random(2)
    noise = _rng(seed, policy, pose, condition, k)
    success = bool(u[0] < cell.success)
    if u[1] < cell.right_bias:
        hand = "right"
    elif location == "center":
        hand = "right" if k % 2 else "left"
    else:
        hand = location
    episode_id = f"{policy}_{pose}_{condition}_{location}_{k:03d}".replace("+", "-")
    q = noise.normal(size=(N_STEPS, DOF)).astype(np.float32)
    delta = noise.normal(size=(N_STEPS, DOF)).astype(np.float32)
    delta[:, 7:14] *= noise.uniform(1.2, 4.0)  # the attempting arm moves more, by an episode's own factor
    if hand == "left":
        for x in (q, delta):  # left arm, right arm, left hand, right hand: each side's joints to the other
            x[:] = x[:, np.r_[7:14, 0:7, 21:28, 14:21]]
    row = {"episode_id": episode_id, "policy": policy, "pose": pose, "pose_values": [0.0] * DOF,
           "apple_location": location, "condition": condition,
           "full_observation": not condition.startswith("wrist_mask"), "episode_index": k, "seed": k,
           "apple_position": [0.5, 0.0, 0.8], "success": success, "stage": "done" if success else cell.failure_stage,
           "hand": hand, "wrong_hand": hand != location and location != "center", "bimanual_indecision": False,
           "status": "ok", "error": "", "n_steps": N_STEPS, "control_hz": 20.0, "wall_time_s": 1.0,
           "policy_time_s": 0.1}
    schema = pa.schema(list(EPISODE_FIELDS.items()))
    pq.write_table(pa.Table.from_pylist([row], schema=schema), root / "episodes" / f"{episode_id}.parquet")
    steps = pa.table({"t": pa.array(np.arange(N_STEPS, dtype=np.int32)),
                      "q": pa.FixedSizeListArray.from_arrays(pa.array(q.ravel()), DOF),
                      "a": pa.FixedSizeListArray.from_arrays(pa.array((q + delta).ravel()), DOF)})
    pq.write_table(steps, root / "steps" / f"{episode_id}.parquet")


POSES = ("pose01", "pose02", "pose03", "teleop_default", "right_real")


def several_policies_plan(episodes: int = 12) -> StorePlan:
    """Four policies on five poses: A1 weak (before), A2 strong, A2 fails at ``right_real`` with a right-hand bias
    at teleop_default, B1 ordinary; a swap and its control of A2 at teleop_default."""
    cells = {}
    for policy, base in (("A1", 0.2), ("A2", 0.8), ("B1", 0.6), ("B2", 0.6)):
        for pose in POSES:
            cells[(policy, pose)] = CellPlan(success=base)
    cells[("A2", "right_real")] = CellPlan(success=0.1, failure_stage="reach")
    cells[("A2", "teleop_default")] = CellPlan(success=0.8, right_bias=0.9)
    conditions = {("A2", "teleop_default", "teleop_default+swap"): CellPlan(success=0.8),
                  ("A2", "teleop_default", "teleop_default+control"): CellPlan(success=0.8, right_bias=0.9),
                  **{("B1", "pose01", f"wrist_mask_{mask}"): CellPlan(success=0.3) for mask in ("left", "right", "both")}}
    return StorePlan(cells, episodes=episodes, conditions=conditions)


def several_policies_study() -> dict:
    return {"title": "synthetic study", "diversification": {"before": ["A1"], "after": ["A2"]},
            "augmentation": {"pose": "right_real", "before": "B1", "after": "B2"},
            "swap": {"policy": "A2", "base": "teleop_default", "source": "pose01",
                     "intervention": "teleop_default+swap", "control": "teleop_default+control"},
            "composition": {"configurations": {"A1": "A1", "A2": "A2", "B1": "B1", "B2": "B2"}}}
