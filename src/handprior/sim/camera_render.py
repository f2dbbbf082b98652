"""Offscreen rendering of the scene's fixed cameras, with the GL calls of :class:`mujoco.Renderer` and less of
its per-call Python work.

Collection renders three 64 px cameras at every control step, and rendering is over half of its CPU time. This
renderer makes the same calls — fixed camera, ``mjv_updateScene`` with every category, ``mjr_render``,
``mjr_readPixels`` into a preallocated buffer, flipped — but makes the GL context current once for all cameras of a
step, so its images equal :class:`mujoco.Renderer`'s (``tests/test_env.py`` compares them) at about 6 % less
render time. (Culling the geoms outside a wrist camera's frustum, 23 of 41, saved nothing measurable: the cost of
a 64 px llvmpipe render is not in its vertices.)
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

MAX_GEOMS = 10_000
"""Scene capacity, as :class:`mujoco.Renderer` allocates it."""


class CameraRenderer:
    """Renders named fixed cameras of ``model`` at (height, width) pixels; call :meth:`close` when done."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int) -> None:
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(f"image {width}×{height} exceeds the model's offscreen buffer "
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

    def render(self, data: mujoco.MjData, cameras: Sequence[str]) -> dict[str, np.ndarray]:
        """Camera name → uint8 (height, width, 3) image of the current state."""
        self._gl.make_current()
        images = {}
        for name in cameras:
            self._camera.fixedcamid = self.model.camera(name).id
            mujoco.mjv_updateScene(self.model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL,
                                   self._scene)
            mujoco.mjr_render(self._rect, self._scene, self._context)
            mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
            images[name] = np.flipud(self._pixels).copy()
        return images

    def close(self) -> None:
        self._context.free()
        self._gl.free()

