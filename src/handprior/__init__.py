"""handprior: diagnose and mitigate policy-induced hand priors in G1-Dex3 bimanual manipulation.

Importing the package (or any part of it, e.g. ``handprior.metrics``) loads nothing but this module: the gym
environment ``handprior/G1PickApple-v0`` is registered by ``import handprior.sim`` (docs/architecture.md).
"""

__version__ = "0.1.0"

CONTROL_HZ = 20.0
"""Control rate of the built-in simulator (policy targets per second)."""

MAX_EPISODE_STEPS = 300
"""An episode lasts at most 15 s at :data:`CONTROL_HZ`."""

IMAGE_SIZE = (128, 128)
"""(height, width) of the simulator's camera images, pixels, unless a run or a dataset asks for another size."""
MAX_IMAGE_SIDE = 2048
"""Largest camera or picture side, pixels, a command renders: beyond it the offscreen framebuffer fails (MuJoCo's
FatalError) or the frames exhaust memory."""
