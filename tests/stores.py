"""Rollout stores written by hand in the documented format (docs/rollout_store.md), without handprior's writer, for
tests that run ``handprior report`` on a known truth.

:class:`HandWrittenStore` writes one episode at a time (its row and its steps). :func:`write_world` writes a whole
study from a :class:`StoreWorld`: policies on poses × apple left/center/right, main episodes (which are also the
probes' selection episodes), probes (a swap, its control and its reverse; the wrist masks) on fresh confirmation
indices, and the study.json naming them. The arm that attempts moves more than the idle one; the two arms' idle
and active motion differ a little (:data:`ARM_MOTION`), so per-episode H is bimodal with side-asymmetric modes, as
it is on any real pair of arms.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

DOF = 28
STEPS = 20
EPISODE_FIELDS = {
    "episode_id": pa.string(), "policy": pa.string(), "pose": pa.string(), "pose_values": pa.list_(pa.float64(), DOF),
    "apple_location": pa.string(), "condition": pa.string(), "full_observation": pa.bool_(),
    "episode_index": pa.int64(), "seed": pa.int64(), "apple_position": pa.list_(pa.float64(), 3),
    "success": pa.bool_(), "stage": pa.string(), "hand": pa.string(), "wrong_hand": pa.bool_(),
    "bimanual_indecision": pa.bool_(), "status": pa.string(), "error": pa.string(), "n_steps": pa.int64(),
    "control_hz": pa.float64(), "wall_time_s": pa.float64(), "policy_time_s": pa.float64(), "hand_mode": pa.string(),
}
ARM_MOTION = {"left": (1.0, 10.0), "right": (1.1, 10.0)}
"""(idle, active) scale of each arm's action deltas: the right arm's idle motion is a little larger."""
LEFT_ARM, RIGHT_ARM = slice(0, 7), slice(7, 14)


class HandWrittenStore:
    """Writes episodes and steps as the documented parquet tables, without handprior's writer."""

    def __init__(self, root: Path, rng: np.random.Generator):
        self.root, self.rng = root, rng
        for sub in ("episodes", "steps"):
            (root / sub).mkdir(parents=True, exist_ok=True)
        (root / "manifest.json").write_text(json.dumps({"schema": "hand-written", "seed": 0}))

    def episode(self, policy: str, pose: str, condition: str, location: str, k: int, success: bool, hand: str,
                hand_mode: str | None = None, active: str | None = None):
        """One episode; ``hand_mode``: its early hand mode (``None``: unknown, as in a store written before it was
        recorded); ``active``: the arm that moves more (default: ``hand``), so H can lean without the hand."""
        active = hand if active is None else active
        episode_id = f"{policy}_{pose}_{condition}_{location}_{k:03d}".replace("+", "-")
        q = self.rng.normal(size=(STEPS, DOF)).astype(np.float32)
        delta = self.rng.normal(size=(STEPS, DOF)).astype(np.float32)
        for side, arm in (("left", LEFT_ARM), ("right", RIGHT_ARM)):
            delta[:, arm] *= ARM_MOTION[side][1] if active == side else ARM_MOTION[side][0]
        row = {"episode_id": episode_id, "policy": policy, "pose": pose, "pose_values": [0.0] * DOF,
               "apple_location": location, "condition": condition,
               "full_observation": not condition.startswith("wrist_mask"), "episode_index": k, "seed": k,
               "apple_position": [0.5, 0.0, 0.8], "success": success, "stage": "done" if success else "reach",
               "hand": hand, "wrong_hand": hand != location and location != "center", "bimanual_indecision": False,
               "status": "ok", "error": "", "n_steps": STEPS, "control_hz": 20.0, "wall_time_s": 1.0,
               "policy_time_s": 0.1, "hand_mode": hand_mode}
        schema = pa.schema(list(EPISODE_FIELDS.items()))
        pq.write_table(pa.Table.from_pylist([row], schema=schema), self.root / "episodes" / f"{episode_id}.parquet")
        steps = pa.table({"t": pa.array(np.arange(STEPS, dtype=np.int32)),
                          "q": pa.FixedSizeListArray.from_arrays(pa.array(q.ravel()), DOF),
                          "a": pa.FixedSizeListArray.from_arrays(pa.array((q + delta).ravel()), DOF)})
        pq.write_table(steps, self.root / "steps" / f"{episode_id}.parquet")


RightRate = Callable[[str, str, str, str], float]
"""(policy, pose, condition, apple location) → probability that the right hand attempts."""


def apple_side(rate: float) -> RightRate:
    """The apple-side hand with probability ``rate`` on both sides (center: either, ½), whatever else."""
    return lambda policy, pose, condition, location: {"left": 1 - rate, "right": rate}.get(location, 0.5)


