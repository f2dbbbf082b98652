"""How far each arm can reach, whatever its joint angles: a sphere around its shoulder that holds every point of
the arm and hand, so that an object outside both spheres can never be touched by the robot again.

The scene's robot is fixed (the pelvis is welded, the legs and the waist are removed): only the two arm chains
below ``torso_link`` move, each hanging from its shoulder joint, whose anchor is therefore fixed in the world.
A bound on the distance from that anchor to any point of the chain follows from the model's constant offsets
alone (rotations keep lengths; triangle inequality): a body's frame origin lies within ``r(parent) + |body_pos|
+ 2 |jnt_pos|`` of the anchor (a hinge rotates the body about a point ``jnt_pos`` away from its origin), a
geom that can collide within ``|geom_pos| + geom_rbound`` of its body's origin, a site within ``|site_pos|``.
``tests/test_reach.py`` checks the bound on random joint configurations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handprior.vocabulary import SIDES


@dataclass(frozen=True)
class ArmReach:
    """Per side: the fixed anchor of the arm's first joint (world, metres) and bounds (metres) on the distance from
    it to any point of the arm's collision geoms (``body``, contact margin included) and to its grasp site
    (``site``)."""

    anchor: dict[str, np.ndarray]
    body: dict[str, float]
    site: dict[str, float]

    def clearance(self, point: np.ndarray) -> dict[str, tuple[float, float]]:
        """Per side, lower bounds on the distance from ``point`` to the arm's geoms and to its grasp site."""
        out = {}
        for side in SIDES:
            d = float(np.linalg.norm(np.asarray(point, dtype=float) - self.anchor[side]))
            out[side] = (d - self.body[side], d - self.site[side])
        return out


def _joint_offset(model, body: int) -> float:
    first, count = model.body_jntadr[body], model.body_jntnum[body]
    return float(sum(np.linalg.norm(model.jnt_pos[j]) for j in range(first, first + count)))


def arm_reach(model) -> ArmReach:
    """The :class:`ArmReach` of the compiled scene ``model`` (its arm chains start at ``{side}_shoulder_pitch_link``,
    a child of the fixed ``torso_link``)."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    torso = model.body("torso_link").id
    anchor, body_bound, site_bound = {}, {}, {}
    for side in SIDES:
        root = model.body(f"{side}_shoulder_pitch_link").id
        if model.body_parentid[root] != torso or model.body_jntnum[root] != 1:
            raise ValueError(f"{side}_shoulder_pitch_link must hang from torso_link by one joint")
        anchor[side] = data.xanchor[model.body_jntadr[root]].copy()
        radius = {root: _joint_offset(model, root)}  # the root's origin circles the anchor at |jnt_pos|
        for b in range(root + 1, model.nbody):  # MuJoCo orders bodies depth first: a subtree is contiguous
            parent = int(model.body_parentid[b])
            if parent not in radius:
                break
            radius[b] = radius[parent] + float(np.linalg.norm(model.body_pos[b])) + 2 * _joint_offset(model, b)
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in radius
                 and (model.geom_contype[g] or model.geom_conaffinity[g])]
        body_bound[side] = max(
            radius[int(model.geom_bodyid[g])] + float(np.linalg.norm(model.geom_pos[g]) + model.geom_rbound[g]
                                                       + model.geom_margin[g])
            for g in geoms
        )
        site = model.site(f"{side}_grasp_site").id
        site_bound[side] = radius[int(model.site_bodyid[site])] + float(np.linalg.norm(model.site_pos[site]))
    return ArmReach(anchor=anchor, body=body_bound, site=site_bound)
