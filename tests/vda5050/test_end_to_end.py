"""End to end: 4 simulated VDA 5050 vehicles on a warehouse, driven by the master control
through a real mosquitto broker, until all arrive.

Asserted: every message validates against the official 2.1.0 schema and the strict variant;
the §6.6 rules hold for every order each vehicle got (edges = nodes − 1, consecutive
sequence ids, base before horizon, each update stitched onto the last base node); the safety
monitor (positions only) sees no collision; every vehicle arrives within the stated tolerance
of the first plan that had the whole fleet (``LATE_S`` later at most, ``EARLY_S`` earlier at
most: the vehicles cannot beat a maxSpeed that is the Step-1 speed, and lose time accelerating
within a_max/j_max and waiting at gates for states).
"""

from __future__ import annotations

import json
import threading

import numpy as np
import paho.mqtt.client as mqtt

from traffic_opt.sim import SafetyMonitor
from traffic_opt.tms import TMS, Itinerary
from traffic_opt.vda5050 import validate
from traffic_opt.vda5050.master import MasterControl
from traffic_opt.vda5050.vehicle import Fleet, SimulatedVehicle

LATE_S, EARLY_S = 7.0, 0.5  # measured +3.1 to +5.0 s; 2 s more for a loaded machine
TASKS = {"A": ("g0", "a3.0"), "B": ("g1", "a4.0"), "C": ("g2", "a1.0"), "D": ("g3", "a2.0")}


def seq_items(msg):
    return [x for pair in zip(msg["nodes"], [*msg["edges"], None]) for x in pair if x]


def check_orders(msgs):
    """§6.6 on one vehicle's orders in the order they were sent."""
    prev = {}
    for m in msgs:
        items = seq_items(m)
        assert len(m["edges"]) == len(m["nodes"]) - 1
        seq = [x["sequenceId"] for x in items]
        assert seq == list(range(seq[0], seq[0] + len(seq)))
        released = [x["released"] for x in items]
        nb = sum(released)
        assert released == [True] * nb + [False] * (len(items) - nb) and nb % 2 == 1
        key = (m["orderId"], m["orderUpdateId"])
        if m["orderId"] in prev and key != prev[m["orderId"]][0]:
            (_, last_id, last_seq) = prev[m["orderId"]]
            assert m["orderUpdateId"] == prev[m["orderId"]][0][1] + 1
            assert (m["nodes"][0]["nodeId"], m["nodes"][0]["sequenceId"]) == (last_id, last_seq)
        last = items[nb - 1]
        prev[m["orderId"]] = (key, last["nodeId"], last["sequenceId"])


def test_four_vehicles_through_the_broker(broker, wh):
    rm, seg = wh
    its = {k: Itinerary((seg(*v),)) for k, v in TASKS.items()}
    master = MasterControl(TMS(rm), its, host=broker.host, port=broker.port, check_outgoing=True)
    vehicles = [SimulatedVehicle(k, master.vehicles[k].route) for k in its]
    monitor = SafetyMonitor(0.6)
    seen, lock = [], threading.Lock()

    def watch(t, fleet):
        monitor.step(
            t,
            [v.serial for v in fleet.vehicles],
            np.array([v.route.point(v.body.s_m) for v in fleet.vehicles]),
        )

    fleet = Fleet(vehicles, on_step=watch)

    # every message on the broker (orders, states, connections)
    def record(_c, _u, msg):
        with lock:
            seen.append((msg.topic, json.loads(msg.payload)))

    spy = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="spy")
    spy.on_message = record
    spy.connect(broker.host, broker.port)
    spy.subscribe("uagv/v2/traffic_opt/#", 1)
    spy.loop_start()
    master.start()
    fleet.start(broker.host, broker.port)
    try:
        done = master.run(t_max_s=55.0)
    finally:
        fleet.stop()
        master.stop()
        spy.loop_stop()
    assert fleet.error is None
    assert done, {v.serial: v.last_node for v in vehicles}
    assert not monitor.report().collisions
    # every message on the wire: official and strict schema
    names = set()
    for topic, msg in seen:
        name = topic.rsplit("/", 1)[1]
        names.add(name)
        validate(msg, name)
        validate(msg, name, strict=True)
    assert names == {"order", "state", "connection"}
    for serial in its:
        check_orders([m for t, m in master.sent if t.endswith(f"/{serial}/order")])
    # arrivals against the first plan with the whole fleet (one clock: monotonic)
    off = fleet.t0_monotonic_s - master.clock_origin_s
    for v in vehicles:
        err = v.arrived_s + off - master.planned_arrival_s[v.serial]
        assert -EARLY_S <= err <= LATE_S, (v.serial, err)
