"""The commit rule: a vehicle that can no longer stop before a zone goes first there.

Two vehicles approach a crossing: A at 1.5 m/s (a = 0) some ``room`` before its zone, B at
rest 0.05 m before its own. First-come-first-served by free-flow entry (order improvement
off) lets B cross first. A's jerk-limited stop at a_max = 1 m/s², j_max = 2 m/s³ lasts
``T = v/a + a/j = 2`` s and covers ``v T/2 = 1.5`` m (point-symmetric about its middle); at
2.5 m/s² the jerk limit caps the deceleration at ``sqrt(j v) = 1.73`` m/s² (a triangle of
``2 sqrt(v/j) = 1.73`` s), so it covers ``1.5 · 1.73 / 2 = 1.299`` m. With 1.2 m of room A is
committed either way; with 1.4 m only at a_max.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.sim.traces import crossing_itineraries
from traffic_opt.errors import ProblemError
from traffic_opt.tms import GATE_MARGIN_M, TMS, VehicleState


@pytest.fixture(scope="module")
def crossing():
    rm, its = crossing_itineraries()
    return rm, its["A"], its["B"]


def first_of(tms, its, room_m):
    it_a, it_b = its
    # the zone starts at segment 8 of A's itinerary and 4 of B's (the zone table)
    states = [
        VehicleState("A", it_a, it_a.bounds_m[8] - room_m, 1.5, 0.0),
        VehicleState("B", it_b, it_b.bounds_m[4] - 0.05, 0.0, 0.0),
    ]
    (conflict,) = tms.horizon(0.0, states).problem.conflicts
    rec = tms.tick(0.0, states)
    assert rec.ok
    (row,) = tms.active.precedence
    return tms.active.ids[row[0]], conflict.segments[0][0]


@pytest.mark.parametrize(
    ("options", "room_m", "first", "a_from"),
    [
        ({}, 1.2, "A", 0),  # 1.5 m > 1.2 m: committed, its zone from now on
        ({}, 1.4, "A", 0),  # 1.5 m > 1.4 m
        ({"brake_mps2": 2.5}, 1.2, "A", 0),  # 1.299 m > 1.2 m
        ({"brake_mps2": 2.5}, 1.4, "B", 2),  # 1.299 m < 1.4 m − 1 mm: B first, A waits
        ({"a_max_mps2": None, "j_max_mps3": None}, 1.2, "B", 2),  # no limits: rule off
    ],
)
def test_a_vehicle_too_fast_to_stop_before_a_zone_goes_first(
    crossing, options, room_m, first, a_from
):
    rm, *its = crossing
    tms = TMS(rm, order_budget_s=0, **options)
    assert first_of(tms, its, room_m) == (first, a_from)


def test_the_rule_measures_to_the_gate_before_the_entry(crossing):
    """A stop of exactly the room to the gate (entry − GATE_MARGIN_M) is not committed; a
    micrometre per second faster is. v from ``v (v/a + a/j) / 2 = d``, with a = 1, j = 2:
    ``v = (−1/2 + sqrt(1/4 + 8 d)) / 2``."""
    rm, *its = crossing
    d = 1.2 - GATE_MARGIN_M
    v = (-0.5 + np.sqrt(0.25 + 8 * d)) / 2
    it_a, it_b = its
    tms = TMS(rm)
    for dv, a_from in ((-1e-6, 2), (1e-6, 0)):
        states = [
            VehicleState("A", it_a, it_a.bounds_m[8] - 1.2, v + dv, 0.0),
            VehicleState("B", it_b, it_b.bounds_m[4] - 0.05, 0.0, 0.0),
        ]
        (conflict,) = tms.horizon(0.0, states).problem.conflicts
        assert conflict.segments[0][0] == a_from


def test_a_bad_braking_is_refused(crossing):
    rm, *_ = crossing
    with pytest.raises(ProblemError, match="brake_mps2"):
        TMS(rm, brake_mps2=0.0)
