"""Simulated VDA 5050 vehicles: MQTT clients that drive their released base physically.

Each :class:`SimulatedVehicle` is one MQTT client (``connection`` ONLINE on connect, retained,
QoS 1, with the last will CONNECTIONBROKEN; OFFLINE when stopped). It

- accepts an order whose first node is where it stands, and an update of its order whose
  first node is its last base node (§6.6: same ``nodeId`` and ``sequenceId``); it ignores a
  repeated update and rejects (an ``orderUpdateError`` in its state) an older one, one that is
  not stitched, or one whose node positions are not on its map within
  ``allowedDeviationXY``;
- drives the released base with the physical vehicle model of the simulation
  (:class:`~traffic_opt.sim.vehicle.PhysicalVehicle`, within ``a_max`` and ``j_max``): the base
  becomes a profile ``s(τ)`` at each edge's ``maxSpeed``, at rest at the last released node,
  which the vehicle follows at a plan clock rate ``ρ ∈ [0, 1]`` (it accelerates and brakes
  within its limits, so it lags the profile, never leads it), and it stops at the end of
  the base;
- obeys ``cancelOrder``: it stops at the first node it can still stop at within ``a_max``, then
  reports no nodes left and the action FINISHED;
- publishes its state every ``state_period_s`` (2 Hz by default) and whenever it passes a node.

The vehicles know the roadmap (a :class:`~traffic_opt.vda5050.route.Route` per vehicle: a real
AGV has its map) and locate the order's nodes on it by ``sequenceId``.
:class:`Fleet` steps many vehicles in real time in one thread.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections.abc import Sequence

import numpy as np

from ..errors import ProblemError
from ..sim.vehicle import PhysicalVehicle, VehicleLimits
from ..trajectory import Trajectory
from .orders import DEFAULTS, OrderSettings, header, node_id, topic
from .route import THETA_MAX, Route
from .schema import validate, validator

__all__ = ["Fleet", "SimulatedVehicle"]

log = logging.getLogger("traffic_opt.vda5050.vehicle")
_AT = 1e-6  # a node counts as reached this close (the physical model stops exactly on it)


class SimulatedVehicle:
    """One simulated VDA 5050 vehicle (see the module notes).

    Parameters
    ----------
    serial
        Its ``serialNumber``.
    route
        Its path as nodes and edges (its map); it starts at node 0, at rest.
    settings
        Topic settings (manufacturer, interface, mapId).
    limits
        The physical limits (``a_max``, ``j_max``).
    state_period_s
        Period of the state messages.
    """

    def __init__(
        self,
        serial: str,
        route: Route,
        *,
        settings: OrderSettings = DEFAULTS,
        limits: VehicleLimits | None = None,
        state_period_s: float = 0.5,
    ):
        self.serial, self.route, self.settings = serial, route, settings
        self.body = PhysicalVehicle(limits, s_m=float(route.bounds_m[0]))
        self.limits = self.body.limits
        self.state_period_s = float(state_period_s)
        self.order_id, self.update_id = "", 0
        self.last_node, self.base_end = 0, 0
        self.pending_nodes: dict[int, dict] = {}  # node index → node of the order, not passed
        self.pending_edges: dict[int, dict] = {}  # edge index → edge, not finished
        self.max_speed = np.array(route.v_max_mps)
        self.errors: list[dict] = []
        self.action_states: list[dict] = []
        self.failure: str | None = None
        self.cancel_id: str | None = None
        self.inbox: queue.Queue = queue.Queue()
        self.header_id = 0
        self.connection_header = -1
        self.next_state_s = 0.0
        self.arrived_s: float | None = None
        # Per base extension: (time, old end node, new end node, slack in s; see _slack).
        self.extensions: list[tuple[float, int, int, float]] = []
        self._rest_since: float | None = 0.0
        self._client = None
        validator("order"), validator("instantActions")  # built now, not on the first order
        self._stand()

    # ---- MQTT --------------------------------------------------------------------------------

    def connect(self, host: str, port: int) -> None:
        """Connect (in the background, reconnecting), with the last will CONNECTIONBROKEN."""
        import paho.mqtt.client as mqtt

        c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"vda-{self.serial}")
        c.will_set(
            self._topic("connection"),
            json.dumps(self._connection("CONNECTIONBROKEN")),
            qos=1,
            retain=True,
        )
        c.on_connect = self._on_connect
        c.on_message = lambda _c, _u, msg: self.inbox.put((msg.topic, msg.payload))
        c.reconnect_delay_set(1, 2)
        c.connect_async(host, port, keepalive=10)
        c.loop_start()
        self._client = c

    def disconnect(self) -> None:
        if self._client is not None:
            self._send("connection", self._connection("OFFLINE"), qos=1, retain=True)
            self._client.disconnect()
            self._client.loop_stop()
            self._client = None

    def _topic(self, name: str) -> str:
        return topic(self.settings, self.serial, name)

    def _on_connect(self, client, _u, _f, reason, _p) -> None:
        if reason.is_failure:
            return
        client.subscribe([(self._topic("order"), 0), (self._topic("instantActions"), 0)])
        self._send("connection", self._connection("ONLINE"), qos=1, retain=True)
        self.next_state_s = 0.0  # a state right away

    def _connection(self, state: str) -> dict:
        self.connection_header += 1
        return {
            **header(self.settings, self.serial, self.connection_header),
            "connectionState": state,
        }

    def _send(self, name: str, msg: dict, qos: int = 0, retain: bool = False) -> None:
        if self._client is not None:
            self._client.publish(self._topic(name), json.dumps(msg), qos=qos, retain=retain)

    # ---- orders and actions ------------------------------------------------------------------

    def handle(self, name: str, msg: dict) -> str | None:
        """Take one order or instantActions message; returns why it was rejected, or None."""
        try:
            validate(msg, name)
        except ProblemError as exc:  # an invalid message is reported in the state
            return self._reject(f"{name} not valid: {exc}")
        if msg["serialNumber"] != self.serial:
            return None
        if name == "instantActions":
            for action in msg["actions"]:
                self._action(action)
            return None
        return self._order(msg)

    def _reject(self, why: str) -> str:
        log.warning("vehicle %s: %s", self.serial, why)
        self.errors.append(
            {
                "errorType": "orderUpdateError",
                "errorLevel": "WARNING",
                "errorDescription": why[:200],
            }
        )
        return why

    def _order(self, msg: dict) -> str | None:
        nodes, edges = msg["nodes"], msg["edges"]
        if not nodes:
            return self._reject("order without nodes")
        first = nodes[0]["sequenceId"] // 2
        for n in nodes:
            k = n["sequenceId"] // 2
            pos = n.get("nodePosition")
            if not 0 <= k <= self.route.n_edges:
                return self._reject(f"node {n['nodeId']} is not on my route")
            if pos is not None:
                d = math.hypot(
                    pos["x"] - self.route.node_xy_m[k, 0], pos["y"] - self.route.node_xy_m[k, 1]
                )
                if d > max(pos.get("allowedDeviationXY", 0.0), 1e-3):
                    return self._reject(f"node {n['nodeId']} is {d:.3f} m off my map")
        if msg["orderId"] == self.order_id:
            if msg["orderUpdateId"] == self.update_id:
                return None  # the same update again: ignored (§6.6.4)
            if msg["orderUpdateId"] < self.update_id:
                return self._reject(f"update {msg['orderUpdateId']} is older than {self.update_id}")
            if (
                first != self.base_end
                or nodes[0]["nodeId"] != node_id(self.serial, self.base_end)
                or self.cancel_id is not None
            ):
                return self._reject(
                    f"update {msg['orderUpdateId']} does not start at my last "
                    f"base node {self.base_end}"
                )
        else:
            if self.pending_edges or self.cancel_id is not None:
                return self._reject(f"new order {msg['orderId']} while {self.order_id} runs")
            if first != self.last_node:
                return self._reject(
                    f"new order {msg['orderId']} starts at node {first}, I "
                    f"stand at node {self.last_node}"
                )
            self.pending_nodes, self.pending_edges = {}, {}
            self.errors = [e for e in self.errors if e["errorType"] != "orderUpdateError"]
        self.order_id, self.update_id = msg["orderId"], msg["orderUpdateId"]
        for n in nodes:
            self.pending_nodes[n["sequenceId"] // 2] = n
        for e in edges:
            k = e["sequenceId"] // 2
            self.pending_edges[k] = e
            if "maxSpeed" in e and e["released"]:
                self.max_speed[k] = min(float(e["maxSpeed"]), self.route.v_max_mps[k])
        self.pending_nodes = {
            k: n
            for k, n in self.pending_nodes.items()
            if k > self.last_node or (k == self.last_node and not edges)
        }
        released = [n["sequenceId"] // 2 for n in nodes if n["released"]]
        new_end = max(released) if released else self.base_end
        if msg["orderUpdateId"] > 0 and new_end > self.base_end:
            self.extensions.append((self.body.t_s, self.base_end, new_end, self._slack()))
        self.base_end = new_end
        self._profile()
        return None

    def _slack(self) -> float:
        """How long before it had to start braking for its base end an extension came: the
        time to the braking point at the current speed (stopping distance ``v²/2a_max``), or,
        standing at the base end, minus how long it has been standing there."""
        v = self.body.v_mps
        if v > 0.05:
            left = self.route.bounds_m[self.base_end] - self.body.s_m
            return float((left - v * v / (2 * self.limits.a_max_mps2)) / v)
        return -(self.body.t_s - self._rest_since) if self._rest_since is not None else 0.0

    def _action(self, action: dict) -> None:
        kind = action["actionType"]
        if kind == "cancelOrder":
            self.cancel_id = action["actionId"]
            self.base_end = self._nearest_stop()
            self._profile()
            self.action_states.append(
                {"actionId": action["actionId"], "actionType": kind, "actionStatus": "RUNNING"}
            )
        else:
            self.action_states.append(
                {
                    "actionId": action["actionId"],
                    "actionType": kind,
                    "actionStatus": "FAILED",
                    "resultDescription": "not supported",
                }
            )

    def _nearest_stop(self) -> int:
        """The first node at or after the base's start that it can still stop at."""
        v, a = self.body.v_mps, self.limits.a_max_mps2
        stop_at = self.body.s_m + v * v / (2 * a) + v * v / (2 * a) * 0.25 + 0.05
        k = int(np.searchsorted(self.route.bounds_m, stop_at - _AT, side="left"))
        return int(min(max(k, self.last_node), self.base_end))

    def fail(self, error_type: str = "simulatedFailure") -> None:
        """Inject a failure: an active error, and it stops at the next node it can."""
        self.failure = error_type
        self.errors.append({"errorType": error_type, "errorLevel": "FATAL"})
        self.base_end = self._nearest_stop()
        self._profile()

    def recover(self) -> None:
        """Clear the injected failure (it waits for a new order if its order was cancelled)."""
        self.errors = [e for e in self.errors if e["errorType"] != self.failure]
        self.failure = None

    # ---- motion ------------------------------------------------------------------------------

    def _stand(self) -> None:
        t = self.body.t_s
        self.body.set_plan(Trajectory([t, t + 1.0], np.zeros((1, 6))), s0_m=self.body.s_m, tau_s=t)

    def _profile(self) -> None:
        """The released base as a profile from here: each edge at its maxSpeed, at rest at the
        base end (a ceiling the physical vehicle follows within its limits)."""
        s, t = self.body.s_m, self.body.t_s
        b = self.route.bounds_m
        end = float(b[self.base_end])
        if end - s <= _AT:
            self._stand()
            return
        k0 = int(np.clip(np.searchsorted(b, s + _AT, side="right") - 1, 0, self.route.n_edges))
        pts = np.concatenate(([s], b[k0 + 1 : self.base_end + 1]))
        v = self.max_speed[k0 : self.base_end]
        dt = np.diff(pts) / v
        knots = t + np.concatenate(([0.0], np.cumsum(dt)))
        coeffs = np.zeros((v.size, 6))
        coeffs[:, 0] = pts[:-1] - s
        coeffs[:, 1] = v
        self.body.set_plan(Trajectory(knots, coeffs), s0_m=s, tau_s=t)

    def step(self, dt_s: float) -> bool:
        """Handle the messages that arrived, drive ``dt_s``; returns whether a node was passed
        (or the base end reached), when a state is due at once."""
        while True:
            try:
                t, payload = self.inbox.get_nowait()
            except queue.Empty:
                break
            try:
                self.handle(t.rsplit("/", 1)[-1], json.loads(payload))
            except ValueError as exc:
                self._reject(f"malformed message on {t}: {exc}")
        self.body.step(dt_s)
        if self.body.v_mps > 1e-6:
            self._rest_since = None
        elif self._rest_since is None:
            self._rest_since = self.body.t_s
        passed = False
        b = self.route.bounds_m
        while self.last_node < self.base_end and self.body.s_m >= b[self.last_node + 1] - _AT:
            self.last_node += 1
            self.pending_edges.pop(self.last_node - 1, None)
            self.pending_nodes.pop(self.last_node, None)
            passed = True
        if passed and self.cancel_id is None:
            # maxSpeed limits the speed on an edge, not the time it is reached: from every
            # node the profile starts anew where the vehicle is (the lag so far is dropped)
            self._profile()
        if (
            self.cancel_id is not None
            and self.body.v_mps <= 1e-9
            and self.body.s_m >= b[self.base_end] - _AT
        ):
            self.pending_nodes, self.pending_edges = {}, {}
            for st in self.action_states:
                if st["actionId"] == self.cancel_id:
                    st["actionStatus"] = "FINISHED"
            self.cancel_id = None
            passed = True
        if self.arrived_s is None and self.last_node == self.route.n_edges:
            self.arrived_s = self.body.t_s
        return passed

    # ---- state -------------------------------------------------------------------------------

    def state(self) -> dict:
        """The state message now (valid against the 2.1.0 schema)."""
        s, v = self.body.s_m, self.body.v_mps
        x, y = self.route.point(s)
        theta = float(np.clip(self.route.heading(s), -THETA_MAX, THETA_MAX))
        msg = {
            **header(self.settings, self.serial, self.header_id),
            "orderId": self.order_id,
            "orderUpdateId": self.update_id,
            "lastNodeId": node_id(self.serial, self.last_node),
            "lastNodeSequenceId": 2 * self.last_node,
            "distanceSinceLastNode": round(max(s - self.route.bounds_m[self.last_node], 0.0), 6),
            "nodeStates": [
                {"nodeId": n["nodeId"], "sequenceId": n["sequenceId"], "released": n["released"]}
                for _, n in sorted(self.pending_nodes.items())
            ],
            "edgeStates": [
                {"edgeId": e["edgeId"], "sequenceId": e["sequenceId"], "released": e["released"]}
                for _, e in sorted(self.pending_edges.items())
            ],
            "driving": v > 1e-3,
            "paused": False,
            "newBaseRequest": False,
            "agvPosition": {
                "x": round(float(x), 6),
                "y": round(float(y), 6),
                "theta": round(theta, 6),
                "mapId": self.settings.map_id,
                "positionInitialized": True,
            },
            "velocity": {"vx": round(v, 6), "vy": 0.0, "omega": 0.0},
            "actionStates": list(self.action_states),
            "batteryState": {"batteryCharge": 100.0, "charging": False},
            "operatingMode": "AUTOMATIC",
            "errors": list(self.errors),
            "safetyState": {"eStop": "NONE", "fieldViolation": False},
        }
        self.header_id += 1
        return msg

    def publish_state(self) -> dict:
        msg = self.state()
        self._send("state", msg)
        self.next_state_s = self.body.t_s + self.state_period_s
        return msg


