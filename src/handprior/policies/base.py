"""The policy contract every policy adapter implements.

A policy sees an observation in LeRobot's gym convention::

    {"agent_pos": float32[28],                      # joint state q_t, radians, DESIGN layout
     "pixels": {"cam_high": uint8[H, W, 3], ...},   # only the cameras rendered for this query
     "task": str}                                    # the language instruction

and returns an action chunk: a float array of shape ``(k, 28)`` of *absolute* joint position targets
(radians). The runner executes the first ``steps_per_query`` rows, then queries again.

A policy may declare ``cameras``, a tuple of the camera names it reads (``()`` for one that reads none, like the
scripted expert); the runner then renders only those of the run's cameras. Without it, every camera is rendered.
"""

from __future__ import annotations

from typing import Any, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

Observation = Mapping[str, Any]

SCRIPTED_EXPERT_MODULE = "handprior.sim.expert"
"""The module of the scripted expert, named once. ``policies`` may not import ``sim`` (docs/architecture.md), not
even inside a function, so the expert is reached the way every registry factory is: by this import path, resolved
inside the worker when a policy is built (the ``scripted`` kind in ``registry.py``, the controls in
``controls.py``). Parsing a spec therefore never loads the simulator."""


@runtime_checkable
class Policy(Protocol):
    """What the evaluation engine runs."""

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (clear any history).

        A policy with randomness reseeds it from ``seed`` (the episode's seed), so an episode's result does not
        depend on which worker ran it or in what order.
        """

    def act(self, observation: Observation) -> np.ndarray:
        """An action chunk ``(k, 28)`` of absolute joint targets for this observation."""


@runtime_checkable
class RepresentationPolicy(Policy, Protocol):
    """A policy that also exposes its internal representations for the wrist-mask analysis.

    It may also define ``representations_many(observations) -> list[dict]``, the same for several observations
    at once; the runner then passes each query's observation with its wrist-masked copies in one call (always
    the same number, so a batched computation stays deterministic).
    """

    def representations(self, observation: Observation) -> dict[str, np.ndarray]:
        """Named arrays for this observation, e.g. ``visual``, ``token``, ``action``.

        Must not change the policy's state: the runner calls it on masked copies of an observation.
        """


class BatchPolicy(Policy, Protocol):
    """A policy class that answers the observations of several episodes in one query (``eval
    --envs-per-worker K``, where a worker steps K episodes side by side).

    The worker holds one instance per episode (each reset for its episode, keeping that episode's state) and
    calls ``type(policies[0]).act_batch(policies, observations)`` — define it as a ``classmethod`` or
    ``staticmethod`` — with the instances of one policy and their observations. It returns one chunk per
    observation, *the chunks* ``policies[i].act(observations[i])`` *would return*: an episode must not depend
    on which episodes share its worker. A policy class without ``act_batch`` is asked one episode at a time.

    If ``act_batch`` raises, the runner asks each episode again with ``act``, so the fault fails only the
    episode that causes it: an ``act_batch`` that raises must not have changed any episode's state. A timeout
    or a lost connection fails every episode of the batch (both are re-run on resume).
    """

    @classmethod
    def act_batch(cls, policies: Sequence[Policy], observations: Sequence[Observation]) -> Sequence[np.ndarray]:
        """One ``(k, 28)`` chunk per observation; ``policies[i]`` is the instance of ``observations[i]``'s episode."""


def reset_policy(policy: Policy, seed: int | None) -> None:
    """``policy.reset(seed=seed)``, or ``policy.reset()`` for a policy written against a contract without the seed."""
    import inspect

    if "seed" in inspect.signature(policy.reset).parameters:
        policy.reset(seed=seed)
    else:
        policy.reset()
