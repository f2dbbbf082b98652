"""Registers the built-in tasks' gymnasium envs (done by ``import handprior.sim``): ``handprior/G1<NAME>-v0`` for
every task of :mod:`handprior.sim.tasks`, ``handprior/G1PickApple-v0`` the target task's."""

ENV_ID = "handprior/G1PickApple-v0"


def env_id(task: str) -> str:
    """The gymnasium id of ``task``'s env."""
    return f"handprior/G1{task}-v0"


def register() -> None:
    """Register :data:`ENV_ID` (entry point :class:`handprior.sim.env.PickAppleEnv`) once per process.

    gymnasium's passive env checker stays off: it asserts that every observation has every key of the space, and a
    step that does not render (``render_every`` > 1, ``options["cameras"]``) carries no images, so the documented
    ``render_every=8`` would fail at its first step. ``check_env`` passes on the env (``tests/test_env.py``)."""
    import gymnasium as gym

    from handprior.sim.tasks import TASKS

    for name in TASKS:
        if env_id(name) not in gym.registry:
            gym.register(
                id=env_id(name), entry_point="handprior.sim.env:PickAppleEnv", disable_env_checker=True,
                kwargs={"task": name},
            )
