"""What a task of the built-in simulator is: an object, a target, an instruction, a scripted motion, a goal.

Every task shares the PickApple scene conventions (:mod:`handprior.sim.scene`): the same fixed-base G1-Dex3, table,
cameras, 28-D layout and 20 Hz control. A task changes only

* the **object** in the scene's object slot — the free-jointed body the MJCF calls ``apple`` (joint
  ``apple_joint``, contact geom ``apple``), so the env's index, observation (``environment_state`` is the
  slot's position) and feasibility checks work unchanged — and where it starts (the study's ``left`` /
  ``center`` / ``right`` locations);
* the **target** in the target slot (the static geom the MJCF calls ``plate``): a plate, bowl, tray, mat or mark,
  or nothing;
* extra static geometry (container rims, marks) and, for mechanisms, joints *inside* the object (a button cap,
  a drawer), whose state the task's goal reads;
* the expert's motion (:class:`~handprior.sim.tasks.expert.Motion`) and the success rule: pick-type tasks use the
  PickApple labeller (object resting on the target, arm lifted); non-pick tasks add a :class:`Goal`.

World frame and units as in :mod:`handprior.sim.scene`: metres, radians, +x forward, +y the robot's left.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from handprior.sim.layout import APPLE_XY, TABLE_TOP
from handprior.vocabulary import APPLE_LOCATIONS

TaskKind = Literal["pick", "nonpick"]
TASK_KINDS: tuple[TaskKind, ...] = ("pick", "nonpick")
ShapeKind = Literal["sphere", "box", "cylinder", "ellipsoid", "capsule"]


@dataclass(frozen=True)
class Shape:
    """One geom: MuJoCo type and ``size`` (sphere: radius; box / ellipsoid: half-sizes; cylinder / capsule:
    radius, half-length), colour ``rgba`` and, for the object, its mass in kg."""

    kind: ShapeKind
    size: tuple[float, ...]
    rgba: tuple[float, float, float, float]
    mass: float = 0.1

    @property
    def half_height(self) -> float:
        """Half of the geom's vertical extent when upright, metres."""
        if self.kind == "sphere":
            return self.size[0]
        if self.kind == "capsule":
            return self.size[0] + self.size[1]
        return self.size[2] if self.kind in ("box", "ellipsoid") else self.size[1]


@dataclass(frozen=True)
class Motion:
    """A task's phase sequence and expert parameters (:mod:`handprior.sim.tasks.expert`); ``None`` keeps the
    PickApple expert's value. Metres, degrees, radians.

    Attributes:
        phases: the phase sequence (names of :mod:`handprior.sim.expert` plus ``stroke``); the last one lasts.
        gripping_phases: phases in which the fingers close towards ``closed_hand``.
        closed_hand: finger targets per hand when closed (hand-joint order of the layout), radians.
        palm_tilt_deg: fingers' tilt below horizontal while approaching and manipulating.
        pre_grasp_offset, grasp_offset: approach and contact points relative to the object slot.
        offsets_frame: ``heading`` or ``stroke`` (see :mod:`handprior.sim.tasks.expert`).
        lift_height: how far ``lift`` raises the hand.
        place_xy: where ``carry`` takes the object (x, y).
        place_surface_z: height of the surface the object is placed on (the hand opens just above it).
        object_half_height: the object's half height, for the release height.
        stroke: fixed displacement of the grasp site during ``stroke`` (world frame), or None.
        stroke_goal: object destination (x, y) of a push stroke (NaN: keep that coordinate), or None.
        stroke_overshoot: extra stroke length along a push, for the gap between hand and object.
    """

    phases: tuple[str, ...] | None = None
    gripping_phases: tuple[str, ...] | None = None
    closed_hand: dict[str, tuple[float, ...]] | None = None
    palm_tilt_deg: float | None = None
    pre_grasp_offset: tuple[float, float, float] | None = None
    grasp_offset: tuple[float, float, float] | None = None
    offsets_frame: Literal["heading", "stroke"] = "heading"
    lift_height: float | None = None
    place_xy: tuple[float, float] | None = None
    place_surface_z: float | None = None
    object_half_height: float = 0.0
    stroke: tuple[float, float, float] | None = None
    stroke_goal: tuple[float, float] | None = None
    stroke_overshoot: float = 0.0

    def __post_init__(self) -> None:
        if self.phases and "stroke" in self.phases and (self.stroke is None) == (self.stroke_goal is None):
            raise ValueError("a motion with a stroke phase needs exactly one of stroke and stroke_goal")


