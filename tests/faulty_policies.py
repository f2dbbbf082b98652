"""Policies with faults, for the evaluation engine's tests (loaded with ``--policy python:faulty_policies:...``).

Each wraps the scripted expert so that healthy episodes succeed, and misbehaves on the episodes whose seed is
odd, from its third query on, so one run mixes faulty and healthy episodes.
"""

from __future__ import annotations

import time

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
