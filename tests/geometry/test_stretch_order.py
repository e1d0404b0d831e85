"""``shared_stretches`` groups its join rows by (pair, δ) and arc length: by one stable
integer sort when the rows come along the routes (as the join lists them), else by a
three-key lexsort. Both must give the same stretches; here on hand-made rows: vehicle
pair 1 shares lanes 0, 1 (contiguous, δ = 2 m) and lane 3 (after a gap), pair 2 shares
lane 1 at δ = −1 m, so there are three stretches."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from traffic_opt.geometry.places import shared_stretches


def _inputs():
    lane_length = np.array([10.0, 5.0, 7.0, 4.0])
    roadmap = SimpleNamespace(lane_length_m=lane_length, lanes=[None] * 4)
    proximity = SimpleNamespace(band_m=np.array([0.5, 0.8, 0.3, 0.6]))
    # rows (pair, off_a, off_b, lane), along vehicle a's route for every pair
    rows = np.array([[1, 0.0, 2.0, 0], [1, 10.0, 12.0, 1], [1, 22.0, 24.0, 3], [2, 3.0, 2.0, 1]])
    return rows, proximity, roadmap


def _stretches(rows, proximity, roadmap):
    st, lane_w = shared_stretches(
        rows[:, 0].astype(int), rows[:, 1], rows[:, 2], rows[:, 3].astype(int), proximity, roadmap
    )
    return [tuple(np.round(x, 9)) for x in zip(*st)], lane_w


def test_stretches_by_hand_and_in_any_row_order():
    rows, proximity, roadmap = _inputs()
    got, lane_w = _stretches(rows, proximity, roadmap)
    # (pair, δ, S0, S1, w): lanes 0+1 join (S1 = 15 m, w = max(0.5, 0.8)); lane 3 alone
    assert got == [(1, 2.0, 0.0, 15.0, 0.8), (1, 2.0, 22.0, 26.0, 0.6), (2, -1.0, 3.0, 8.0, 0.8)]
    np.testing.assert_allclose(lane_w, [0.8, 0.8, 0.0, 0.6])
    shuffled = rows[[2, 3, 0, 1]]  # not along the routes: the lexsort path
    assert _stretches(shuffled, proximity, roadmap)[0] == got
