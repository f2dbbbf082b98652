"""The one root of every expected failure: :class:`HandpriorError`.

An expected failure is one the user can fix — a bad flag value, a malformed file, a store that does not match the
command, a lock held by another run. Its message is one line naming the file, field or flag, the value and a fix,
and the CLI turns it (and only it) into exit 1. Any other exception is a bug and keeps its traceback.

Each part defines its own subclasses beside the code that raises them (``StoreError`` in the rollout store,
``DatasetError`` in the dataset reader, …); the two here are for errors that belong to no part in particular.
"""

from __future__ import annotations


class HandpriorError(Exception):
    """An expected failure: the message tells the user what to change. The CLI exits 1 with it."""


class InputError(HandpriorError, ValueError):
    """A value given by the user (a flag, a field of a file) is out of range, malformed or inconsistent.

    Also a ``ValueError``, so code that validates by catching ``ValueError`` keeps working."""


class UnknownNameError(HandpriorError, KeyError):
    """A name (pose, joint, task, group) that is not among the known ones; the message lists those.

    Also a ``KeyError`` (callers look names up with it); printed without ``KeyError``'s quotes."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""
