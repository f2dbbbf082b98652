"""handprior: diagnose and mitigate policy-induced hand priors in G1-Dex3 bimanual manipulation."""

__version__ = "0.1.0"

CONTROL_HZ = 20.0
"""Control rate of the built-in simulator (policy targets per second)."""

MAX_EPISODE_STEPS = 300
"""An episode lasts at most 15 s at :data:`CONTROL_HZ`."""


def _register_envs() -> None:
    try:
        from handprior.sim.registration import register
    except ImportError:  # the simulator's optional pieces are missing; metrics etc. still work
        return
    register()


_register_envs()
