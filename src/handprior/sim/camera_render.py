"""Offscreen rendering of the scene's fixed cameras, with the GL calls of :class:`mujoco.Renderer`, less of its
per-call Python work, and no draw calls for geoms a camera cannot see.

Collection renders three 64 px cameras at every control step, and rendering is over half of its CPU time. This
renderer makes the same calls — fixed camera, ``mjv_updateScene`` with every category, ``mjr_render``,
``mjr_readPixels`` into a preallocated buffer, flipped — but makes the GL context current once for all cameras of a
step, and leaves out of each camera's scene the geoms whose bounding box lies wholly outside its view frustum.
Its images equal :class:`mujoco.Renderer`'s pixel for pixel (``tests/test_env.py`` compares them along a moving
episode).

Why culling pays: on llvmpipe a 64 px render costs about 20 µs per drawn geom and 65 ns per triangle, inside the
frustum or not, and a wrist camera sees a small part of the robot (it culls 25–29 of the 41 drawn geoms). Culling
made a wrist render 20–25 % faster (``benchmarks/render_culling.py``); ``cam_high`` sees almost everything and culls
few. A geom is left out by zeroing its alpha in the model for the duration of ``mjv_updateScene`` (which skips
transparent geoms); planes are always drawn.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from handprior.errors import InputError

MAX_GEOMS = 10_000
"""Scene capacity, as :class:`mujoco.Renderer` allocates it."""
VISIBLE_GROUPS = 3
"""Geom groups 0–2 are drawn: :class:`mujoco.MjvOption`'s default ``geomgroup``."""
_BOX_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)


class CameraRenderer:
    """Renders named fixed cameras of ``model`` at (height, width) pixels; call :meth:`close` when done.

    ``cull=False`` draws every geom (the benchmark's comparison)."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int, cull: bool = True) -> None:
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise InputError(f"image {width}×{height} exceeds the model's offscreen buffer "
                             f"{model.vis.global_.offwidth}×{model.vis.global_.offheight}")
        self.model = model
        self._gl = mujoco.GLContext(width, height)
        self._gl.make_current()
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._scene = mujoco.MjvScene(model, maxgeom=MAX_GEOMS)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                     mujoco.mjtRndFlag.mjRND_SKYBOX):
            self._scene.flags[flag] = 0
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._pixels = np.empty((height, width, 3), dtype=np.uint8)
        self._aspect = width / height
        drawn = (model.geom_group < VISIBLE_GROUPS) & (model.geom_rgba[:, 3] > 0)
        self._cullable = np.flatnonzero(drawn & (model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE)) if cull else None
        # The frustum test knows only fovy: cameras with sensor intrinsics, lens distortion or an orthographic
        # projection (``cam_projection``, ``cam_orthographic`` in MuJoCo before 4) draw everything.
        projection = getattr(model, "cam_projection", getattr(model, "cam_orthographic", np.zeros(model.ncam)))
        distortion = getattr(model, "cam_distortion", np.zeros((model.ncam, 1)))
        self._plain_perspective = ((np.asarray(projection) == 0) & ~model.cam_sensorsize.any(axis=1)
                                   & ~np.asarray(distortion).reshape(model.ncam, -1).any(axis=1))

    def render(self, data: mujoco.MjData, cameras: Sequence[str]) -> dict[str, np.ndarray]:
        """Camera name → uint8 (height, width, 3) image of the current state."""
        self._gl.make_current()
        images = {}
        for name in cameras:
            self._camera.fixedcamid = self.model.camera(name).id
            hidden = self.outside_frustum(data, name)
            alpha = self.model.geom_rgba[hidden, 3].copy()
            self.model.geom_rgba[hidden, 3] = 0.0
            try:
                mujoco.mjv_updateScene(self.model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL,
                                       self._scene)
            finally:
                self.model.geom_rgba[hidden, 3] = alpha
            mujoco.mjr_render(self._rect, self._scene, self._context)
            mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
            images[name] = np.flipud(self._pixels).copy()
        return images

    def outside_frustum(self, data: mujoco.MjData, camera: str) -> np.ndarray:
        """Ids of the drawn geoms (planes aside) whose bounding box lies wholly outside ``camera``'s view frustum:
        behind the camera or beyond one of its four side planes. Empty when culling is off and for a camera the test
        does not model (see ``__init__``)."""
        model, c = self.model, self.model.camera(camera).id
        if self._cullable is None or not self._plain_perspective[c]:
            return np.empty(0, dtype=int)
        geoms = self._cullable
        centre, half = model.geom_aabb[geoms, :3], model.geom_aabb[geoms, 3:]
        local = centre[:, None, :] + _BOX_CORNERS[None] * half[:, None, :]  # geom frame, (n, 8, 3)
        world = data.geom_xpos[geoms, None, :] + np.einsum("nij,nkj->nki", data.geom_xmat[geoms].reshape(-1, 3, 3), local)
        # Camera frame: columns of cam_xmat are right, up and backward (the camera looks along −z).
        rel = (world - data.cam_xpos[c]) @ data.cam_xmat[c].reshape(3, 3)
        x, y, depth = rel[..., 0], rel[..., 1], -rel[..., 2]
        tan_y = np.tan(np.deg2rad(model.cam_fovy[c]) / 2)
        tan_x = tan_y * self._aspect
        outside = ((depth <= 0).all(axis=1) | (x > tan_x * depth).all(axis=1) | (-x > tan_x * depth).all(axis=1)
                   | (y > tan_y * depth).all(axis=1) | (-y > tan_y * depth).all(axis=1))
        return geoms[outside]

    def close(self) -> None:
        self._context.free()
        self._gl.free()

