"""The master control over a real mosquitto broker: bad input and a broker that goes away.

A scripted MQTT client stands in for the vehicles: it publishes hand-written states (valid
against the official schema, or deliberately not) and records the orders it gets.
"""

from __future__ import annotations

import json
import logging
import threading
import time

import paho.mqtt.client as mqtt
import pytest

from traffic_opt.tms import TMS, Itinerary
from traffic_opt.vda5050 import validate
from traffic_opt.vda5050.master import MasterControl
from traffic_opt.vda5050.orders import timestamp

PREFIX = "uagv/v2/traffic_opt"


def state(serial, header_id, *, node=0, xy=None, order_id="", update=0):
    msg = {
        "headerId": header_id,
        "timestamp": timestamp(),
        "version": "2.1.0",
        "manufacturer": "traffic_opt",
        "serialNumber": serial,
        "orderId": order_id,
        "orderUpdateId": update,
        "lastNodeId": "",
        "lastNodeSequenceId": 2 * node,
        "nodeStates": [],
        "edgeStates": [],
        "driving": False,
        "actionStates": [],
        "batteryState": {"batteryCharge": 100.0, "charging": False},
        "operatingMode": "AUTOMATIC",
        "errors": [],
        "safetyState": {"eStop": "NONE", "fieldViolation": False},
    }
    if xy is not None:
        msg["agvPosition"] = {
            "x": float(xy[0]),
            "y": float(xy[1]),
            "theta": 0.0,
            "mapId": "map",
            "positionInitialized": True,
        }
    validate(msg, "state", strict=True)
    return msg


class Script:
    """A plain MQTT client: publishes raw payloads, keeps the orders it receives."""

    def __init__(self, broker):
        self.orders: list[dict] = []
        self.lock = threading.Lock()
        self.c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="script")
        self.c.on_connect = lambda c, *_: c.subscribe(f"{PREFIX}/+/order", 0)
        self.c.on_message = self._got
        self.c.reconnect_delay_set(1, 2)
        self.c.connect(broker.host, broker.port)
        self.c.loop_start()

    def _got(self, _c, _u, msg):
        with self.lock:
            self.orders.append(json.loads(msg.payload))

    def send(self, serial, payload, name="state"):
        data = payload if isinstance(payload, (str, bytes)) else json.dumps(payload)
        self.c.publish(f"{PREFIX}/{serial}/{name}", data, qos=1).wait_for_publish(5)

    def close(self):
        self.c.disconnect()
        self.c.loop_stop()


