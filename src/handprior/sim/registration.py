"""Registers ``handprior/G1PickApple-v0`` with gymnasium (done by ``import handprior.sim``)."""

ENV_ID = "handprior/G1PickApple-v0"


def register() -> None:
    """Register :data:`ENV_ID` (entry point :class:`handprior.sim.env.PickAppleEnv`) once per process."""
    import gymnasium as gym

    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="handprior.sim.env:PickAppleEnv", disable_env_checker=True)
