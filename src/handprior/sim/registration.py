"""Registers ``handprior/G1PickApple-v0`` with gymnasium (done when :mod:`handprior` is imported)."""

ENV_ID = "handprior/G1PickApple-v0"


def register() -> None:
    import gymnasium as gym

    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="handprior.sim.env:PickAppleEnv", disable_env_checker=True)