@dataclass
class StoreWorld:
    """The truth of a hand-written study. ``right(policy, pose, condition, location)``: the right hand's
    probability; ``success(policy, pose, condition)``: success probability. The swap probes run for
    ``swap_policies`` at ``base`` (swap, control) and at ``source`` (reverse); the masks for the same policies at
    ``base``."""

    policies: tuple[str, ...] = ("A", "B", "C")
    poses: tuple[str, ...] = ("pose01", "pose02", "teleop_default", "right_sim")
    right: RightRate = field(default_factory=lambda: apple_side(0.8))
    success: Callable[[str, str, str], float] = lambda policy, pose, condition: 0.5
    main: int = 10
    confirmation: int = 20
    swap_policies: tuple[str, ...] = ("C",)
    base: str = "pose02"
    source: str = "right_sim"
    seeds: int = 1
    """Independently trained checkpoints per policy (recipe): ``<policy>@seed<s>``, named in study.json ``seeds``
    (1: each policy is one checkpoint, and no ``seeds`` key); the swaps and masks run on each policy's first."""
    checkpoint_sd: float = 0.0
    """SD of each checkpoint's success offset (a training draw's random effect, drawn once per checkpoint)."""


def write_world(root: Path, world: StoreWorld, rng: np.random.Generator) -> tuple[Path, Path]:
    """A store and its study.json under ``root``; returns (run dir, study path). Diversification compares the
    first policy with the second, wrist the second with the third."""
    store = HandWrittenStore(root / "run", rng)

    def run(policy: str, pose: str, condition: str, locations, indices) -> None:
        for location in locations:
            for k in indices:
                hand = "right" if rng.random() < world.right(policy.split("@")[0], pose, condition, location) else "left"
                success = bool(rng.random() < world.success(policy, pose, condition))
                store.episode(policy, pose, condition, location, k, success, hand)

    checkpoints = {p: [f"{p}@seed{s}" for s in range(world.seeds)] if world.seeds > 1 else [p]
                   for p in world.policies}
    offset = {c: rng.normal(0, world.checkpoint_sd) if world.checkpoint_sd else 0.0
              for members in checkpoints.values() for c in members}
    truth = world.success

    def success(policy: str, pose: str, condition: str) -> float:
        recipe = policy.split("@")[0]
        return float(np.clip(truth(recipe, pose, condition) + offset.get(policy, 0.0), 0.0, 1.0))

    world = replace(world, success=success)
    main, confirmation = range(world.main), range(world.main, world.main + world.confirmation)
    for policy in world.policies:
        for checkpoint in checkpoints[policy]:
            for pose in world.poses:
                run(checkpoint, pose, "none", ("left", "center", "right"), main)
    swap, control, reverse = f"{world.base}+swap", f"{world.base}+control", f"{world.source}+swap"
    for policy in (checkpoints[p][0] for p in world.swap_policies):
        for condition in ("none", swap, control, "wrist_mask_both", "wrist_mask_left", "wrist_mask_right"):
            run(policy, world.base, condition, ("left", "right"), confirmation)
        for condition in ("none", reverse):
            run(policy, world.source, condition, ("left", "right"), confirmation)
    ranges = {"selection_episodes": [0, world.main], "confirmation_episodes": [world.main, confirmation.stop]}
    a, b, c = world.policies[:3]
    study = {"title": "hand-written", "main_episodes": [0, world.main],
             "diversification": {"before": [a], "after": [b]}, "wrist": {"before": [b], "after": [c]},
             "swap": {"base": world.base, "source": world.source, "intervention": swap, "control": control,
                      "reverse": reverse, **ranges},
             "wrist_masks": ranges, **({"seeds": checkpoints} if world.seeds > 1 else {})}
    path = root / "study.json"
    path.write_text(json.dumps(study))
    return root / "run", path


def report(run: Path, study: Path, out: Path) -> dict:
    """``handprior report`` on the store; its report.json."""
    from typer.testing import CliRunner

    from handprior.cli import _register, app

    _register()
    result = CliRunner().invoke(app, ["report", str(run), "--study", str(study), "--out", str(out), "--window",
                                      str(STEPS)])
    assert result.exit_code == 0, result.output
    return json.loads(out.with_suffix(".json").read_text())


def findings_by_id(report_json: dict) -> dict[str, list[dict]]:
    by_id: dict[str, list[dict]] = {}
    for f in report_json["sections"]["findings"]["findings"]:
        by_id.setdefault(f["id"], []).append(f)
    return by_id
