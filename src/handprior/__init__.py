"""handprior: diagnose and mitigate policy-induced hand priors in G1-Dex3 bimanual manipulation.

Importing the package (or any part of it, e.g. ``handprior.metrics``) loads nothing but this module: the gym
environment ``handprior/G1PickApple-v0`` is registered by ``import handprior.sim`` (docs/architecture.md).
"""

__version__ = "0.1.0"

CONTROL_HZ = 20.0
"""Control rate of the built-in simulator (policy targets per second)."""

MAX_EPISODE_STEPS = 300
"""An episode lasts at most 15 s at :data:`CONTROL_HZ`."""
