"""Pick-type tasks: grasp an object, carry it to a container or target, put it down, lift the arm.

Each task is PickApple with another object (shape, size, colour, mass) and another target (a plate, a bowl with a
rim, a tray with a rim, a flat mat) somewhere on the table. The expert is PickApple's with the place point and the
release height of the target, and grasp offsets and finger closure for the object's size; the success label is
PickApple's (:mod:`handprior.sim.labels`): the object rests on the target's floor, no hand touches it, and the
releasing hand's grasp site is ≥ 10 cm above it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from handprior.sim.layout import (
    APPLE_RADIUS,
    APPLE_REST_Z,
    PLATE_HALF_HEIGHT,
    PLATE_RADIUS,
    PLATE_XY,
    TABLE_TOP,
)
from handprior.sim.tasks.base import Motion, Shape, Task, resting_z, set_geom

TARGET_TASK = "PickApple"
"""The study's target task (the paper's PickApple); the default everywhere a task can be chosen."""

ContainerKind = Literal["plate", "bowl", "tray", "mat"]
RIM_SEGMENTS = 16
"""Capsules approximating a bowl's round rim."""


@dataclass(frozen=True)
class Container:
    """The target an object is placed on.

    Attributes:
        kind: ``plate`` (a disc), ``bowl`` (a disc with a round rim), ``tray`` (a square with a rim), ``mat``
            (a thin square).
        xy: centre (x, y), world frame, metres.
        radius: the floor's radius (disc) or half side (square), metres; the object counts as over the target
            within this distance of the centre.
        rgba: colour.
        floor_half_height: half thickness of the floor, metres.
        rim_height: height of a bowl's or tray's rim above the floor, metres.
    """

    kind: ContainerKind
    xy: tuple[float, float]
    radius: float
    rgba: tuple[float, float, float, float]
    floor_half_height: float = PLATE_HALF_HEIGHT
    rim_height: float = 0.0

    @property
    def floor_top(self) -> float:
        return TABLE_TOP + 2 * self.floor_half_height

    def edit_scene(self, spec, mujoco) -> None:
        """Turn the scene's plate (the target slot) into this container, adding its rim."""
        plate = spec.geom("plate")
        plate.rgba = list(self.rgba)
        plate.pos = [self.xy[0], self.xy[1], TABLE_TOP + self.floor_half_height]
        if self.kind in ("plate", "bowl"):
            plate.size = [self.radius, self.floor_half_height, 0.0]
        else:
            plate.type = mujoco.mjtGeom.mjGEOM_BOX
            plate.size = [self.radius, self.radius, self.floor_half_height]
        if self.rim_height > 0:
            for i, (pos, size, quat) in enumerate(self._rim()):
                rim = spec.worldbody.add_geom()
                rim.name = f"container_rim_{i}"
                rim.type = mujoco.mjtGeom.mjGEOM_CAPSULE if self.kind == "bowl" else mujoco.mjtGeom.mjGEOM_BOX
                rim.pos, rim.size, rim.quat = pos, size, quat
                rim.rgba = list(self.rgba)

    def _rim(self) -> list[tuple[list[float], list[float], list[float]]]:
        """(pos, size, quat) of each rim geom: capsules on a circle (bowl) or four boxes (tray)."""
        half, z = self.rim_height / 2, self.floor_top + self.rim_height / 2
        x0, y0 = self.xy
        if self.kind == "bowl":
            r, thick = self.radius + 0.006, 0.006
            out = []
            for k in range(RIM_SEGMENTS):
                a = 2 * np.pi * (k + 0.5) / RIM_SEGMENTS
                # A vertical capsule standing on the floor's edge; neighbours overlap to close the ring.
                out.append(([x0 + r * np.cos(a), y0 + r * np.sin(a), z], [thick, max(half - thick, 1e-3), 0.0],
                            [1.0, 0.0, 0.0, 0.0]))
            return out
        r, thick = self.radius + 0.004, 0.004
        return [
            ([x0 + sx * r, y0 + sy * r, z], [thick if sx else r + thick, thick if sy else r + thick, half],
             [1.0, 0.0, 0.0, 0.0])
            for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1))
        ]


@dataclass(frozen=True)
class PickTask(Task):
    """A pick-type task with its own object and container (see the module docstring)."""

    shape: Shape | None = None
    container: Container | None = None

    def edit_scene(self, spec) -> None:
        import mujoco

        geom = spec.geom("apple")
        set_geom(geom, self.shape, mujoco)
        geom.mass = self.shape.mass
        spec.body("apple").pos = [*self.object_xy["center"], self.object_rest_z]
        self.container.edit_scene(spec, mujoco)


