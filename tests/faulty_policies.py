"""Policies with faults, for the evaluation engine's tests (loaded with ``--policy python:faulty_policies:...``).

Each wraps the scripted expert so that healthy episodes succeed, and misbehaves on the episodes whose seed is
odd, from its third query on, so one run mixes faulty and healthy episodes.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from handprior.sim.expert import ScriptedExpert


class _Faulty:
    def __init__(self, **options):
        self.expert = ScriptedExpert()
        self.seed = 0
        self.queries = 0

    def reset(self, seed=None):
        self.expert.reset(seed)
        self.seed = seed or 0
        self.queries = 0

    @property
    def faulty_now(self) -> bool:
        return self.seed % 2 == 1 and self.queries >= 3

    def act(self, observation):
        self.queries += 1
        chunk = self.expert.act(observation)
        return self.fault(chunk) if self.faulty_now else chunk


class NaNPolicy(_Faulty):
    def fault(self, chunk):
        chunk[2, 5] = np.nan
        return chunk


class WrongShapePolicy(_Faulty):
    def fault(self, chunk):
        return chunk[:, :27]


class RaisingPolicy(_Faulty):
    def fault(self, chunk):
        raise RuntimeError("the model crashed")


class HangingPolicy(_Faulty):
    def fault(self, chunk):
        time.sleep(120)
        return chunk


class ExitingPolicy(_Faulty):
    """Kills its own process (``os._exit``): a segfault or an OOM kill looks the same from outside."""

    def fault(self, chunk):
        os._exit(7)


class SysExitPolicy(_Faulty):
    """Raises ``SystemExit(3)``, which is not an ``Exception``."""

    def fault(self, chunk):
        sys.exit(3)


class SwallowingHangPolicy(_Faulty):
    """Hangs and swallows every ``Exception`` raised while it hangs (so an in-process timeout must not be one)."""

    def fault(self, chunk):
        for _ in range(40):
            try:
                time.sleep(1)
            except Exception:
                pass
        return chunk


class StubbornHangPolicy(_Faulty):
    """Swallows everything, ``BaseException`` included: only killing its process stops it."""

    def fault(self, chunk):
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:
            try:
                time.sleep(1)
            except BaseException:
                pass
        return chunk


class ConnectionLostPolicy(_Faulty):
    """A policy whose (remote) backend drops the connection while the file ``down_file`` exists."""

    def __init__(self, down_file="", **options):
        super().__init__(**options)
        self.down_file = down_file

    def act(self, observation):
        if os.path.exists(self.down_file):
            raise ConnectionError("connection reset by peer")
        return self.expert.act(observation)


class BatchNaNPolicy(NaNPolicy):
    """NaNPolicy with a batch method (``eval --envs-per-worker``): the batch's chunks are each episode's own."""

    @classmethod
    def act_batch(cls, policies, observations):
        return [policy.act(observation) for policy, observation in zip(policies, observations)]


class BatchRaisingPolicy(RaisingPolicy):
    """RaisingPolicy with a batch method that raises for the whole batch when one of its episodes is due to
    fail, before changing any episode's state (as the batch contract asks)."""

    @classmethod
    def act_batch(cls, policies, observations):
        if any(policy.seed % 2 == 1 and policy.queries + 1 >= 3 for policy in policies):
            raise RuntimeError("the model crashed on one episode of the batch")
        return [policy.act(observation) for policy, observation in zip(policies, observations)]


class NodeHoldingPolicy:
    """The scripted expert, holding one episode on its Ray node for as long as the test needs, with no clock.

    The first episode to start after the file ``arm`` appears in ``hold_dir`` claims the hold (creating ``held``,
    which names its Ray node) and waits in ``reset`` — outside any query deadline — until ``release`` appears. A
    test arms it, waits for ``held``, removes that node and releases: the node is removed while it runs an episode
    for certain. Unarmed (``arm`` absent), it is the scripted expert.
    """

    def __init__(self, hold_dir="", **options):
        self.expert = ScriptedExpert()
        self.dir = Path(hold_dir)

    def reset(self, seed=None):
        if (self.dir / "arm").exists() and self._claim():
            while not (self.dir / "release").exists():
                time.sleep(0.05)
        self.expert.reset(seed)

    def _claim(self) -> bool:
        """Whether this episode is the one that holds: ``held`` appears whole, with the node id, or not at all."""
        import ray

        draft = self.dir / f"held.{os.getpid()}"
        draft.write_text(ray.get_runtime_context().get_node_id())
        try:
            os.link(draft, self.dir / "held")  # atomic: exactly one episode claims the hold
            return True
        except FileExistsError:
            return False
        finally:
            draft.unlink()

    def act(self, observation):
        return self.expert.act(observation)
