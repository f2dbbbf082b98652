"""The PickApple scene: a fixed-base G1 with Dex3-1 hands at a table, an apple and a pink plate.

World frame: origin on the floor below the pelvis, +x forward (the robot faces +x), +y the robot's left,
+z up; metres and radians. The scene is built from Menagerie's ``g1_with_hands.xml`` with ``MjSpec``:

* the floating base is removed (pelvis welded at its nominal height), the legs and the waist joints are
  removed, and every arm and hand link is gravity-compensated, leaving the 28 joints of
  :mod:`handprior.embodiment` and their 28 position actuators (kp 500, in layout order);
* a table, a saturated-red apple (sphere, radius 3.5 cm, 0.15 kg, rolling friction so it stays where it is
  placed) and a pink plate are added;
* cameras ``cam_high`` (egocentric head camera: an apple on the robot's left appears in the left half of
  the image), ``cam_left_wrist`` and ``cam_right_wrist`` (on ``*_wrist_yaw_link``, looking past the palm);
* grasp sites ``left_grasp_site`` / ``right_grasp_site`` between palm and fingers, the point the expert
  steers to the apple and the labeller measures distances from;
* visual meshes are decimated (:mod:`handprior.sim.meshes`), shadows, reflections and MSAA are off, so a
  CPU rasteriser renders ~100 frames/s per 128 px camera. Collision meshes are untouched; meshes no geom uses
  (the legs', the originals of decimated visual meshes) are left out of the model.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
import numpy as np

from handprior import IMAGE_SIZE
from handprior.errors import InputError
from handprior.embodiment import DOF, JOINT_NAMES
from handprior.sim.layout import (  # noqa: F401  (the layout is read through the scene too)
    PELVIS_HEIGHT,
    TABLE_TOP,
    TABLE_CENTER_XY,
    TABLE_HALF_SIZE,
    APPLE_RADIUS,
    APPLE_MASS,
    PLATE_RADIUS,
    PLATE_HALF_HEIGHT,
    PLATE_XY,
    APPLE_XY,
    APPLE_JITTER,
    APPLE_REST_Z,
)
from handprior.vocabulary import APPLE_LOCATIONS, HIGH_CAMERA, SIDES, WRIST_CAMERAS

GRASP_SITE_OFFSET = {"left": (0.105, -0.035, 0.0), "right": (0.105, 0.035, 0.0)}
"""Grasp-site position in ``*_wrist_yaw_link`` frames: in front of the palm, between thumb and fingers."""


@dataclass(frozen=True)
class SceneConfig:
    """What varies between builds of the scene.

    Attributes:
        image_size: (height, width) of every camera image, pixels.
        visual_mesh_ratio: fraction of triangles kept in decimated visual meshes (1.0: originals).
        timestep: physics step, seconds.
        task: an auxiliary task's name (:mod:`handprior.sim.tasks`), whose objects replace the apple and the
            plate; ``None``: the target task, PickApple, exactly this module's scene.
    """

    image_size: tuple[int, int] = IMAGE_SIZE
    visual_mesh_ratio: float = 0.05
    timestep: float = 0.002
    task: str | None = None


def _arm_hand_bodies(spec) -> list:
    torso = spec.body("torso_link")
    return [b for b in torso.find_all("body")]


def _decimate_visual_meshes(spec, ratio: float) -> None:
    from pathlib import Path

    from handprior.menagerie import robot_xml
    from handprior.sim.meshes import decimated

    meshdir = Path(robot_xml()).parent / spec.meshdir
    replaced: dict[str, str] = {}
    for geom in spec.geoms:
        if geom.type != _mj().mjtGeom.mjGEOM_MESH or geom.contype != 0 or geom.conaffinity != 0:
            continue  # collision geoms keep the original meshes
        src_name = geom.meshname
        if src_name not in replaced:
            src = spec.mesh(src_name)
            mesh = decimated(meshdir / src.file, ratio)
            new = spec.add_mesh()
            new.name = f"{src_name}_visual"
            new.uservert = mesh.vertices.astype(np.float32).ravel().tolist()
            new.userface = mesh.faces.ravel().tolist()
            new.scale = src.scale
            replaced[src_name] = new.name
        geom.meshname = replaced[src_name]


def _mj():
    import mujoco

    return mujoco


def _look_at_quat(eye: np.ndarray, target: np.ndarray, right_hint: np.ndarray) -> np.ndarray:
    """Quaternion of a MuJoCo camera at ``eye`` looking at ``target`` (camera looks along its −z)."""
    mujoco = _mj()
    forward = target - eye
    forward /= np.linalg.norm(forward)
    right = right_hint - forward * (right_hint @ forward)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rot = np.column_stack([right, up, -forward])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot.ravel())
    return quat


def build_spec(config: SceneConfig = SceneConfig()):
    """The scene as an editable ``mujoco.MjSpec`` (see the module docstring)."""
    mujoco = _mj()
    from handprior.menagerie import robot_spec

    spec = robot_spec()
    for key in list(spec.keys):  # Menagerie's keyframe refers to the joints removed below
        spec.delete(key)
    spec.option.timestep = config.timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0

    pelvis = spec.body("pelvis")
    for joint in list(pelvis.joints):
        spec.delete(joint)
    pelvis.pos = [0.0, 0.0, PELVIS_HEIGHT]
    for leg in ("left_hip_pitch_link", "right_hip_pitch_link"):
        spec.delete(spec.body(leg))
    for name in ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint"):
        spec.delete(spec.joint(name))
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    for sensor in list(spec.sensors):
        spec.delete(sensor)
    for body in _arm_hand_bodies(spec):
        body.gravcomp = 1.0

    # Position actuators in layout order, as Menagerie defines them (kp 500, critically damped).
    for name in JOINT_NAMES:
        act = spec.add_actuator()
        act.name = name
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_position(kp=500.0, dampratio=1.0)
        act.inheritrange = 1.0

    for side, offset in GRASP_SITE_OFFSET.items():
        site = spec.body(f"{side}_wrist_yaw_link").add_site()
        site.name = f"{side}_grasp_site"
        site.pos = list(offset)
        site.size = [0.01, 0.01, 0.01]
        site.group = 5

    _add_world(spec)
    if config.task is not None:
        from handprior.sim.tasks import get_task

        get_task(config.task).edit_scene(spec)
    _add_cameras(spec)
    _setup_rendering(spec, config)
    if config.visual_mesh_ratio < 1.0:
        _decimate_visual_meshes(spec, config.visual_mesh_ratio)
    _drop_unused_meshes(spec)
    return spec


def _drop_unused_meshes(spec) -> None:
    """Delete the meshes no geom uses: those of the removed legs and the originals that only visual geoms used
    before decimation. They made a quarter of the compiled model (its MJB in the scene cache: 98 MB instead of
    129, loaded by every worker); physics and pixels are the same without them (tests/test_scene_cache.py)."""
    used = {geom.meshname for geom in spec.geoms if geom.type == _mj().mjtGeom.mjGEOM_MESH}
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)


def _add_world(spec) -> None:
    mujoco = _mj()
    world = spec.worldbody
    floor = world.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [4.0, 4.0, 0.05]
    floor.rgba = [0.45, 0.47, 0.5, 1.0]

    table = world.add_geom()
    table.name = "table"
    table.type = mujoco.mjtGeom.mjGEOM_BOX
    table.size = [TABLE_HALF_SIZE[0], TABLE_HALF_SIZE[1], TABLE_TOP / 2]
    table.pos = [TABLE_CENTER_XY[0], TABLE_CENTER_XY[1], TABLE_TOP / 2]
    table.rgba = [0.62, 0.5, 0.38, 1.0]
    table.friction = [1.0, 0.02, 0.002]

    plate = world.add_geom()
    plate.name = "plate"
    plate.type = mujoco.mjtGeom.mjGEOM_CYLINDER
    plate.size = [PLATE_RADIUS, PLATE_HALF_HEIGHT, 0.0]
    plate.pos = [PLATE_XY[0], PLATE_XY[1], TABLE_TOP + PLATE_HALF_HEIGHT]
    plate.rgba = [0.92, 0.42, 0.68, 1.0]
    plate.condim = 6
    plate.friction = [1.0, 0.02, 0.002]

    apple = world.add_body()
    apple.name = "apple"
    apple.pos = [*APPLE_XY["center"], APPLE_REST_Z]
    apple.add_freejoint().name = "apple_joint"
    geom = apple.add_geom()
    geom.name = "apple"
    geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
    geom.size = [APPLE_RADIUS, 0.0, 0.0]
    geom.mass = APPLE_MASS
    geom.rgba = [0.85, 0.03, 0.03, 1.0]
    geom.condim = 6
    geom.friction = [1.5, 0.02, 0.002]
    geom.priority = 1

    light = world.add_light()
    light.name = "key_light"
    light.pos = [0.6, 0.3, 2.5]
    light.dir = [-0.2, -0.1, -1.0]
    light.castshadow = False
    light.diffuse = [0.35, 0.35, 0.35]
    light.specular = [0.1, 0.1, 0.1]


def _add_cameras(spec) -> None:
    torso_z = PELVIS_HEIGHT + 0.044
    eye = np.array([0.09, 0.0, 1.23])
    high = spec.body("torso_link").add_camera()
    high.name = HIGH_CAMERA
    high.pos = (eye - np.array([0.0, 0.0, torso_z])).tolist()
    high.quat = _look_at_quat(eye, np.array([0.36, 0.0, TABLE_TOP]), np.array([0.0, -1.0, 0.0])).tolist()
    high.fovy = 70.0
    for side, sign, name in zip(SIDES, (1.0, -1.0), WRIST_CAMERAS):
        cam = spec.body(f"{side}_wrist_yaw_link").add_camera()
        cam.name = name
        # Wrist-link frame: +x along the fingers, the palm faces −y (left) / +y (right).
        eye_local = np.array([0.03, -0.045 * sign, 0.05])
        target_local = np.array([0.20, -0.12 * sign, -0.01])
        cam.pos = eye_local.tolist()
        # The right camera is the mirror image of the left one, so its image is the left one's mirror.
        cam.quat = _look_at_quat(eye_local, target_local, np.array([0.0, 0.0, -sign])).tolist()
        cam.fovy = 90.0


def _setup_rendering(spec, config: SceneConfig) -> None:
    visual = spec.visual
    visual.quality.shadowsize = 0
    visual.quality.offsamples = 0
    height, width = config.image_size
    visual.global_.offwidth = max(width, 64)
    visual.global_.offheight = max(height, 64)
    visual.headlight.ambient = [0.25, 0.25, 0.25]
    visual.headlight.diffuse = [0.25, 0.25, 0.25]
    visual.headlight.specular = [0.0, 0.0, 0.0]
    for material in spec.materials:
        material.reflectance = 0.0
        material.specular = 0.2


@functools.lru_cache(maxsize=4)
def build_model(config: SceneConfig = SceneConfig()):
    """The compiled scene (cached per process, and on disk by :mod:`handprior.sim.scene_cache`; treat it as
    read-only)."""
    from handprior.sim.scene_cache import load_or_compile

    model = load_or_compile(config, lambda: build_spec(config).compile())
    assert model.nu == DOF, f"expected {DOF} actuators, got {model.nu}"
    return model


@dataclass(frozen=True)
class SceneIndex:
    """Addresses into ``MjModel``/``MjData`` arrays, resolved once per model.

    Attributes:
        qpos: qpos addresses of the 28 joints (layout order); ``dof`` likewise for qvel.
        apple_qpos: the apple free joint's 7 qpos entries (position xyz, quaternion wxyz).
        grasp_site: site ids of ``left_grasp_site`` and ``right_grasp_site``.
        hand_geoms: collision geom ids per side of the wrist-yaw link and the finger links.
        robot_geoms: every collision geom of the robot.
    """

    qpos: np.ndarray
    dof: np.ndarray
    apple_qpos: slice
    apple_dof: slice
    apple_geom: int
    apple_body: int
    table_geom: int
    plate_geom: int
    floor_geom: int
    grasp_site: dict[str, int]
    hand_geoms: dict[str, frozenset[int]]
    robot_geoms: frozenset[int]


def subtree_collision_geoms(model, body_name: str) -> frozenset[int]:
    """Collision geoms (non-zero contype) of ``body_name`` and every body below it."""
    root = model.body(body_name).id
    bodies = {root}
    for b in range(model.nbody):
        p = b
        while p != 0:
            if p == root:
                bodies.add(b)
                break
            p = model.body_parentid[p]
    return frozenset(g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies and model.geom_contype[g] != 0)


def scene_index(model) -> SceneIndex:
    """Resolve the names the simulator needs into ids."""
    mujoco = _mj()
    joints = [model.joint(n) for n in JOINT_NAMES]
    apple_joint = model.joint("apple_joint")
    qadr, dadr = int(apple_joint.qposadr[0]), int(apple_joint.dofadr[0])

    hand_geoms = {side: subtree_collision_geoms(model, f"{side}_wrist_yaw_link") for side in SIDES}
    robot_geoms = subtree_collision_geoms(model, "pelvis")
    return SceneIndex(
        qpos=np.array([int(j.qposadr[0]) for j in joints]),
        dof=np.array([int(j.dofadr[0]) for j in joints]),
        apple_qpos=slice(qadr, qadr + 7),
        apple_dof=slice(dadr, dadr + 6),
        apple_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "apple"),
        apple_body=model.body("apple").id,
        table_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table"),
        plate_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "plate"),
        floor_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor"),
        grasp_site={s: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{s}_grasp_site") for s in SIDES},
        hand_geoms=hand_geoms,
        robot_geoms=robot_geoms,
    )


def apple_position(location: str, rng: np.random.Generator | None = None, jitter: float = 0.0) -> np.ndarray:
    """Initial apple centre for ``location``, with uniform ±``jitter`` metres in x and y when ``rng`` is given."""
    if location not in APPLE_XY:
        raise InputError(f"unknown apple location {location!r}: expected one of {', '.join(APPLE_LOCATIONS)}")
    x, y = APPLE_XY[location]
    if rng is not None and jitter > 0:
        x, y = x + rng.uniform(-jitter, jitter), y + rng.uniform(-jitter, jitter)
    return np.array([x, y, APPLE_REST_Z])