def pick_task(
    name: str,
    instruction: str,
    shape: Shape,
    container: Container,
    grasp_offset: tuple[float, float, float] | None = None,
    closed_hand: dict[str, tuple[float, ...]] | None = None,
) -> PickTask:
    """A :class:`PickTask` whose expert places the object on ``container`` (PickApple's motion otherwise)."""
    motion = Motion(
        place_xy=container.xy,
        place_surface_z=container.floor_top,
        object_half_height=shape.half_height,
        grasp_offset=grasp_offset,
        closed_hand=closed_hand,
    )
    return PickTask(
        name=name, kind="pick", instruction=instruction, motion=motion, object_rest_z=resting_z(shape),
        object_half_height=shape.half_height, target_xy=container.xy, target_radius=container.radius,
        shape=shape, container=container,
    )


PICK_APPLE = Task(
    name=TARGET_TASK,
    kind="pick",
    instruction="pick up the apple and place it on the plate",
    motion=Motion(),
    object_rest_z=APPLE_REST_Z,
    object_half_height=APPLE_RADIUS,
    target_xy=PLATE_XY,
    target_radius=PLATE_RADIUS,
)
"""The target task: the scene of :mod:`handprior.sim.scene` unchanged, PickApple's expert and labels."""

WOOD = (0.55, 0.38, 0.22, 1.0)

AUXILIARY_PICK_TASKS: tuple[PickTask, ...] = (
    pick_task(
        "PickOrangeBowl", "pick up the orange and put it in the blue bowl",
        Shape("sphere", (0.032,), (1.0, 0.55, 0.05, 1.0), mass=0.13),
        Container("bowl", (0.36, 0.0), 0.07, (0.15, 0.3, 0.85, 1.0), floor_half_height=0.004, rim_height=0.02),
    ),
    pick_task(
        # An ellipsoid rolls on a flat plate after release (the bowl's rim keeps it in), and a long one turned
        # upright in the hand meets the floor before the release height.
        "PickLemonBowl", "pick up the lemon and put it in the white bowl",
        Shape("ellipsoid", (0.034, 0.029, 0.029), (0.95, 0.88, 0.1, 1.0), mass=0.1),
        Container("bowl", (0.37, 0.0), 0.07, (0.93, 0.93, 0.9, 1.0), floor_half_height=0.004, rim_height=0.02),
    ),
    pick_task(
        "PickCubeTray", "pick up the green cube and put it on the wooden tray",
        Shape("box", (0.026, 0.026, 0.026), (0.15, 0.7, 0.2, 1.0), mass=0.1),
        Container("tray", (0.36, 0.0), 0.07, WOOD, floor_half_height=0.004, rim_height=0.015),
    ),
    pick_task(
        "PickCanMat", "pick up the blue can and put it on the yellow mat",
        Shape("cylinder", (0.028, 0.04), (0.1, 0.35, 0.9, 1.0), mass=0.12),
        Container("mat", (0.36, 0.0), 0.07, (0.95, 0.8, 0.2, 1.0), floor_half_height=0.002),
    ),
    pick_task(
        "PickPlumBowl", "pick up the plum and put it in the green bowl",
        Shape("sphere", (0.028,), (0.45, 0.12, 0.5, 1.0), mass=0.09),
        Container("bowl", (0.37, 0.0), 0.065, (0.2, 0.6, 0.3, 1.0), floor_half_height=0.004, rim_height=0.02),
    ),
    pick_task(
        "PickBallPlate", "pick up the big teal ball and place it on the grey plate",
        Shape("sphere", (0.04,), (0.1, 0.65, 0.65, 1.0), mass=0.16),
        Container("plate", (0.36, 0.0), 0.075, (0.6, 0.6, 0.62, 1.0)),
    ),
    pick_task(
        "PickBrickTray", "pick up the purple brick and put it on the black tray",
        Shape("box", (0.024, 0.034, 0.024), (0.5, 0.3, 0.85, 1.0), mass=0.1),
        Container("tray", (0.36, 0.0), 0.075, (0.12, 0.12, 0.14, 1.0), floor_half_height=0.004, rim_height=0.015),
    ),
)
"""The seven auxiliary pick-type tasks (the paper's 7-task stand-in)."""
