"""The built-in MuJoCo PickApple simulator for the G1 with Dex3-1 hands.

Importing this package registers ``handprior/G1PickApple-v0`` with gymnasium; ``gym.make`` imports it itself when
the id names the module (gymnasium 1.x reads no entry points, see docs/architecture.md)::

    import gymnasium as gym

    env = gym.make("handprior.sim:handprior/G1PickApple-v0", cameras=("cam_high",))
"""

from handprior.sim.registration import ENV_ID, register

register()

__all__ = ["ENV_ID", "register"]
