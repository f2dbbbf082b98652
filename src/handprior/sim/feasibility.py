"""Is a 28-D start pose usable? Joint limits, self-collision, and clearance from table, plate, floor and apple."""

from __future__ import annotations

import mujoco
import numpy as np

from handprior.errors import HandpriorError
from handprior.embodiment import DOF, Embodiment, embodiment_from_model
from handprior.sim.scene import SceneIndex, apple_position


class InfeasiblePoseError(HandpriorError, ValueError):
    """A start pose outside the joint limits, in self-collision, or touching the scene."""


def _body_name(model, geom: int) -> str:
    return model.body(model.geom_bodyid[geom]).name


def pose_problems(
    model,
    index: SceneIndex,
    q: np.ndarray,
    apple_location: str | None = None,
    embodiment: Embodiment | None = None,
    task=None,
) -> list[str]:
    """Every reason ``q`` cannot be a start pose (empty when it can).

    Args:
        model: the compiled scene.
        index: its :class:`SceneIndex`.
        q: the pose, 28 joint positions in radians, layout order.
        apple_location: also refuse a pose that touches the apple placed (without jitter) at this location.
        embodiment: limits to check against (read from ``model`` when omitted).
        task: the :class:`~handprior.sim.tasks.base.Task` whose object is placed at ``apple_location``
            (``model`` must be its scene); PickApple's apple when omitted.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (DOF,):
        return [f"a pose has {DOF} values, got {q.size}"]
    if not np.all(np.isfinite(q)):
        return ["the pose holds a non-finite value (NaN or inf)"]
    problems = (embodiment or embodiment_from_model(model)).limit_violations(q)
    if problems:
        return problems

    data = mujoco.MjData(model)
    data.qpos[index.qpos] = q
    apple = index.apple_qpos.start
    far_away = np.array([0.0, 3.0, 0.5])
    if apple_location is None:
        data.qpos[apple : apple + 3] = far_away
    else:
        data.qpos[apple : apple + 3] = (task.object_position if task else apple_position)(apple_location)
    data.qpos[apple + 3 : apple + 7] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(model, data)

    scene = {index.table_geom: "table", index.plate_geom: "plate", index.floor_geom: "floor", index.apple_geom: "apple"}
    seen: set[tuple[str, str]] = set()
    for contact in data.contact[: data.ncon]:
        g1, g2 = int(contact.geom1), int(contact.geom2)
        if contact.dist > 0:
            continue  # within margin but not touching
        r1, r2 = g1 in index.robot_geoms, g2 in index.robot_geoms
        if r1 and r2:
            pair = tuple(sorted((_body_name(model, g1), _body_name(model, g2))))
            kind = "self-collision"
        elif r1 or r2:
            robot, other = (g1, g2) if r1 else (g2, g1)
            if other not in scene:
                continue
            pair = (_body_name(model, robot), scene[other])
            kind = "touches the " + scene[other]
        else:
            continue
        if pair not in seen:
            seen.add(pair)
            problems.append(f"{kind}: {pair[0]} and {pair[1]}" if kind == "self-collision" else f"{pair[0]} {kind}")
    return problems
