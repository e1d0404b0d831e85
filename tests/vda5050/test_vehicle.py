"""The simulated VDA 5050 vehicle without a broker: order rules (§6.6), driving the base.

Orders are built by :func:`order_message` on a straight 10 m route of 1 m edges; what the
vehicle must do is stated by the standard (accept a stitched update, ignore a repeated one,
reject the rest) and by the physics (stop exactly at the base end, never above maxSpeed,
within a_max and j_max).
"""

from __future__ import annotations

import numpy as np
import pytest

from traffic_opt.vda5050 import Route, validate
from traffic_opt.vda5050.orders import order_message
from traffic_opt.vda5050.vehicle import SimulatedVehicle

N = 10


@pytest.fixture
def route():
    b = np.arange(N + 1.0)
    return Route("v", b, np.full(N, 1.5), [0.0, float(N)], [0.0, float(N)], [0.0, 0.0])


def order(route, update, first, end, speed=1.0, order_id="o1"):
    return order_message(
        route,
        order_id=order_id,
        order_update_id=update,
        first_node=first,
        base_end=end,
        speeds_mps=np.full(N, speed),
        header_id=update,
    )


def drive(veh, seconds, dt=0.05):
    peak_v = peak_a = peak_j = 0.0
    for _ in range(round(seconds / dt)):
        veh.step(dt)
        peak_v = max(peak_v, veh.body.v_mps)
        peak_a = max(peak_a, veh.body.peak_a_mps2)
        peak_j = max(peak_j, veh.body.peak_j_mps3)
    return peak_v, peak_a, peak_j


def test_drives_the_base_and_stops_at_its_end(route):
    veh = SimulatedVehicle("v", route)
    assert veh.handle("order", order(route, 0, 0, 4, speed=0.8)) is None
    v, a, j = drive(veh, 15.0)
    assert veh.body.s_m == pytest.approx(4.0, abs=1e-6) and veh.body.v_mps == 0.0
    assert veh.last_node == 4
    assert v <= 0.8 + 1e-9 and a <= 1.0 + 1e-9 and j <= 2.0 + 1e-9
    st = veh.state()
    validate(st, "state", strict=True)
    assert st["lastNodeSequenceId"] == 8 and not st["driving"]
    assert [n["sequenceId"] for n in st["nodeStates"]] == list(range(10, 2 * N + 1, 2))
    assert all(not n["released"] for n in st["nodeStates"])


def test_update_rules(route):
    veh = SimulatedVehicle("v", route)
    assert veh.handle("order", order(route, 0, 0, 4)) is None
    assert veh.handle("order", order(route, 0, 0, 4)) is None  # the same again: ignored
    assert "does not start at my last base node 4" in veh.handle("order", order(route, 1, 3, 6))
    assert veh.handle("order", order(route, 1, 4, 6)) is None  # stitched at node 4
    assert veh.base_end == 6
    assert "older" in veh.handle("order", order(route, 0, 0, 4))
    assert "while o1 runs" in veh.handle("order", order(route, 0, 0, 4, order_id="o2"))
    moved = order(route, 2, 6, 8)
    moved["nodes"][1]["nodePosition"]["y"] = 0.5  # off the map by more than 0.2 m
    assert "off my map" in veh.handle("order", moved)
    assert [e["errorType"] for e in veh.state()["errors"]] == ["orderUpdateError"] * 4


def test_cancel_order_stops_at_a_node_and_clears(route):
    veh = SimulatedVehicle("v", route)
    veh.handle("order", order(route, 0, 0, N, speed=1.5))
    drive(veh, 3.0)
    s, v = veh.body.s_m, veh.body.v_mps
    assert v > 0.5
    veh.handle(
        "instantActions",
        {
            "headerId": 0,
            "timestamp": "2026-12-17T21:00:00.000Z",
            "version": "2.1.0",
            "manufacturer": "traffic_opt",
            "serialNumber": "v",
            "actions": [{"actionId": "c1", "actionType": "cancelOrder", "blockingType": "HARD"}],
        },
    )
    drive(veh, 6.0)
    assert veh.body.v_mps == 0.0
    stop = veh.body.s_m
    assert stop == pytest.approx(round(stop), abs=1e-6) and s < stop < N  # on a node, ahead
    st = veh.state()
    assert st["nodeStates"] == [] and st["edgeStates"] == []
    assert st["actionStates"][0]["actionStatus"] == "FINISHED"
    # a new order from where it stands is taken
    k = round(stop)
    assert veh.handle("order", order(route, 0, k, N, order_id="o2")) is None
