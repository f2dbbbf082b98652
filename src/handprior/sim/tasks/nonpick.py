"""Non-pick tasks: push or slide a block to a mark, lift and hold a cup, press a button, open or close a drawer.

Each has its own success rule (a :class:`~handprior.sim.tasks.base.Goal`, evaluated every control step; the
episode ends when it holds) and its expert motion (:mod:`handprior.sim.tasks.expert`). Pushes use a closed fist
(the fingers close before the approach). Mechanisms are free-standing bodies in the object slot — a heavy base
resting on the table, so that the study's left / center / right locations move them — with the moving part on a
joint inside: the slot's origin is the button top or the drawer knob, so ``environment_state`` is what the hand
goes to.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from handprior.sim.labels import REST_SPEED
from handprior.sim.layout import APPLE_XY, TABLE_TOP
from handprior.sim.tasks.base import Goal, Motion, Shape, Task, resting_z, set_geom

FIST = {
    "left": (0.0, 1.0, 1.5, -1.5, -1.7, -1.5, -1.7),
    "right": (0.0, -1.0, -1.5, 1.5, 1.7, 1.5, 1.7),
}
"""Dex3-1 finger targets of a closed fist (hand-joint order of the layout), radians."""
PUSH_PHASES = ("rise", "close", "approach", "descend", "stroke", "retreat", "hold")
PUSH_GRIP = ("close", "approach", "descend", "stroke", "retreat", "hold")
"""A pushing fist stays closed to the end: fingers opening against the object would flick it away."""
BLOCK = Shape("box", (0.025, 0.025, 0.025), (0.95, 0.8, 0.1, 1.0), mass=0.1)
CUP = Shape("cylinder", (0.03, 0.035), (0.92, 0.92, 0.95, 1.0), mass=0.1)
MARK_HALF_THICKNESS = 0.0008


# -- goals ---------------------------------------------------------------------------------------------------


@dataclass
class MarkGoal(Goal):
    """The object's centre lies within ``half_width`` of ``center`` along world ``axis`` (0: x, 1: y), it is
    slower than :data:`~handprior.sim.labels.REST_SPEED` and no hand touches it."""

    axis: int
    center: float
    half_width: float

    def reached(self, data, index, hand_contact) -> bool:
        position = data.qpos[index.apple_qpos]
        speed = float(np.linalg.norm(data.qvel[index.apple_dof][:3]))
        inside = abs(float(position[self.axis]) - self.center) <= self.half_width
        return inside and speed <= REST_SPEED and not any(hand_contact.values())


@dataclass
class HoldGoal(Goal):
    """A hand holds the object ≥ ``height`` above its resting height for ``steps`` consecutive control steps."""

    rest_z: float
    height: float
    steps: int
    _held: int = field(default=0, init=False)

    def bind(self, model, index) -> None:
        self._held = 0

    def reached(self, data, index, hand_contact) -> bool:
        up = float(data.qpos[index.apple_qpos][2]) >= self.rest_z + self.height
        self._held = self._held + 1 if up and any(hand_contact.values()) else 0
        return self._held >= self.steps


@dataclass
class JointGoal(Goal):
    """A mechanism's joint has moved past ``threshold`` (metres) in the direction of ``sign``."""

    joint: str
    threshold: float
    sign: float
    _qadr: int = field(default=-1, init=False)

    def bind(self, model, index) -> None:
        self._qadr = int(model.joint(self.joint).qposadr[0])

    def reached(self, data, index, hand_contact) -> bool:
        return self.sign * (float(data.qpos[self._qadr]) - self.threshold) >= 0


