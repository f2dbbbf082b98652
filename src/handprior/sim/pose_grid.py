"""Pictures of start poses from one fixed viewpoint: the paper's Fig. 1 (the evaluation poses as a labelled grid).

Each pose is set on the robot (the apple at the centre location, the scene at rest) and rendered by a free camera
that looks at the workspace from the front, above the table, at :data:`VIEW` (the same for every pose, so the
pictures compare). The grid is a PNG drawn with matplotlib's Agg canvas, one labelled panel per pose.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence

import mujoco
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from handprior.sim.scene import SceneConfig, apple_position, build_model, scene_index

VIEW = {"lookat": (0.15, 0.0, 0.95), "distance": 1.35, "azimuth": 160.0, "elevation": -18.0}
"""Free camera: look-at point (world, metres), distance (metres), azimuth and elevation (degrees). From the front
left of the robot, slightly above the table, so both arms and hands are visible."""
COLUMNS = 6


def render_poses(poses: Mapping[str, Sequence[float]], size: int = 256) -> dict[str, np.ndarray]:
    """Name → uint8 (size, size, 3) picture of the robot at that pose from :data:`VIEW`."""
    model = build_model(SceneConfig(image_size=(size, size)))
    data = mujoco.MjData(model)
    index = scene_index(model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = VIEW["lookat"]
    camera.distance, camera.azimuth, camera.elevation = VIEW["distance"], VIEW["azimuth"], VIEW["elevation"]
    pictures = {}
    with mujoco.Renderer(model, size, size) as renderer:
        for name, values in poses.items():
            mujoco.mj_resetData(model, data)
            data.qpos[index.qpos] = np.asarray(values, dtype=float)
            adr = index.apple_qpos.start
            data.qpos[adr : adr + 3] = apple_position("center")
            data.qpos[adr + 3 : adr + 7] = [1.0, 0.0, 0.0, 0.0]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            pictures[name] = renderer.render().copy()
    return pictures


def pose_grid_png(poses: Mapping[str, Sequence[float]], size: int = 256, title: str = "") -> bytes:
    """The labelled grid of :func:`render_poses` as PNG bytes."""
    pictures = render_poses(poses, size)
    columns = min(COLUMNS, len(pictures))
    rows = -(-len(pictures) // columns)
    fig = Figure(figsize=(2.2 * columns, 2.4 * rows + (0.4 if title else 0.0)))
    FigureCanvasAgg(fig)
    for i, (name, picture) in enumerate(pictures.items()):
        ax = fig.add_subplot(rows, columns, i + 1)
        ax.imshow(picture)
        ax.set_title(name, fontsize=10)
        ax.set_axis_off()
    if title:
        fig.suptitle(title, fontsize=12)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, metadata={"Software": None})
    return buffer.getvalue()
