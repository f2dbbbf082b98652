"""Failures of a policy that the evaluation engine records as an episode status instead of crashing.

The engine maps :class:`PolicyTimeout` to status ``timeout``, :class:`PolicyConnectionLost` (and any
``ConnectionError``) to ``connection_lost`` — both infrastructure faults that a resume retries — and every other
:class:`PolicyError` to ``policy_error``; the exception message becomes the episode's error reason, so messages name the server
and what was wrong.
"""

from __future__ import annotations

from handprior.errors import HandpriorError


class PolicyError(HandpriorError):
    """A policy could not produce an action chunk for this query."""


class PolicyTimeout(PolicyError, TimeoutError):
    """The policy (e.g. a remote inference server) did not answer within its configured time."""


class PolicyConnectionLost(PolicyError, ConnectionError):
    """The connection to a policy server failed while a request was in flight."""


class PolicyProtocolError(PolicyError):
    """A policy server answered, but not with a usable reply.

    Covers malformed replies (missing action keys, wrong dtype or shape, undecodable bytes), error strings
    the server sent back (e.g. an invalid API token), refused payloads (anything that would need unpickling),
    and a server whose declared modalities cannot be served from the 28-D G1-Dex3 observation.
    """
