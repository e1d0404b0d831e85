"""The VDA 5050 master control: the TMS every period, orders released gate by gate, over MQTT.

The loop (:meth:`MasterControl.step`, every ``period_s``)
---------------------------------------------------------
1. Take the messages that arrived (the MQTT thread only queues them). A message is used only
   if it is JSON, valid against the 2.1.0 schema, for a known vehicle (topic and
   ``serialNumber`` agree) and newer than the last one of that vehicle (``headerId``
   increasing; a ``connection`` ONLINE starts a new count). Anything else is logged on
   ``traffic_opt.vda5050`` with the reason and dropped; nothing else changes.
2. Project the states (:class:`~traffic_opt.vda5050.state.StateProjector`) and tick the TMS.
   A vehicle that holds (no state, an error, not driving, or its connection lost) is planned
   standing.
3. Decide every zone: a vehicle that has reported its exit node is done with it; a vehicle
   whose released base enters the zone, or that stands in it (one not heard of yet stands at
   its start), keeps it (the base cannot be changed, §6.6.2), even if
   the new plan would have the other go first; a held vehicle goes second; otherwise the
   active plan's crossing order decides (else the last decision, else the vehicle nearer to
   the zone).
4. Release: every vehicle's base runs to its next *gate*, the entry node of the first zone it
   goes second in whose first vehicle has not yet reported its exit node (or to its end). When
   the gate moves on, an order update stitched onto the last base node is published
   (``maxSpeed`` from the plan's Step-1 speeds). A vehicle that reports another order or an
   older ``orderUpdateId`` than the one sent gets it again: QoS 0 messages lost while the
   broker was away are not lost for good.
5. A held vehicle that still reports (error, not driving) gets ``cancelOrder``: once it reports
   no nodes left, its base ends where it stands and the others may take the zones it was
   released into. When it recovers it gets a new order (a new ``orderId``) from its last node.
"""

from __future__ import annotations

import itertools
import json
import logging
import queue
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import ProblemError
from ..tms import TMS, Itinerary, TickRecord, zone_table
from .orders import DEFAULTS, OrderSettings, header, order_message, topic
from .route import Route
from .schema import validate, validator
from .state import StateProjector

__all__ = ["MasterControl", "Vehicle"]

log = logging.getLogger("traffic_opt.vda5050")


@dataclass(eq=False)
class Vehicle:
    """What the master control keeps of one vehicle (mutable: it is the loop's memory)."""

    serial: str
    itinerary: Itinerary
    projector: StateProjector
    route: Route
    speeds_mps: np.ndarray
    order_id: str = ""
    update_id: int = -1
    base_end: int = 0
    first_node: int = 0
    last_header: int = -1
    connection: str = ""
    sent: dict | None = None
    sent_s: float = -np.inf
    cancel_sent: bool = False
    cancelled: bool = False
    orders: int = 0
    hold: str | None = None
    arrived: bool = False
    headers: dict = field(default_factory=lambda: {"order": 0, "instantActions": 0})