def wait_for(cond, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


@pytest.fixture
def fleet(wh):
    rm, seg = wh
    return rm, {"A": Itinerary((seg("g0", "a4.2"),)), "B": Itinerary((seg("g1", "a1.3"),))}


@pytest.fixture
def master(broker, fleet):
    rm, its = fleet
    m = MasterControl(
        TMS(rm), its, host=broker.host, port=broker.port, resend_after_s=0.5, check_outgoing=True
    )
    m.start()
    assert wait_for(lambda: m.connected)
    yield m
    m.stop()


def test_bad_input_gives_a_log_line_and_changes_nothing(broker, fleet, master, caplog):
    caplog.set_level(logging.INFO, logger="traffic_opt.vda5050")
    _, its = fleet
    script = Script(broker)
    try:
        p0 = its["A"].point(0.0)
        script.send("A", b"{not json")
        script.send("Z", state("Z", 0))
        script.send("A", state("A", 5, xy=p0))
        script.send("A", state("A", 3, xy=p0))  # older than 5
        bad = state("A", 6, xy=p0)
        del bad["driving"]
        script.send("A", bad)
        script.send("B", state("A", 0))  # topic and serialNumber disagree
        assert wait_for(lambda: master.inbox.qsize() >= 6)
        master.step(master.now())
        text = caplog.text
        assert "malformed JSON on uagv/v2/traffic_opt/A/state" in text
        assert "state for unknown vehicle 'Z'" in text
        assert "out-of-order state from A: headerId 3 after 5; dropped" in text
        assert "invalid state message on uagv/v2/traffic_opt/A/state" in text and "driving" in text
        assert "state for unknown vehicle 'B' (serialNumber 'A')" in text
        assert [m["headerId"] for _, m in master.received] == [5]
        # the one good state was used: A (known, placed at its start) gets its first order
        assert wait_for(lambda: any(o["serialNumber"] == "A" for o in script.orders))
        order = next(o for o in script.orders if o["serialNumber"] == "A")
        validate(order, "order", strict=True)
        assert order["nodes"][0]["sequenceId"] == 0 and order["orderUpdateId"] == 0
        assert not any(o["serialNumber"] == "B" for o in script.orders)  # B sent nothing valid
    finally:
        script.close()


def test_a_broker_that_goes_away_and_comes_back(broker, fleet, master, caplog):
    """The order published while the broker is down is lost (QoS 0, as §6.2 says); the
    vehicle's next state still reports no order, so the master sends it again."""
    caplog.set_level(logging.INFO, logger="traffic_opt.vda5050")
    _, its = fleet
    script = Script(broker)
    try:
        script.send("A", state("A", 0, xy=its["A"].point(0.0)))
        assert wait_for(lambda: master.inbox.qsize() >= 1)
        broker.stop()
        assert wait_for(lambda: not master.connected)
        master.step(master.now())  # the first order goes out into the void
        assert [m["orderUpdateId"] for t, m in master.sent if t.endswith("/order")] == [0]
        broker.start()
        assert wait_for(lambda: master.connected, 15.0)
        assert wait_for(lambda: script.c.is_connected(), 15.0)
        time.sleep(0.3)  # the script's subscription is renewed on its reconnect
        assert not script.orders
        script.send("A", state("A", 1, xy=its["A"].point(0.0)))  # still without an order
        assert wait_for(lambda: master.inbox.qsize() >= 1)
        master.step(master.now())
        assert wait_for(lambda: len(script.orders) == 1)
        assert script.orders[0]["orderId"] == "A-order-1"
        assert script.orders[0]["orderUpdateId"] == 0
        text = caplog.text
        assert text.index("lost the broker") < text.index("connected to broker")
        assert "sent again (it reports '' update 0)" in text
    finally:
        script.close()


def test_cli_run_without_vehicles_is_incomplete(broker, capsys):
    from traffic_opt.cli import main

    rc = main(
        [
            "vda5050",
            "run",
            "--broker",
            f"{broker.host}:{broker.port}",
            "--agvs",
            "2",
            "--t-max",
            "1.5",
        ]
    )
    out = capsys.readouterr()
    assert rc == 5, out
    assert "incomplete after 1.5 s: agv0, agv1 did not arrive" in out.out


def test_cli_run_bad_broker_address(capsys):
    from traffic_opt.cli import main

    assert main(["vda5050", "run", "--broker", "host:99999"]) == 2
    assert "--broker" in capsys.readouterr().err


def test_cli_vehicles_without_master_is_incomplete(broker, capsys):
    from traffic_opt.cli import main

    rc = main(
        [
            "vda5050",
            "vehicles",
            "--broker",
            f"{broker.host}:{broker.port}",
            "--agvs",
            "2",
            "--t-max",
            "1.5",
        ]
    )
    out = capsys.readouterr()
    assert rc == 5, out
    assert "agv0: did not arrive" in out.out and "incomplete after 1.5 s" in out.out


@pytest.mark.slow
def test_cli_master_and_vehicles_complete_a_random_mission(broker, capsys):
    """The two commands a user runs, against one broker (about 60 s of real time)."""
    from traffic_opt.cli import main

    where = f"{broker.host}:{broker.port}"
    rcs = {}
    master = threading.Thread(
        target=lambda: rcs.setdefault(
            "run", main(["vda5050", "run", "--broker", where, "--agvs", "3", "--t-max", "120"])
        )
    )
    master.start()
    rcs["vehicles"] = main(
        ["vda5050", "vehicles", "--broker", where, "--agvs", "3", "--t-max", "120"]
    )
    master.join(30)
    out = capsys.readouterr().out
    assert rcs == {"vehicles": 0, "run": 0}, out
    assert "every vehicle arrived" in out and "no collision" in out


def test_a_vehicle_that_drops_off_is_held_by_its_last_will(broker, fleet, master, caplog):
    """The vehicle's socket dies without a DISCONNECT: the broker publishes its last will
    (connection CONNECTIONBROKEN), and the master control holds the vehicle."""
    from traffic_opt.vda5050.vehicle import SimulatedVehicle

    caplog.set_level(logging.INFO, logger="traffic_opt.vda5050")
    veh = SimulatedVehicle("A", master.vehicles["A"].route)
    veh.connect(broker.host, broker.port)
    assert wait_for(lambda: veh._client is not None and veh._client.is_connected())
    veh.publish_state()
    assert wait_for(lambda: master.inbox.qsize() >= 2)  # ONLINE and the state
    master.step(master.now())
    assert master.vehicles["A"].connection == "ONLINE" and master.vehicles["A"].hold is None
    client = veh._client
    client.loop_stop()
    client.socket().close()  # no DISCONNECT: the broker sends the will
    veh._client = None
    assert wait_for(lambda: master.inbox.qsize() >= 1)
    master.step(master.now())
    assert master.vehicles["A"].connection == "CONNECTIONBROKEN"
    assert master.vehicles["A"].hold == "connection CONNECTIONBROKEN"
    assert "vehicle A: holds (connection CONNECTIONBROKEN)" in caplog.text
