"""Cosine distances between full and wrist-masked representations."""

from __future__ import annotations

import numpy as np
import pytest

from handprior.metrics.representation import cosine_distance, distance_curve, masked_distances


def test_cosine_distance_known_values():
    u = np.array([[1.0, 0.0], [1.0, 2.0], [1.0, 0.0], [0.0, 0.0]])
    v = np.array([[0.0, 3.0], [2.0, 4.0], [-2.0, 0.0], [1.0, 0.0]])
    d = cosine_distance(u, v)
    assert d[:3] == pytest.approx([1.0, 0.0, 2.0])
    assert np.isnan(d[3])


def test_masked_rows_pair_with_their_unmasked_twin():
    rng = np.random.default_rng(0)
    full = rng.normal(size=(4, 16))
    episode = np.array([0, 0, 1, 1, 0, 1, 1, 0, 1])
    t = np.array([0, 8, 0, 8, 8, 0, 8, 0, 16])
    mask = np.array(["none", "none", "none", "none", "left", "both", "left", "right", "left"])
    twin_of = {(0, 0): 0, (0, 8): 1, (1, 0): 2, (1, 8): 3}
    values = np.vstack([full, full[1] * 2, -full[2], full[3] + 0.1, full[0], rng.normal(size=16)])
    out = masked_distances(episode, t, mask, values)
    assert len(out.distance) == 4  # the masked row at t = 16 has no unmasked twin
    for e, ti, m, d in zip(out.episode, out.t, out.mask, out.distance):
        row = next(i for i in range(4, 9) if (episode[i], t[i], mask[i]) == (e, ti, m))
        assert d == pytest.approx(cosine_distance(values[row], full[twin_of[(e, ti)]]))
    assert sorted(out.distance.round(6).tolist())[:2] == [0.0, 0.0]  # scaled copy and exact copy


def test_distance_curve_averages_over_episodes():
    t_values, mean, n = distance_curve(np.array([0, 8, 0, 8, 16]), np.array([0.1, 0.2, 0.3, np.nan, 0.5]))
    assert t_values.tolist() == [0, 8, 16]
    assert mean == pytest.approx([0.2, 0.2, 0.5]) and n.tolist() == [2, 1, 1]