# -- scenes ----------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MarkTask(Task):
    """A block pushed or slid onto a painted stripe (the target slot, visual only)."""

    shape: Shape = BLOCK
    mark_half_size: tuple[float, float] = (0.03, 0.2)
    mark_rgba: tuple[float, float, float, float] = (0.1, 0.7, 0.3, 1.0)

    def edit_scene(self, spec) -> None:
        import mujoco

        geom = spec.geom("apple")
        set_geom(geom, self.shape, mujoco)
        geom.mass = self.shape.mass
        geom.condim = 3  # sliding, not rolling: no rolling friction
        mark = spec.geom("plate")
        mark.type = mujoco.mjtGeom.mjGEOM_BOX
        mark.size = [*self.mark_half_size, MARK_HALF_THICKNESS]
        mark.pos = [*self.target_xy, TABLE_TOP + MARK_HALF_THICKNESS]
        mark.rgba = list(self.mark_rgba)
        mark.contype = mark.conaffinity = 0


@dataclass(frozen=True)
class CupTask(Task):
    """A cup (upright cylinder) and no target."""

    shape: Shape = CUP

    def edit_scene(self, spec) -> None:
        import mujoco

        geom = spec.geom("apple")
        set_geom(geom, self.shape, mujoco)
        geom.mass = self.shape.mass
        spec.delete(spec.geom("plate"))


BUTTON_TRAVEL = 0.012
BUTTON_BASE = (0.045, 0.045, 0.015)
BUTTON_CAP = (0.024, 0.006)
BUTTON_RISE = 0.012
"""How far the cap's top stands above the base, metres."""


@dataclass(frozen=True)
class ButtonTask(Task):
    """A push button: a heavy base with a spring-loaded cap on a slide joint ``button_joint`` (0 up, down < 0);
    the slot's origin is the top of the cap."""

    def edit_scene(self, spec) -> None:
        import mujoco

        body = spec.body("apple")
        base = spec.geom("apple")
        base.name = "button_base"
        set_geom(base, Shape("box", BUTTON_BASE, (0.35, 0.35, 0.38, 1.0)), mujoco)
        base.pos = [0.0, 0.0, -BUTTON_RISE - BUTTON_BASE[2]]
        base.mass = 1.0
        cap_body, joint = _sliding_body(body, "button_cap", "button_joint", (0.0, 0.0, 1.0), (-BUTTON_TRAVEL, 0.0))
        joint.stiffness = [150.0, 0.0, 0.0]
        joint.damping = [1.0, 0.0, 0.0]
        cap = cap_body.add_geom()
        cap.name = "apple"
        set_geom(cap, Shape("cylinder", BUTTON_CAP, (0.95, 0.75, 0.1, 1.0)), mujoco)
        cap.pos = [0.0, 0.0, -BUTTON_CAP[1]]
        cap.mass = 0.02
        spec.delete(spec.geom("plate"))


def _sliding_body(parent, name: str, joint_name: str, axis, travel: tuple[float, float]):
    """A child body of ``parent`` (at its origin) on a limited slide joint along ``axis``; (body, joint)."""
    import mujoco

    body = parent.add_body()
    body.name = name
    joint = body.add_joint()
    joint.name = joint_name
    joint.type = mujoco.mjtJoint.mjJNT_SLIDE
    joint.axis = list(axis)
    joint.range = list(travel)
    joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    return body, joint


CABINET = (0.07, 0.075, 0.035)
"""Half sizes (x, y, z) of the drawer cabinet, metres."""
KNOB_RADIUS = 0.022
KNOB_STEM = 0.08
"""Length of the knob's horizontal stem from the drawer front towards the robot, metres."""
OPEN_KNOB_STEM = 0.12
"""OpenDrawer's longer stem: grasping the knob, the fingertips reach ~7 cm past it and hit a nearer cabinet."""
DRAWER_TRAVEL = 0.10
CABINET_WALL = 0.006
KNOB_HEIGHT = 0.05
"""Height of the knob centre above the table (the cabinet's top is 2 cm higher), metres."""


