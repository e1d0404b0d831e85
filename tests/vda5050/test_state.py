"""States back into the TMS: projection, the acceleration estimate, age, holding.

Expected arc lengths come from the itinerary's own point(s) moved sideways along the normal,
and from a brute-force search over a dense resampling of the polyline.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from traffic_opt.tms import Itinerary
from traffic_opt.vda5050.state import StateProjector, parse_timestamp


@pytest.fixture(scope="module")
def itinerary(wh):
    _, seg = wh
    return Itinerary((seg("g0", "a4.2"),))


def state(s_xy=None, *, t=0.0, v=0.0, node=0, dist=None, driving=True, errors=()):
    stamp = f"2026-12-17T21:00:{t:06.3f}Z"
    msg = {
        "timestamp": stamp,
        "lastNodeSequenceId": 2 * node,
        "driving": driving,
        "errors": [{"errorType": e, "errorLevel": "WARNING"} for e in errors],
        "orderId": "o",
        "orderUpdateId": 0,
        "nodeStates": [],
        "velocity": {"vx": v},
    }
    if s_xy is not None:
        msg["agvPosition"] = {
            "x": float(s_xy[0]),
            "y": float(s_xy[1]),
            "theta": 0.0,
            "mapId": "map",
            "positionInitialized": True,
        }
    if dist is not None:
        msg["distanceSinceLastNode"] = dist
    return msg


def brute_force_s(it, xy):
    s = np.linspace(0, it.length_m, 200001)
    p = it.point(s)
    return float(s[np.argmin(np.hypot(*(p - xy).T))])


@pytest.mark.parametrize("s_true", [0.0, 3.3, 11.7, 20.2])
def test_projection_of_a_point_beside_the_path(itinerary, s_true):
    proj = StateProjector("A", itinerary)
    h = float(proj.route.heading(s_true))
    xy = itinerary.point(s_true) + 0.1 * np.array([-math.sin(h), math.cos(h)])
    r = proj.update(state(xy), 0.0)
    assert abs(r.s_m - brute_force_s(itinerary, xy)) < 2e-4
    if proj.route.heading(s_true - 0.2) == proj.route.heading(s_true + 0.2):  # straight here
        assert abs(r.s_m - s_true) < 1e-9 and abs(r.offset_m - 0.1) < 1e-9


def test_acceleration_is_the_backward_difference_clipped(itinerary):
    proj = StateProjector("A", itinerary, a_max_mps2=1.0)
    p = itinerary.point(1.0)
    assert proj.update(state(p, t=0.0, v=0.5), 0.0).a_mps2 == 0.0  # no previous state
    assert proj.update(state(p, t=0.5, v=0.8), 0.5).a_mps2 == pytest.approx(0.6)  # 0.3 / 0.5
    assert proj.update(state(p, t=1.0, v=2.0), 1.0).a_mps2 == 1.0  # 2.4 m/s² clipped
    assert proj.update(state(p, t=4.0, v=1.0), 4.0).a_mps2 == 0.0  # 3 s apart: no estimate
    assert proj.update(state(p, t=4.5, v=0.0), 4.5).a_mps2 == 0.0  # at rest: not braking


def test_far_position_falls_back_to_the_nodes(itinerary):
    proj = StateProjector("A", itinerary, max_offset_m=1.0)
    b = proj.route.bounds_m
    r = proj.update(state((1e3, 1e3), node=3, dist=0.25), 0.0)
    assert r.s_m == pytest.approx(b[3] + 0.25) and math.isnan(r.offset_m)
    r = proj.update(state(None, node=4), 1.0)  # no position at all
    assert r.s_m == pytest.approx(b[4])


def test_arc_length_never_goes_back(itinerary):
    proj = StateProjector("A", itinerary)
    proj.update(state(itinerary.point(5.0)), 0.0)
    assert proj.update(state(itinerary.point(4.9), t=1.0), 1.0).s_m == pytest.approx(5.0)


def test_age_advances_up_to_the_base_end(itinerary):
    proj = StateProjector("A", itinerary)
    b = proj.route.bounds_m
    proj.update(state(itinerary.point(b[2] - 0.3), v=0.5), 10.0)
    assert proj.vehicle_state(10.4, 5).s_m == pytest.approx(b[2] - 0.1)  # 0.3 - 0.5 * 0.4
    assert proj.vehicle_state(12.0, 2).s_m == pytest.approx(b[2])  # stops at the base end
    held = proj.vehicle_state(12.0, 5, held=True)
    assert (held.s_m, held.v_mps, held.a_mps2) == (pytest.approx(b[2] - 0.3), 0.0, 0.0)


def test_hold_reasons(itinerary):
    proj = StateProjector("A", itinerary, stale_after_s=3.0, stop_after_s=5.0)
    assert proj.hold_reason(0.0, 4) == "no state for ever"
    p = itinerary.point(0.5)
    proj.update(state(p, driving=False), 0.0)
    assert proj.hold_reason(1.0, 4) is None  # stopped for 1 s only
    assert proj.hold_reason(3.5, 4) == "no state for 3.5 s"
    proj.update(state(p, t=4.0, driving=False), 4.0)
    assert proj.hold_reason(5.0, 4) == "not driving"  # since 0 s, base ahead
    assert proj.hold_reason(5.0, 0) is None  # waiting at the end of its base: fine
    proj.update(state(p, t=5.0, errors=("motor",)), 5.0)
    assert proj.hold_reason(5.0, 4) == "error: motor"


def test_timestamps():
    assert parse_timestamp("1970-01-01T00:00:01.500Z") == 1.5
    assert parse_timestamp("1970-01-01T01:00:00+01:00") == 0.0
