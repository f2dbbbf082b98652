"""The built-in MuJoCo PickApple simulator for the G1 with Dex3-1 hands.

Importing this package registers ``handprior/G1PickApple-v0`` with gymnasium::

    import gymnasium as gym
    import handprior.sim

    env = gym.make("handprior/G1PickApple-v0", cameras=("cam_high",))
"""

from handprior.sim.registration import ENV_ID, register

register()

__all__ = ["ENV_ID", "register"]
