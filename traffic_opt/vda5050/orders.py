"""VDA 5050 orders from a plan, and the release gates that carry its timing.

Mapping
-------
- Nodes at the segment boundaries (:class:`~traffic_opt.vda5050.route.Route`), with
  ``nodePosition`` (x, y, θ of the path tangent, ``mapId``, ``allowedDeviationXY`` and
  ``allowedDeviationTheta``); one edge per segment with ``length``, ``maxSpeed`` and, with
  :attr:`OrderSettings.trajectory`, a degree-1 NURBS through the path's polyline (exact for
  the polyline the plan was made on).
- ``sequenceId`` ``2k`` for node ``k`` and ``2k + 1`` for edge ``k``, one ``orderId`` per
  itinerary, ``orderUpdateId`` counting up from 0, ``serialNumber`` the vehicle's id.
- ``maxSpeed`` is the Step-1 speed of the segment rounded *down* to 1 mm/s, never above the
  segment's ``v_max`` (:func:`~traffic_opt.vda5050.route.floor_speed`).

Timing through release
----------------------
VDA 5050 carries no node times. A vehicle's *base* (released nodes and edges) runs up to its
next *gate*: the entry node of the next zone in which the plan has it go second. The update
that moves the base on to the following gate is sent when every vehicle that goes first there
reports a ``lastNodeSequenceId`` at or past its exit node of that zone (``2 (last + 1)``).
The rest of the route is horizon (``released: false``), and every update starts at the last
base node of the one before (§6.6: same ``nodeId`` and ``sequenceId``).

A gate's *slack* (:func:`release_gates`) is how long before the vehicle must start braking to
stop at the gate the update arrives, in the plan: ``t_brake − (X_first + latency)``, where
``t_brake`` is the last time from which the vehicle, braking at ``brake_mps2``, still stops
before the gate node, ``X_first`` the planned exit of the vehicle that goes first, and
``latency`` (:attr:`OrderSettings.latency_s`) the allowance for the state to reach the
master control and the update the vehicle. A negative slack means the vehicle brakes in
front of the gate although the plan has it pass: the problem's ``clearance_time`` buys slack
(see docs/vda5050.md for the defaults).
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ProblemError
from .route import Route, floor_speed
from .schema import VERSION

__all__ = [
    "DEFAULTS",
    "Gate",
    "OrderSettings",
    "base_ends",
    "edge_id",
    "header",
    "node_id",
    "order_message",
    "release_gates",
    "timestamp",
    "topic",
]


@dataclass(frozen=True)
class OrderSettings:
    """How orders are written.

    Parameters
    ----------
    manufacturer
        The vehicles' ``manufacturer`` (the topic's third level).
    interface
        The topic's first level (``interface/v2/manufacturer/serialNumber/topic``).
    map_id
        ``nodePosition.mapId``.
    deviation_xy_m, deviation_theta_rad
        ``allowedDeviationXY`` and ``allowedDeviationTheta`` of every node.
    trajectory
        Give every edge a degree-1 NURBS ``trajectory`` through the path.
    speed_step_mps
        ``maxSpeed`` is rounded down to a multiple of this.
    latency_s
        Allowance for a state to reach the master control and its update the vehicle.
    brake_mps2
        Deceleration assumed for the release slack (``None``: each vehicle's ``a_max``, or
        0.5 m/s² without one).
    """

    manufacturer: str = "traffic_opt"
    interface: str = "uagv"
    map_id: str = "map"
    deviation_xy_m: float = 0.2
    deviation_theta_rad: float = 0.5
    trajectory: bool = False
    speed_step_mps: float = 1e-3
    latency_s: float = 0.5
    brake_mps2: float | None = None

    def __post_init__(self):
        for name in ("deviation_xy_m", "deviation_theta_rad", "latency_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ProblemError(f"must be finite and >= 0, got {v!r}", name)
        for name in ("speed_step_mps", "brake_mps2"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ProblemError(f"must be finite and > 0, got {v!r}", name)
        for name in ("manufacturer", "interface", "map_id"):
            v = getattr(self, name)
            if not isinstance(v, str) or not v or any(c in v for c in "/+#"):
                raise ProblemError(
                    f"must be a non-empty string without '/', '+', '#', got {v!r}", name
                )


DEFAULTS = OrderSettings()  # the settings a call without them uses


def topic(settings: OrderSettings, serial: str, name: str) -> str:
    """``interface/v2/manufacturer/serialNumber/name`` (the standard's topic layout, §6.1)."""
    major = VERSION.split(".")[0]
    return f"{settings.interface}/v{major}/{settings.manufacturer}/{serial}/{name}"


def timestamp(t: dt.datetime | None = None) -> str:
    """ISO 8601 UTC with milliseconds, ``YYYY-MM-DDTHH:mm:ss.fffZ``."""
    t = t or dt.datetime.now(dt.UTC)
    return t.astimezone(dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.") + f"{t.microsecond // 1000:03d}Z"


def header(
    settings: OrderSettings, serial: str, header_id: int, when: dt.datetime | None = None
) -> dict:
    """The header every message starts with."""
    return {
        "headerId": int(header_id),
        "timestamp": timestamp(when),
        "version": VERSION,
        "manufacturer": settings.manufacturer,
        "serialNumber": serial,
    }


def node_id(serial: str, k: int) -> str:
    return f"{serial}-n{k}"


def edge_id(serial: str, k: int) -> str:
    return f"{serial}-e{k}"


def _nurbs(route: Route, k: int) -> dict:
    xy = route.edge_polyline(k)
    chord = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))
    u = chord / chord[-1] if chord[-1] > 0 else np.linspace(0, 1, len(xy))
    knots = np.concatenate(([0.0], u, [1.0]))  # degree 1: m points + 2 knots
    return {
        "degree": 1,
        "knotVector": [round(float(v), 9) for v in knots],
        "controlPoints": [
            {"x": round(float(x), 6), "y": round(float(y), 6), "weight": 1.0} for x, y in xy
        ],
    }


def order_message(
    route: Route,
    *,
    order_id: str,
    order_update_id: int,
    first_node: int,
    base_end: int,
    speeds_mps: Sequence[float],
    header_id: int,
    settings: OrderSettings = DEFAULTS,
    when: dt.datetime | None = None,
) -> dict:
    """One order (or order update) from node ``first_node`` to the route's end.

    Nodes ``first_node..base_end`` and the edges between them are released (the base), the
    rest is horizon. ``speeds_mps`` (one per edge) become ``maxSpeed``, rounded down and
    capped by the edge's ``v_max``.
    """
    n = route.n_edges
    if not 0 <= first_node <= base_end <= n:
        raise ProblemError(
            f"need 0 <= first_node ({first_node}) <= base_end ({base_end}) <= {n}", "base_end"
        )
    speeds = np.asarray(speeds_mps, dtype=float)
    if speeds.shape != (n,):
        raise ProblemError(f"expected {n} speeds, got {speeds.shape}", "speeds_mps")
    vmax = floor_speed(speeds, route.v_max_mps, settings.speed_step_mps)
    xy, theta, length = route.node_xy_m, route.node_theta_rad, route.length_m
    nodes, edges = [], []
    for k in range(first_node, n + 1):
        nodes.append(
            {
                "nodeId": node_id(route.serial, k),
                "sequenceId": 2 * k,
                "released": k <= base_end,
                "nodePosition": {
                    "x": round(float(xy[k, 0]), 6),
                    "y": round(float(xy[k, 1]), 6),
                    "theta": float(theta[k]),
                    "mapId": settings.map_id,
                    "allowedDeviationXY": settings.deviation_xy_m,
                    "allowedDeviationTheta": settings.deviation_theta_rad,
                },
                "actions": [],
            }
        )
        if k == n:
            break
        edge = {
            "edgeId": edge_id(route.serial, k),
            "sequenceId": 2 * k + 1,
            "released": k < base_end,
            "startNodeId": node_id(route.serial, k),
            "endNodeId": node_id(route.serial, k + 1),
            "maxSpeed": float(vmax[k]),
            "length": round(float(length[k]), 6),
            "actions": [],
        }
        if settings.trajectory:
            edge["trajectory"] = _nurbs(route, k)
        edges.append(edge)
    return {
        **header(settings, route.serial, header_id, when),
        "orderId": order_id,
        "orderUpdateId": int(order_update_id),
        "nodes": nodes,
        "edges": edges,
    }


@dataclass(frozen=True)
class Gate:
    """A node a vehicle may pass only after others have left a zone.

    Attributes
    ----------
    vehicle, node
        The vehicle that goes second and its zone entry node (the base ends here).
    after
        ``(vehicle, exit node)`` per vehicle that goes first: released when each reports a
        ``lastNodeSequenceId`` of at least ``2 * exit node``.
    entry_s, exit_s
        Planned time the vehicle reaches the node, and the latest planned exit of ``after``.
    slack_s
        Planned time between the update's arrival (``exit_s + latency``) and the last moment
        the vehicle can still brake to stop at the node (see the module notes).
    """

    vehicle: str
    node: int
    after: tuple[tuple[str, int], ...]
    entry_s: float
    exit_s: float
    slack_s: float


def _brake_start(traj, s_gate: float, t_gate: float, brake: float) -> float:
    """Last plan time from which braking at ``brake`` still stops before ``s_gate``."""
    if t_gate <= traj.t_start:
        return float(traj.t_start)
    t = np.linspace(traj.t_start, t_gate, max(int((t_gate - traj.t_start) / 0.01), 2))
    s, v = traj(t), np.maximum(traj(t, 1), 0.0)
    ok = s + v * v / (2 * brake) <= s_gate + 1e-9
    bad = np.flatnonzero(~ok)
    return float(t[bad[0] - 1] if bad.size and bad[0] > 0 else (t[0] if bad.size else t_gate))


def release_gates(plan, settings: OrderSettings = DEFAULTS) -> list[Gate]:
    """The gates of a verified plan: for every zone, the second vehicle's entry node waits
    for the first one's exit node; zones with one entry node are merged into one gate."""
    problem, sched = plan.problem, plan.schedule
    if not problem.n_conflicts:
        return []
    times = sched.times_s[problem.conflict_time_indices()]  # (C, 2, 2): entry, exit
    seg = problem.conflict_segments
    a_first = (times[:, 1, 0] - times[:, 0, 1]) >= (times[:, 0, 0] - times[:, 1, 1])
    ids = problem.vehicle_ids
    gates: dict[tuple[int, int], list] = {}
    for c in range(problem.n_conflicts):
        f = 0 if a_first[c] else 1
        first, second = problem.conflict_vehicles[c, f], problem.conflict_vehicles[c, 1 - f]
        key = (int(second), int(seg[c, 1 - f, 0]))
        gates.setdefault(key, []).append(
            (ids[first], int(seg[c, f, 1]) + 1, float(times[c, f, 1]), float(times[c, 1 - f, 0]))
        )
    out = []
    for (b, node), rows in sorted(gates.items()):
        after = {}
        for vid, x, _, _ in rows:
            after[vid] = max(after.get(vid, 0), x)
        exit_s = max(r[2] for r in rows)
        entry_s = min(r[3] for r in rows)
        v = problem.vehicles[b]
        brake = settings.brake_mps2 or v.a_max_mps2 or 0.5
        t_brake = _brake_start(plan.trajectories[b], float(v.segment_start_m[node]), entry_s, brake)
        out.append(
            Gate(
                ids[b],
                node,
                tuple(sorted(after.items())),
                entry_s,
                exit_s,
                t_brake - exit_s - settings.latency_s,
            )
        )
    return out


def base_ends(route: Route, gates: Sequence[Gate]) -> list[int]:
    """The base end of every order update of one vehicle: its gate nodes, then the end."""
    nodes = sorted({g.node for g in gates if g.vehicle == route.serial} - {route.n_edges})
    return [*nodes, route.n_edges]
