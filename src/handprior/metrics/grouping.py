"""Integer codes for rows of several key columns (cells, matched episode pairs)."""

from __future__ import annotations

from typing import Sequence

import numpy as np


def group_codes(columns: Sequence[np.ndarray]) -> tuple[np.ndarray, list[tuple]]:
    """Code each row of ``columns`` by its key tuple.

    Returns ``(codes, keys)``: ``codes[i]`` indexes ``keys``, the distinct key tuples in sorted order.
    """
    if not columns:
        raise ValueError("group_codes needs at least one key column")
    n = len(columns[0])
    combined = np.zeros(n, dtype=np.int64)
    uniques = []
    for column in columns:
        values, inverse = np.unique(np.asarray(column), return_inverse=True)
        uniques.append(values)
        combined = combined * max(len(values), 1) + inverse.reshape(-1)
    if np.prod([float(max(len(v), 1)) for v in uniques]) >= 2.0**62:
        raise ValueError("too many distinct keys to code in 64 bits")
    distinct, codes = np.unique(combined, return_inverse=True)
    keys = []
    for value in distinct:
        parts = []
        for values in reversed(uniques):
            value, index = divmod(int(value), max(len(values), 1))
            parts.append(values[index].item())
        keys.append(tuple(reversed(parts)))
    return codes.reshape(-1), keys