@dataclass(frozen=True)
class DrawerTask(Task):
    """A cabinet with a drawer on a slide joint ``drawer_joint`` (x, towards the robot negative) and a ball knob
    on a stem towards the robot. The slot's origin is the knob centre at the start; ``start_open`` metres
    of the travel are open at the start (the drawer body sits there, the joint range shifted)."""

    start_open: float = 0.0
    knob_stem: float = KNOB_STEM

    def edit_scene(self, spec) -> None:
        import mujoco

        body = spec.body("apple")
        spec.delete(spec.geom("apple"))
        spec.delete(spec.geom("plate"))
        # Cabinet shell, in the slot frame: its front face KNOB_STEM + start_open in front of the knob.
        front = self.knob_stem + self.start_open
        cx, (hx, hy, hz) = front + CABINET[0], CABINET
        wood = (0.5, 0.36, 0.24, 1.0)
        z0 = hz - KNOB_HEIGHT  # cabinet centre height in the slot frame (knob at 0, table at -KNOB_HEIGHT)
        thick = CABINET_WALL
        for name, pos, size in (
            ("bottom", (cx, 0.0, z0 - hz + thick), (hx, hy, thick)),
            ("top", (cx, 0.0, z0 + hz - thick), (hx, hy, thick)),
            ("left", (cx, hy - thick, z0), (hx, thick, hz)),
            ("right", (cx, -hy + thick, z0), (hx, thick, hz)),
            ("back", (cx + hx - thick, 0.0, z0), (thick, hy, hz)),
        ):
            geom = body.add_geom()
            geom.name = f"cabinet_{name}"
            set_geom(geom, Shape("box", size, wood), mujoco)
            geom.pos = list(pos)
            geom.mass = 0.7
        # The drawer's frame is the slot's at the start; closed is joint position +start_open.
        travel = (-DRAWER_TRAVEL + self.start_open, self.start_open)
        drawer, joint = _sliding_body(body, "drawer", "drawer_joint", (1.0, 0.0, 0.0), travel)
        joint.damping = [2.0, 0.0, 0.0]
        joint.frictionloss = 0.3
        inner = (hx - thick, hy - 2 * thick - 0.002, hz - 2 * thick - 0.002)
        box = drawer.add_geom()
        box.name = "drawer_box"
        set_geom(box, Shape("box", inner, (0.85, 0.8, 0.7, 1.0)), mujoco)
        box.pos = [self.knob_stem + inner[0] - 0.004, 0.0, z0]  # its front stands 4 mm out of the cabinet
        box.mass = 0.3
        stem = drawer.add_geom()
        stem.name = "drawer_stem"
        set_geom(stem, Shape("capsule", (0.006, self.knob_stem / 2), (0.3, 0.3, 0.3, 1.0)), mujoco)
        stem.pos = [self.knob_stem / 2, 0.0, 0.0]
        stem.quat = [np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]
        stem.mass = 0.02
        knob = drawer.add_geom()
        knob.name = "apple"
        set_geom(knob, Shape("sphere", (KNOB_RADIUS,), (0.2, 0.25, 0.6, 1.0)), mujoco)
        knob.pos = [0.0, 0.0, 0.0]
        knob.mass = 0.03


# -- the six tasks -------------------------------------------------------------------------------------------

_PUSH = {
    "phases": PUSH_PHASES, "gripping_phases": PUSH_GRIP, "closed_hand": FIST, "offsets_frame": "stroke",
    "pre_grasp_offset": (-0.075, 0.0, 0.06), "grasp_offset": (-0.06, 0.0, -0.005),
}
FORWARD_MARK_X = 0.36
FORWARD_XY = {"left": (0.24, 0.10), "center": (0.24, 0.0), "right": (0.24, -0.10)}
SIDE_XY = {"left": (0.24, 0.12), "right": (0.24, -0.12)}
_DRAWER_XY = {"left": (0.30, 0.11), "right": (0.30, -0.11)}
SIDES = ("left", "right")
"""Locations of tasks that the expert cannot do reliably in front of the torso (a hand behind a centred
object or knob would have to be inside the torso)."""
_CABINET_REST_Z = TABLE_TOP + KNOB_HEIGHT

