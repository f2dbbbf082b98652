"""handprior: diagnose and mitigate policy-induced hand priors in G1-Dex3 bimanual manipulation.

Importing the package (or any part of it, e.g. ``handprior.metrics``) loads nothing but this module: the gym
environment ``handprior/G1PickApple-v0`` is registered by ``import handprior.sim`` (docs/architecture.md).
"""

__version__ = "0.1.0"

CONTROL_HZ = 20.0
"""Control rate of the built-in simulator (policy targets per second)."""

MAX_EPISODE_STEPS = 300
"""An episode lasts at most 15 s at :data:`CONTROL_HZ`."""

STEPS_PER_QUERY = 8
"""Control steps executed per policy query unless a run says otherwise (the built-in recipe: 8 of 16 predicted
rows, docs/builtin_policy.md); the rollout settings, the built-in policy's config and training default to it, and
the early hand mode counts two hands setting off within one query as bimanual."""

PAPER_WINDOW = 120
"""The paper's decision window T, in its robot's control steps (``--window 120``; the report's window curve runs
up to it, and the run-time indecision label is judged over it)."""

IMAGE_SIZE = (128, 128)
"""(height, width) of the simulator's camera images, pixels, unless a run or a dataset asks for another size."""
MAX_IMAGE_SIDE = 2048
"""Largest camera or picture side, pixels, a command renders: beyond it the offscreen framebuffer fails (MuJoCo's
FatalError) or the frames exhaust memory."""