class Goal:
    """A non-pick task's success rule, evaluated once per control step on the env's ``MjData``.

    Subclasses resolve what they read (joint addresses, geoms) in :meth:`bind` and decide in :meth:`reached`;
    a goal may keep state over the episode (e.g. how long the object has been held), reset in :meth:`bind`.
    """

    def bind(self, model, index) -> None:
        """Resolve names against the compiled scene and reset the per-episode state."""

    def reached(self, data, index, hand_contact: dict[str, bool]) -> bool:  # pragma: no cover - interface
        raise NotImplementedError


@dataclass(frozen=True)
class Task:
    """One task of the built-in simulator (see the module docstring).

    Attributes:
        name: the task's name in the registry and on the command line (``PickApple``, ``PickOrangeBowl``, …).
        kind: ``pick`` (grasp, transport, place on a target) or ``nonpick``.
        instruction: the language instruction, stored in datasets' ``tasks.jsonl`` and given to policies.
        motion: the scripted expert's phases and parameters.
        object_xy: nominal object-slot position (x, y) per location, world frame, metres.
        locations: the locations the task can start from (a subset of the study's apple locations).
        object_rest_z: height of the object slot's origin resting on the table, metres.
        object_half_height: how far the object slot's origin rests above the table, metres; an origin lower
            than this below the table top has fallen off the table.
        target_xy: centre of the target (x, y), metres; the object counts as over it within ``target_radius``.
        target_radius: metres.
        goal: the success rule of a non-pick task; ``None`` for pick-type tasks (the PickApple labeller).
    """

    name: str
    kind: TaskKind
    instruction: str
    motion: Motion
    object_rest_z: float
    object_half_height: float
    target_xy: tuple[float, float]
    target_radius: float
    object_xy: dict[str, tuple[float, float]] = field(default_factory=lambda: dict(APPLE_XY))
    locations: tuple[str, ...] = APPLE_LOCATIONS
    goal: Goal | None = None

    def edit_scene(self, spec) -> None:
        """Change the PickApple ``MjSpec`` into this task's scene (the target task changes nothing)."""

    def object_position(
        self, location: str, rng: np.random.Generator | None = None, jitter: float = 0.0
    ) -> np.ndarray:
        """Initial object-slot position for ``location``, with uniform ±``jitter`` metres in x and y when ``rng``
        is given (the same draws as :func:`handprior.sim.scene.apple_position`)."""
        if location not in self.locations:
            raise ValueError(
                f"task {self.name}: unknown location {location!r}: expected one of {', '.join(self.locations)}"
            )
        x, y = self.object_xy[location]
        if rng is not None and jitter > 0:
            x, y = x + rng.uniform(-jitter, jitter), y + rng.uniform(-jitter, jitter)
        return np.array([x, y, self.object_rest_z])

    def new_goal(self) -> Goal | None:
        """A fresh copy of the goal for one env (goals keep per-episode state)."""
        return None if self.goal is None else copy.copy(self.goal)


def resting_z(shape: Shape) -> float:
    """Height of a shape's centre resting upright on the table, metres."""
    return TABLE_TOP + shape.half_height


def set_geom(geom, shape: Shape, mujoco) -> None:
    """Give an ``MjsGeom`` the type, size and colour of ``shape``."""
    geom.type = getattr(mujoco.mjtGeom, f"mjGEOM_{shape.kind.upper()}")
    geom.size = list(shape.size) + [0.0] * (3 - len(shape.size))
    geom.rgba = list(shape.rgba)