AUXILIARY_NONPICK_TASKS: tuple[Task, ...] = (
    MarkTask(
        name="PushBlockForward", kind="nonpick", instruction="push the yellow block forward onto the green stripe",
        motion=Motion(**_PUSH, stroke_goal=(FORWARD_MARK_X, float("nan"))),
        object_rest_z=resting_z(BLOCK), object_half_height=BLOCK.half_height, object_xy=FORWARD_XY, locations=SIDES,
        target_xy=(FORWARD_MARK_X, 0.0), target_radius=0.03, goal=MarkGoal(axis=0, center=FORWARD_MARK_X, half_width=0.03),
    ),
    MarkTask(
        name="SlideBlockToMiddle", kind="nonpick", instruction="slide the yellow block sideways onto the blue line",
        motion=Motion(**_PUSH, stroke_goal=(float("nan"), 0.0)),
        object_rest_z=resting_z(BLOCK), object_half_height=BLOCK.half_height, object_xy=SIDE_XY,
        locations=SIDES, target_xy=(0.26, 0.0), target_radius=0.035,
        mark_half_size=(0.12, 0.035), mark_rgba=(0.15, 0.35, 0.9, 1.0),
        goal=MarkGoal(axis=1, center=0.0, half_width=0.035),
    ),
    CupTask(
        name="LiftCupAndHold", kind="nonpick", instruction="lift the white cup and hold it up",
        motion=Motion(phases=("rise", "approach", "descend", "close", "lift", "hold"),
                      gripping_phases=("close", "lift", "hold"), lift_height=0.15),
        object_rest_z=resting_z(CUP), object_half_height=CUP.half_height,
        target_xy=(0.0, 0.0), target_radius=0.0,
        goal=HoldGoal(rest_z=resting_z(CUP), height=0.08, steps=20),
    ),
    ButtonTask(
        name="PressButton", kind="nonpick", instruction="press the yellow button",
        motion=Motion(phases=("rise", "close", "approach", "stroke", "retreat", "hold"),
                      gripping_phases=("close", "approach", "stroke"), closed_hand=FIST, offsets_frame="stroke",
                      pre_grasp_offset=(0.0, 0.0, 0.07), stroke=(0.0, 0.0, -0.09)),
        object_rest_z=TABLE_TOP + 2 * BUTTON_BASE[2] + BUTTON_RISE,
        object_half_height=2 * BUTTON_BASE[2] + BUTTON_RISE, object_xy=dict(APPLE_XY),
        target_xy=(0.0, 0.0), target_radius=0.0,
        goal=JointGoal("button_joint", threshold=-0.008, sign=-1.0),
    ),
    DrawerTask(
        name="OpenDrawer", kind="nonpick", instruction="pull the drawer open",
        motion=Motion(phases=("rise", "approach", "descend", "close", "stroke", "open", "retreat", "hold"),
                      gripping_phases=("close", "stroke"), stroke=(-0.09, 0.0, 0.0)),
        object_rest_z=_CABINET_REST_Z, object_half_height=KNOB_HEIGHT, object_xy=_DRAWER_XY, locations=SIDES,
        target_xy=(0.0, 0.0), target_radius=0.0, goal=JointGoal("drawer_joint", threshold=-0.07, sign=-1.0),
        knob_stem=OPEN_KNOB_STEM,
    ),
    DrawerTask(
        name="CloseDrawer", kind="nonpick", instruction="push the drawer closed",
        motion=Motion(**{**_PUSH, "stroke_overshoot": 0.0}, stroke=(0.10, 0.0, 0.0)),
        object_rest_z=_CABINET_REST_Z, object_half_height=KNOB_HEIGHT,
        object_xy={k: (x - 0.08, y) for k, (x, y) in _DRAWER_XY.items()}, locations=SIDES, start_open=0.08,
        target_xy=(0.0, 0.0), target_radius=0.0, goal=JointGoal("drawer_joint", threshold=0.075, sign=1.0),
    ),
)
"""The six auxiliary non-pick tasks (with the seven pick-type ones, the paper's 13-task stand-in)."""
