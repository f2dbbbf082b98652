"""What a GR00T ``get_action`` request carries in each request layout, and how each layout's reply is read.

State in radians, DESIGN order, split by :func:`~handprior.embodiment.group_slice` into GR00T's G1 groups; an
unbatched request has B = 1 where the layout has a batch axis (the layouts: :mod:`handprior.policies.groot`).
Only N1.6's two layouts (:data:`RESET_LAYOUTS`) know a ``reset``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from handprior.embodiment import DOF, group_slice
from handprior.policies.groot_config import Layout
from handprior.policies.groot_wire import jpeg_frame

GROOT_GROUPS: dict[str, slice] = {
    "left_arm": group_slice("left", "arm"),
    "right_arm": group_slice("right", "arm"),
    "left_hand": group_slice("left", "hand"),
    "right_hand": group_slice("right", "hand"),
}
"""GR00T's G1 state/action group names and their slices of the 28-D vector (7 joints each)."""
GROUP_WIDTH = len(range(DOF)[GROOT_GROUPS["left_arm"]])
"""Joints per group (7), read off the embodiment's layout."""
RESET_LAYOUTS: frozenset[str] = frozenset({"n1.6", "n1.6-sim"})
"""The layouts whose server keeps episode state and takes a ``reset`` at each episode's start."""


class MalformedReply(ValueError):
    """The reply to ``get_action`` is not the layout's action (the message says what is wrong)."""


@dataclass(frozen=True)
class RequestKeys:
    """What one ``get_action`` request carries, settled once per server (bare names, no prefixes)."""

    cameras: Mapping[str, str]
    state_groups: tuple[str, ...]
    language_key: str


def request_data(layout: Layout, keys: RequestKeys, state: np.ndarray, images: Mapping[str, np.ndarray],
                 task: str | list[str], jpeg_quality: int | None = None) -> dict[str, Any]:
    """The ``data`` of a ``get_action`` request in ``layout``: one observation (``state`` ``(28,)``, images
    ``(H, W, 3)``, ``task`` a string) or a batch (``(B, 28)``, ``(B, H, W, 3)``, a list of B instructions)."""
    batch = isinstance(task, list)
    if layout == "n1.6":
        lead = (lambda a: a[:, None]) if batch else (lambda a: a[None, None])
        nested = {
            "video": {target: lead(images[source]) for source, target in keys.cameras.items()},
            "state": {group: lead(state[..., GROOT_GROUPS[group]]) for group in keys.state_groups},
            "language": {keys.language_key: [[t] for t in task] if batch else [[task]]},
        }
        return {"observation": nested, "options": None}
    if layout == "n1.6-sim":  # Gr00tSimPolicyWrapper: flat keys, (B, T, ...) arrays, B instructions
        lead = (lambda a: a[:, None]) if batch else (lambda a: a[None, None])
        return {"observation": _flat(keys, state, images, task if batch else [task], lead), "options": None}
    lead = (lambda a: a[:, None]) if batch else (lambda a: a[None])  # N1.5 batches have a rank-3 state
    flat = _flat(keys, state, images, list(task) if batch else [task], lead)
    if jpeg_quality is not None:
        flat.update({f"video.{target}": [jpeg_frame(images[source], jpeg_quality)]
                     for source, target in keys.cameras.items()})
    return flat if layout == "n1.5" else {"observations": flat, "config": None}


def _flat(keys: RequestKeys, state: np.ndarray, images: Mapping[str, np.ndarray], tasks: list[str],
          lead) -> dict[str, Any]:
    flat: dict[str, Any] = {f"video.{target}": lead(images[source]) for source, target in keys.cameras.items()}
    flat.update({f"state.{group}": lead(state[..., GROOT_GROUPS[group]]) for group in keys.state_groups})
    flat[keys.language_key] = tasks
    return flat


def action_blocks(layout: Layout, reply: Any, batch: int | None) -> dict[str, np.ndarray]:
    """The reply's action groups: ``(k, 7)`` each, ``(B, k, 7)`` for a batch of B; :class:`MalformedReply`
    otherwise. N1.5 replies ``{"action.<group>": ...}``; N1.6 ``[action, info]`` with ``action`` keyed by bare
    group (``n1.6``) or ``action.<group>`` (``n1.6-sim``), always with the batch axis."""
    if layout in RESET_LAYOUTS:
        if not (isinstance(reply, list) and len(reply) == 2 and isinstance(reply[0], dict)):
            raise MalformedReply(f"expected [action, info] with action a map of arrays (layout {layout})")
        prefix = "action." if layout == "n1.6-sim" else ""
        blocks = _groups(reply[0], prefix, batch or 1)
        return blocks if batch else {group: block[0] for group, block in blocks.items()}
    if not isinstance(reply, dict):
        raise MalformedReply(f"expected a map of action.* arrays, got {type(reply).__name__}")
    return _groups(reply, "action.", batch)


def _groups(action: dict, prefix: str, batch: int | None) -> dict[str, np.ndarray]:
    missing = [f"{prefix}{group}" for group in GROOT_GROUPS if f"{prefix}{group}" not in action]
    if missing:
        raise MalformedReply(f"missing {missing} (reply keys: {sorted(map(str, action))})")
    return {group: _block(action[f"{prefix}{group}"], f"{prefix}{group}", batch) for group in GROOT_GROUPS}


def _block(value: Any, key: str, batch: int | None) -> np.ndarray:
    """An action group: ``(k, 7)``, or ``(batch, k, 7)`` when the request had a batch axis."""
    if not isinstance(value, np.ndarray):
        raise MalformedReply(f"{key} is a {type(value).__name__}, expected an ndarray")
    if value.dtype.kind != "f":
        raise MalformedReply(f"{key} has dtype {value.dtype}, expected floating point")
    expected = "(k, 7)" if batch is None else f"({batch}, k, 7)"
    lead = () if batch is None else (batch,)
    if value.ndim != len(lead) + 2 or value.shape[: len(lead)] != lead:
        raise MalformedReply(f"{key} has shape {value.shape}, expected {expected}")
    if value.shape[-1] != GROUP_WIDTH or value.shape[-2] == 0:
        raise MalformedReply(f"{key} has shape {value.shape}, expected {expected} with 7 joints")
    return value


def join_groups(blocks: Mapping[str, np.ndarray]) -> np.ndarray:
    """The ``(k, 7)`` groups as one ``(k, 28)`` float64 chunk in DESIGN order; :class:`MalformedReply` when their
    chunk lengths differ."""
    lengths = {group: block.shape[0] for group, block in blocks.items()}
    if len(set(lengths.values())) != 1:
        raise MalformedReply(f"action groups have different chunk lengths {lengths}")
    chunk = np.empty((next(iter(lengths.values())), DOF), dtype=np.float64)
    for group, block in blocks.items():
        chunk[:, GROOT_GROUPS[group]] = block
    return chunk
