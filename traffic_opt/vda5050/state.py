"""VDA 5050 states back into the TMS: position → arc length, speed, an acceleration estimate,
and the vehicles that hold their zones.

Projection
----------
``agvPosition`` (when ``positionInitialized``) is projected onto the vehicle's path: the
nearest point of the polyline within ``window_m`` of the last arc length (a path that passes a
place twice is not confused), exactly per polyline piece. A position farther than
``max_offset_m`` from the path, or no position, falls back to the nodes:
``bounds[lastNodeSequenceId / 2] + distanceSinceLastNode``. Vehicles here never reverse, so
the arc length never decreases (localisation jitter backwards is dropped).

Speed and acceleration
----------------------
``v = |(velocity.vx, velocity.vy)|`` (0 without ``velocity``). The state has no
acceleration: ``a`` is the backward difference of ``v`` between the last two states over their
header timestamps (the vehicle's clock), clipped to ``±a_max``, 0 when the two are more than
``2 s`` apart or at rest (a vehicle at rest cannot be braking). It lags the true ``a`` by
half a state period; at 1 Hz and ``j_max`` 2 m/s³ that is at most 1 m/s² of error, which the
TMS absorbs because it re-plans every period from the new state.

Age
---
A state is ``age`` old at the tick (receive time to tick time, on the master's clock): the arc
length is advanced by ``v · age``, but never past the end of the released base, where the
vehicle stops.

Holding
-------
:meth:`StateProjector.hold_reason` names why a vehicle is not to be relied upon: no state for
``stale_after_s``, an active error, or ``driving: false`` for ``stop_after_s`` while released
base lies ahead. The master control then plans it standing (``v = a = 0``), keeps it first in
every zone it is in or has been released into, and lets the others go first everywhere else.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ProblemError
from ..tms import Itinerary, VehicleState
from .route import Route

__all__ = ["StateProjector", "StateReading", "parse_timestamp"]


def parse_timestamp(text: str) -> float:
    """Seconds since the epoch of an ISO 8601 timestamp (``...Z`` or with an offset)."""
    try:
        t = dt.datetime.fromisoformat(text)
    except (TypeError, ValueError):
        raise ProblemError(f"not an ISO 8601 timestamp: {text!r}", "timestamp") from None
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.UTC)
    return t.timestamp()


@dataclass(frozen=True)
class StateReading:
    """One state, projected.

    Attributes
    ----------
    received_s
        When it arrived (the master's clock).
    stamp_s
        Its header timestamp (the vehicle's clock).
    s_m, v_mps, a_mps2
        Arc length on the path, speed, and the acceleration estimate.
    offset_m
        Distance of the reported position from the path (``nan``: placed by the nodes).
    last_node
        ``lastNodeSequenceId / 2``: index of the last node passed.
    driving, paused
        As reported.
    errors
        ``errorType`` of every active error.
    order_id, order_update_id
        The order the vehicle works on.
    n_nodes
        Length of ``nodeStates`` (0 once an order is done or cancelled).
    """

    received_s: float
    stamp_s: float
    s_m: float
    v_mps: float
    a_mps2: float
    offset_m: float
    last_node: int
    driving: bool
    paused: bool
    errors: tuple[str, ...]
    order_id: str
    order_update_id: int
    n_nodes: int


class StateProjector:
    """Turns one vehicle's states into :class:`~traffic_opt.tms.VehicleState`.

    Parameters
    ----------
    serial
        The vehicle's ``serialNumber``.
    itinerary
        Its route in the TMS.
    a_max_mps2
        Clip of the acceleration estimate.
    window_m, max_offset_m
        The projection's search window around the last arc length, and the largest
        distance from the path that still counts as on it.
    stale_after_s, stop_after_s
        See :meth:`hold_reason`.
    """

    def __init__(
        self,
        serial: str,
        itinerary: Itinerary,
        *,
        a_max_mps2: float = 1.0,
        window_m: float = 5.0,
        max_offset_m: float = 1.0,
        stale_after_s: float = 3.0,
        stop_after_s: float = 5.0,
    ):
        self.serial = serial
        self.itinerary = itinerary
        self.route = Route.of_itinerary(serial, itinerary)
        self.a_max_mps2 = float(a_max_mps2)
        self.window_m, self.max_offset_m = float(window_m), float(max_offset_m)
        self.stale_after_s, self.stop_after_s = float(stale_after_s), float(stop_after_s)
        self.last: StateReading | None = None
        self._stopped_since: float | None = None

    def update(self, msg: dict, received_s: float) -> StateReading:
        """Read one (schema-valid) state message; returns its projection."""
        prev = self.last
        stamp = parse_timestamp(msg["timestamp"])
        last_node = int(msg["lastNodeSequenceId"]) // 2
        last_node = min(max(last_node, 0), self.route.n_edges)
        s_nodes = float(self.route.bounds_m[last_node]) + float(
            msg.get("distanceSinceLastNode", 0.0)
        )
        s, offset = s_nodes, math.nan
        pos = msg.get("agvPosition")
        if pos and pos.get("positionInitialized", False):
            near = prev.s_m if prev is not None else None
            s_p, d = self.route.project(
                float(pos["x"]), float(pos["y"]), near_m=near, window_m=self.window_m
            )
            if d <= self.max_offset_m:
                s, offset = s_p, d
        if prev is not None:
            s = max(s, prev.s_m)
        vel = msg.get("velocity") or {}
        v = math.hypot(float(vel.get("vx", 0.0)), float(vel.get("vy", 0.0)))
        a = 0.0
        if prev is not None and 0 < stamp - prev.stamp_s <= 2.0:
            a = (v - prev.v_mps) / (stamp - prev.stamp_s)
            a = float(np.clip(a, -self.a_max_mps2, self.a_max_mps2))
        if v < 1e-3:
            v, a = 0.0, max(a, 0.0)
        reading = StateReading(
            float(received_s),
            stamp,
            float(s),
            v,
            a,
            offset,
            last_node,
            bool(msg.get("driving", False)),
            bool(msg.get("paused", False)),
            tuple(str(e.get("errorType", "")) for e in msg.get("errors", [])),
            str(msg.get("orderId", "")),
            int(msg.get("orderUpdateId", 0)),
            len(msg.get("nodeStates", [])),
        )
        self.last = reading
        return reading

    def hold_reason(self, now_s: float, base_end: int) -> str | None:
        """Why the vehicle is not to be relied upon now, or ``None``.

        ``"no state for N s"`` (none within ``stale_after_s``), ``"error: TYPE"`` (an active
        error), or ``"not driving"`` (``driving: false`` for ``stop_after_s`` while the
        released base still runs ahead of its last node, ``base_end``).
        """
        r = self.last
        if r is None or now_s - r.received_s > self.stale_after_s:
            since = "ever" if r is None else f"{now_s - r.received_s:.1f} s"
            return f"no state for {since}"
        if r.errors:
            return "error: " + ", ".join(r.errors)
        if (
            not r.driving
            and r.last_node < base_end
            and r.s_m < self.route.bounds_m[base_end] - 0.05
        ):
            if self._stopped_since is None or self._stopped_since > r.received_s:
                self._stopped_since = r.received_s
            if now_s - self._stopped_since >= self.stop_after_s:
                return "not driving"
        else:
            self._stopped_since = None
        return None

    def vehicle_state(self, now_s: float, base_end: int, *, held: bool = False) -> VehicleState:
        """The TMS's view at ``now_s``: advanced by the state's age up to the base end;
        standing (``v = a = 0``) when ``held``."""
        r = self.last
        if r is None:
            return VehicleState(self.serial, self.itinerary, 0.0)
        if held:
            return VehicleState(self.serial, self.itinerary, r.s_m, 0.0, 0.0)
        age = max(now_s - r.received_s, 0.0)
        stop = float(self.route.bounds_m[base_end])
        s = min(r.s_m + r.v_mps * age, max(stop, r.s_m))
        return VehicleState(self.serial, self.itinerary, s, r.v_mps, r.a_mps2)