class Fleet:
    """Simulated vehicles stepped in real time in one thread.

    Parameters
    ----------
    vehicles
        The vehicles (connected by :meth:`start`).
    dt_s
        Step of the physical model (wall-clock seconds).
    on_step
        Called after every step with ``(t_s, fleet)`` (e.g. a safety monitor).
    """

    def __init__(self, vehicles: Sequence[SimulatedVehicle], *, dt_s: float = 0.05, on_step=None):
        self.vehicles = list(vehicles)
        self.dt_s = float(dt_s)
        self.on_step = on_step
        self.t_s = 0.0
        self.t0_monotonic_s: float | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    def start(self, host: str, port: int) -> None:
        for v in self.vehicles:
            v.connect(host, port)
        self._thread = threading.Thread(target=self._run, name="vda-fleet", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10)
        for v in self.vehicles:
            v.disconnect()

    @property
    def arrived(self) -> bool:
        return all(v.arrived_s is not None for v in self.vehicles)

    def _run(self) -> None:
        t0 = self.t0_monotonic_s = time.monotonic()
        k = 0
        try:
            while not self._stop.is_set():
                k += 1
                for v in self.vehicles:
                    if v.step(self.dt_s) or v.body.t_s >= v.next_state_s - 1e-9:
                        v.publish_state()
                self.t_s = k * self.dt_s
                if self.on_step is not None:
                    self.on_step(self.t_s, self)
                lag = t0 + k * self.dt_s - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
        except Exception as exc:  # kept for the caller; the thread ends
            self.error = exc
            log.exception("the fleet stopped")