class MasterControl:
    """A VDA 5050 master control for a fleet on fixed itineraries.

    Parameters
    ----------
    tms
        The traffic manager (its ``period_s`` is the loop's period).
    itineraries
        ``{serialNumber: Itinerary}``; a vehicle starts at the beginning of its itinerary.
    host, port
        The MQTT broker.
    settings
        Topic and order settings (manufacturer, interface, mapId, deviations).
    stale_after_s, stop_after_s
        See :meth:`StateProjector.hold_reason
        <traffic_opt.vda5050.state.StateProjector.hold_reason>`.
    client_id
        The MQTT client id.
    release_period_s
        How often :meth:`run` looks at the states to release (a gate opens within this of
        the state that opens it; the TMS itself ticks every ``tms.period_s``).
    resend_after_s
        A vehicle that still reports an older order this long after it was sent gets it
        again.
    check_outgoing
        Check every message sent against the official schema (the tests do; an order of a
        140-node route costs about 40 ms with jsonschema, so it is off by default). States
        received are always checked, their long arrays of node, edge and action states only
        as arrays of objects (:func:`~traffic_opt.vda5050.schema.light_schema`: 5x faster).
    """

    def __init__(
        self,
        tms: TMS,
        itineraries: Mapping[str, Itinerary],
        *,
        host: str = "127.0.0.1",
        port: int = 1883,
        settings: OrderSettings = DEFAULTS,
        stale_after_s: float = 3.0,
        stop_after_s: float = 5.0,
        client_id: str = "traffic_opt-master",
        release_period_s: float = 0.1,
        resend_after_s: float = 1.5,
        check_outgoing: bool = False,
    ):
        if not itineraries:
            raise ProblemError("no vehicles", "itineraries")
        self.tms, self.settings = tms, settings
        self.host, self.port, self.client_id = host, int(port), client_id
        self.release_period_s, self.resend_after_s = float(release_period_s), float(resend_after_s)
        self.check_outgoing = bool(check_outgoing)
        for topic_, light in (("state", True), ("connection", False), ("order", False)):
            validator(topic_, light=light)  # built now, not on the first message
        self.vehicles: dict[str, Vehicle] = {}
        for serial, it in itineraries.items():
            proj = StateProjector(
                serial,
                it,
                a_max_mps2=tms.a_max_mps2 or 1.0,
                stale_after_s=stale_after_s,
                stop_after_s=stop_after_s,
            )
            self.vehicles[serial] = Vehicle(
                serial, it, proj, proj.route, np.array(proj.route.v_max_mps)
            )
        self.ids = tuple(self.vehicles)
        its = [v.itinerary for v in self.vehicles.values()]
        self.zones = zone_table(its, tms.roadmap, tms.proximity, follow_tile_m=tms.follow_tile_m)
        self._decided: dict[int, int] = {}  # zone row → index of the vehicle that goes first
        self.inbox: queue.Queue = queue.Queue()
        self.sent: list[tuple[str, dict]] = []  # every message published, in order
        self.received: list[tuple[str, dict]] = []  # every message used
        self.records: list[TickRecord] = []
        self.connected = False
        self._client = None
        self._ids = itertools.count()
        self._t0 = time.monotonic()
        # Arrival times (the loop's clock) of the first plan that had every vehicle.
        self.planned_arrival_s: dict[str, float] | None = None
        self._stopping = False

    def now(self) -> float:
        """The loop's clock: seconds since the master control was made (monotonic)."""
        return time.monotonic() - self._t0

    @property
    def clock_origin_s(self) -> float:
        """``time.monotonic()`` at the loop's time 0."""
        return self._t0

    # ---- MQTT --------------------------------------------------------------------------------

    def _topic(self, serial: str, name: str) -> str:
        return topic(self.settings, serial, name)

    def start(self) -> None:
        """Connect to the broker (in the background, reconnecting whenever it is lost)."""
        import paho.mqtt.client as mqtt

        c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=self.client_id)
        c.on_connect = self._on_connect
        c.on_subscribe = self._on_subscribe
        c.on_disconnect = self._on_disconnect
        c.on_message = lambda _c, _u, msg: self.inbox.put((msg.topic, msg.payload, self.now()))
        c.reconnect_delay_set(1, 2)
        c.connect_async(self.host, self.port, keepalive=10)
        c.loop_start()
        self._client = c

    def stop(self) -> None:
        if self._client is not None:
            self._stopping = True
            self._client.disconnect()
            self._client.loop_stop()
            self._client = None

    def _on_connect(self, client, _userdata, _flags, reason, _props) -> None:
        if reason.is_failure:
            log.warning("broker %s:%d refused the connection: %s", self.host, self.port, reason)
            return
        base = f"{self.settings.interface}/v2/{self.settings.manufacturer}/+"
        client.subscribe([(f"{base}/state", 0), (f"{base}/connection", 1)])
        log.info("connected to broker %s:%d", self.host, self.port)

    def _on_subscribe(self, _client, _userdata, _mid, reasons, _props) -> None:
        # connected means receiving: a state published between CONNACK and SUBACK is lost
        failed = [r for r in reasons if r.is_failure]
        if failed:
            log.warning("broker %s:%d refused the subscriptions: %s", self.host, self.port,
                        failed)
            return
        self.connected = True

    def _on_disconnect(self, _client, _userdata, _flags, reason, _props) -> None:
        self.connected = False
        if self._stopping:
            log.info("disconnected from broker %s:%d", self.host, self.port)
            return
        log.warning("lost the broker %s:%d (%s); reconnecting", self.host, self.port, reason)

    def publish(self, serial: str, name: str, msg: dict) -> None:
        """Publish one message (QoS 0, §6.2), checked against the schema if
        ``check_outgoing``; kept in :attr:`sent`."""
        if self.check_outgoing:
            validate(msg, name)
        self.sent.append((self._topic(serial, name), msg))
        if self._client is not None:
            self._client.publish(self._topic(serial, name), json.dumps(msg), qos=0)

    # ---- incoming ----------------------------------------------------------------------------

    def receive(self, topic_: str, payload: bytes, received_s: float) -> bool:
        """Use one message (see the module notes); ``False`` (and a log line) if dropped."""
        parts = topic_.split("/")
        name = parts[-1] if parts else ""
        serial = parts[-2] if len(parts) >= 2 else ""
        try:
            msg = json.loads(payload)
        except (ValueError, UnicodeDecodeError) as exc:
            log.warning("malformed JSON on %s: %s; dropped", topic_, exc)
            return False
        try:
            validate(msg, name, light=name == "state")
        except ProblemError as exc:
            log.warning("invalid %s message on %s: %s; dropped", name, topic_, exc)
            return False
        v = self.vehicles.get(serial)
        if v is None or msg["serialNumber"] != serial:
            log.warning(
                "%s for unknown vehicle %r (serialNumber %r) on %s; dropped",
                name,
                serial,
                msg["serialNumber"],
                topic_,
            )
            return False
        if name == "connection":
            v.connection = msg["connectionState"]
            if v.connection == "ONLINE":
                v.last_header = -1  # a new session counts its headers anew
            log.info("vehicle %s: connection %s", serial, v.connection)
            self.received.append((topic_, msg))
            return True
        if msg["headerId"] <= v.last_header:
            log.warning(
                "out-of-order state from %s: headerId %d after %d; dropped",
                serial,
                msg["headerId"],
                v.last_header,
            )
            return False
        v.last_header = msg["headerId"]
        v.projector.update(msg, received_s)
        self.received.append((topic_, msg))
        return True

    def drain(self) -> int:
        """Use every queued message; returns how many were used."""
        n = 0
        while True:
            try:
                t, p, r = self.inbox.get_nowait()
            except queue.Empty:
                return n
            n += self.receive(t, p, r)

    # ---- the loop ----------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        """True when every vehicle has reported its last node."""
        return all(v.arrived for v in self.vehicles.values())

    def step(self, now_s: float, *, tick: bool | None = None) -> TickRecord | None:
        """Messages, holds, the TMS tick (when a period has passed, or ``tick``), zone
        decisions, releases; returns the tick's record (``None`` without a tick)."""
        self.drain()
        for v in self.vehicles.values():
            r = v.projector.last
            v.arrived = r is not None and r.last_node >= v.route.n_edges
            reason = None if v.arrived else v.projector.hold_reason(now_s, v.base_end)
            if reason is None and v.connection in ("OFFLINE", "CONNECTIONBROKEN"):
                reason = f"connection {v.connection}"
            if reason != v.hold:
                log.warning(
                    "vehicle %s: %s", v.serial, f"holds ({reason})" if reason else "resumes"
                )
            v.hold = reason
        moving = [
            v for v in self.vehicles.values() if not v.arrived and v.projector.last is not None
        ]
        record = None
        if tick is None:
            tick = self.tms.due(now_s)
        if moving and tick:
            states = [
                v.projector.vehicle_state(now_s, v.base_end, held=v.hold is not None)
                for v in moving
            ]
            record = self.tms.tick(now_s, states)
            self.records.append(record)
            if not record.ok:
                log.warning("tick at %.1f s failed: %s", now_s, record.message)
            self._take_speeds(states)
            act = self.tms.active
            if (
                self.planned_arrival_s is None
                and record.ok
                and act is not None
                and len(act.ids) == len(self.vehicles)
            ):
                arr = act.plan.schedule.arrival_times_s
                self.planned_arrival_s = {vid: float(a) for vid, a in zip(act.ids, arr)}
        for v in self.vehicles.values():
            self._cancel_if_held(v)
        first = self._decide()
        for i, v in enumerate(self.vehicles.values()):
            if v.projector.last is not None and not v.arrived:
                self._release(i, v, first)
        return record

    def _take_speeds(self, states) -> None:
        act = self.tms.active
        if act is None or act.t0_s != self.tms.records[-1].t_s:
            return
        for j, vid in enumerate(act.ids):
            v = self.vehicles[vid]
            speeds = act.plan.schedule.vehicle_speeds(j)
            b = v.itinerary.bounds_m
            s0 = float(act.s0_m[j])
            k0 = v.itinerary.segment_at(s0)
            if b[k0 + 1] - s0 < 1e-6 and k0 + 1 < v.itinerary.n_segments:
                k0 += 1
            if speeds.size == v.route.n_edges - k0:
                v.speeds_mps[k0:] = speeds

    def _cancel_if_held(self, v: Vehicle) -> None:
        r = v.projector.last
        if v.hold is None:
            return
        if (
            v.hold.startswith(("error", "not driving"))
            and not v.cancel_sent
            and v.update_id >= 0
            and not v.cancelled
        ):
            msg = {
                **header(self.settings, v.serial, v.headers["instantActions"]),
                "actions": [
                    {
                        "actionType": "cancelOrder",
                        "actionId": f"cancel-{v.serial}-{next(self._ids)}",
                        "blockingType": "HARD",
                    }
                ],
            }
            v.headers["instantActions"] += 1
            self.publish(v.serial, "instantActions", msg)
            v.cancel_sent = True
            log.warning("vehicle %s: cancelOrder sent (%s)", v.serial, v.hold)
        if (
            v.cancel_sent
            and not v.cancelled
            and r is not None
            and r.n_nodes == 0
            and r.order_id == v.order_id
        ):
            # It stands: its base now ends where it is (past its last node if mid-edge).
            beyond = r.s_m > v.route.bounds_m[r.last_node] + 1e-3
            v.base_end = min(r.last_node + int(beyond), v.route.n_edges)
            v.cancelled = True
            log.warning("vehicle %s: order cancelled at node %d", v.serial, r.last_node)

    def _progress(self, i: int) -> int:
        r = list(self.vehicles.values())[i].projector.last
        return -1 if r is None else r.last_node

    def _inside(self, i: int, first: int, last: int) -> bool:
        """Whether vehicle ``i`` stands in the zone of its segments ``first..last``: past the
        entry node (a vehicle waiting at its gate, the entry node, is outside: the segment
        before it is not in the zone), or at its start when the zone begins with segment 0
        (before its first state a vehicle is there)."""
        v = list(self.vehicles.values())[i]
        r = v.projector.last
        s = 0.0 if r is None else r.s_m
        b = v.route.bounds_m
        if first == 0 and s <= b[0] + 1e-6:
            return True
        return b[first] + 1e-6 < s < b[last + 1] - 1e-6

    def _decide(self) -> dict[int, int]:
        """``{zone row: vehicle index that goes first}`` for the zones still to be crossed."""
        act = self.tms.active
        vs = list(self.vehicles.values())
        out = {}
        for z, (a, b, fa, la, fb, lb) in enumerate(self.zones.tolist()):
            if self._progress(a) >= la + 1 or self._progress(b) >= lb + 1:
                continue  # one of them is through: no constraint left
            # released into it, or standing in it (a vehicle never heard of stands at its start)
            lock_a = vs[a].base_end > fa or self._inside(a, fa, la)
            lock_b = vs[b].base_end > fb or self._inside(b, fb, lb)
            if lock_a or lock_b:
                first = a if lock_a and (not lock_b or self._decided.get(z, a) == a) else b
            elif (vs[a].hold is None) != (vs[b].hold is None):
                first = b if vs[a].hold is not None else a
            else:
                first = None
                if act is not None:
                    who = act.first_of(self.ids[a], fa, self.ids[b], fb)
                    first = None if who is None else self.ids.index(who)
                if first is None:
                    first = self._decided.get(z)
                if first is None:
                    left_a = (
                        vs[a].route.bounds_m[fa] - vs[a].projector.last.s_m
                        if vs[a].projector.last
                        else np.inf
                    )
                    left_b = (
                        vs[b].route.bounds_m[fb] - vs[b].projector.last.s_m
                        if vs[b].projector.last
                        else np.inf
                    )
                    first = a if left_a <= left_b else b
            self._decided[z] = first
            out[z] = first
        return out

    def _gate(self, i: int, first: dict[int, int]) -> int:
        v = list(self.vehicles.values())[i]
        gate = v.route.n_edges
        for z, f in first.items():
            a, b, fa, _, fb, _ = self.zones[z].tolist()
            if f != i and i in (a, b):
                gate = min(gate, fa if i == a else fb)
        return gate

    def _release(self, i: int, v: Vehicle, first: dict[int, int]) -> None:
        r = v.projector.last
        if v.hold is not None:
            return
        if v.cancelled:  # recovered: a new order from where it stands
            v.cancelled = v.cancel_sent = False
            v.update_id = -1
            v.first_node = v.base_end = r.last_node
        gate = max(self._gate(i, first), v.base_end)
        if v.update_id < 0 or gate > v.base_end:
            if v.update_id < 0:
                v.orders += 1
                v.order_id = f"{v.serial}-order-{v.orders}"
                start = r.last_node
            else:
                start = v.base_end
            msg = order_message(
                v.route,
                order_id=v.order_id,
                order_update_id=v.update_id + 1,
                first_node=start,
                base_end=gate,
                speeds_mps=v.speeds_mps,
                header_id=v.headers["order"],
                settings=self.settings,
            )
            v.headers["order"] += 1
            v.update_id += 1
            v.base_end, v.first_node, v.sent, v.sent_s = gate, start, msg, self.now()
            self.publish(v.serial, "order", msg)
            log.info(
                "vehicle %s: order %s update %d, base to node %d of %d",
                v.serial,
                v.order_id,
                v.update_id,
                gate,
                v.route.n_edges,
            )
        elif (
            v.sent is not None
            and (r.order_id != v.order_id or r.order_update_id < v.update_id)
            and r.received_s > v.sent_s + self.resend_after_s
        ):
            # It has not got the last one (lost while the broker was away): again.
            msg = {**v.sent, **header(self.settings, v.serial, v.headers["order"])}
            v.headers["order"] += 1
            v.sent_s = self.now()
            self.publish(v.serial, "order", msg)
            log.info(
                "vehicle %s: order %s update %d sent again (it reports %r update %d)",
                v.serial,
                v.order_id,
                v.update_id,
                r.order_id,
                r.order_update_id,
            )

    def run(self, *, t_max_s: float = 3600.0, stop_when_done: bool = True) -> bool:
        """Step every ``release_period_s`` (the TMS ticks every period) until all vehicles
        arrived or ``t_max_s`` passed; returns whether all arrived."""
        period = self.release_period_s
        start = self.now()
        while True:
            now = self.now()
            self.step(now)
            if stop_when_done and self.done:
                return True
            if now - start > t_max_s:
                return False
            time.sleep(max(0.0, period - (self.now() - now)))
