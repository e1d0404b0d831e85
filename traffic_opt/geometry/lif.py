"""VDA/VDMA LIF 1.0 (Layout Interchange Format) documents as roadmap parts, and back.

Import (:func:`lif_parts`, behind :meth:`Roadmap.from_lif
<traffic_opt.geometry.Roadmap.from_lif>`):

- The document is validated against the vendored ``LIF.schema`` (``jsonschema``); every
  schema error is a *warning* naming its JSON path (all 19 examples of the standard fail
  their own schema: missing ``stations``, ``stationHeight`` as a string), and what is
  meaningful is imported. What cannot be imported is refused with a
  :class:`~traffic_opt.errors.ProblemError` naming the element's JSON path.
- One layout (``layout=`` its ``layoutId``; by default the only one, and with several a
  :class:`~traffic_opt.errors.ProblemError` listing their ids) and one vehicle type
  (``vehicle_type=``; by default the only one the layout's edges name) are imported: the
  nodes that have properties for that type, and the edges that do (each a lane). Other
  layouts, and edges leading to them (level transitions), are dropped and reported.
- An edge's ``trajectory`` is its NURBS, kept as drawn (LIF §7.3); without one the edge is
  the straight line between its nodes. A trajectory whose ends miss its nodes by more than
  ``join_tolerance_m`` is refused; one within it has its clamped end control points moved
  onto the nodes (a warning says by how much). ``maxSpeed`` becomes the lane's ``v_max``.
- Stations become locations (their ``interactionNodeIds``).
- Dropped, and reported by kind: zero-length edges (turns on the spot), actions, load
  restrictions, vehicle orientations other than forwards (reverse and sideways travel),
  rotation rules, heights, other vehicle types' edges, other layouts.

Export (:func:`lif_document`, behind :meth:`Roadmap.to_lif
<traffic_opt.geometry.Roadmap.to_lif>`): one layout, one vehicle type. Drawn lanes are
written as their exact NURBS; clothoid lanes as a straight degree-1 NURBS when straight,
otherwise as the cubic B-spline interpolating the clothoid at arc-length steps halved until
it stays within ``tolerance_m`` of it (LIF has no clothoids). Locations become stations.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from datetime import UTC, datetime
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import make_interp_spline

from ..errors import ProblemError
from .curves import KINK_TOLERANCE_RAD, CurveLane
from .imports import ImportReport
from .lanes import Node

__all__ = ["LIF_VERSION", "lif_document", "lif_parts", "lif_schema", "lif_schema_errors"]

LIF_VERSION = "1.0.0"

# Edge properties that the roadmap does not model: kind of dropped item per key.
_EDGE_DROPS = {
    "actions": "actions",
    "loadRestriction": "load restrictions",
    "minHeight": "heights",
    "maxHeight": "heights",
    "maxRotationSpeed": "rotation rules",
    "rotationAtStartNodeAllowed": "rotation rules",
    "rotationAtEndNodeAllowed": "rotation rules",
}


@cache
def lif_schema() -> dict:
    """The vendored LIF 1.0.0 JSON schema (MIT, © VDMA; see ``geometry/schemas/``)."""
    return json.loads((files("traffic_opt.geometry") / "schemas" / "LIF.schema").read_text())


def lif_schema_errors(doc: Any) -> list[str]:
    """Every error of ``doc`` against the LIF schema, as ``"path: message"`` (sorted)."""
    from jsonschema import Draft7Validator

    out = []
    for err in Draft7Validator(lif_schema()).iter_errors(doc):
        out.append(f"{_path(err.absolute_path) or '(document)'}: {err.message}")
    return sorted(out)


def _path(parts) -> str:
    s = ""
    for p in parts:
        s += f"[{p}]" if isinstance(p, int) else (f".{p}" if s else str(p))
    return s


def _get(d: Any, key: str, where: str, kind: type | tuple, default: Any = ...) -> Any:
    if not isinstance(d, dict):
        raise ProblemError(f"expected an object, got {type(d).__name__}", where)
    if key not in d:
        if default is ...:
            raise ProblemError(f"missing {key!r}", where)
        return default
    v = d[key]
    number = kind in (float, (int, float))
    if number:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ProblemError(f"expected a finite number, got {v!r}", f"{where}.{key}")
        return float(v)
    if not isinstance(v, kind):
        raise ProblemError(
            f"expected a {getattr(kind, '__name__', kind)}, got {type(v).__name__}",
            f"{where}.{key}",
        )
    return v


def lif_parts(
    source: str | os.PathLike | Mapping,
    *,
    vehicle_type: str | None = None,
    layout: str | None = None,
    join_tolerance_m: float = 1e-3,
    kink_tolerance_rad: float = KINK_TOLERANCE_RAD,
) -> dict:
    """The keyword arguments of :class:`~traffic_opt.geometry.Roadmap` for a LIF document
    (a path or a parsed dict), with an ``import_report``.

    Raises
    ------
    ProblemError
        For what cannot be imported, naming the element's JSON path (and the file).
    """
    if isinstance(source, Mapping):
        doc, name = source, "(document)"
    else:
        path = Path(source)
        name = path.name
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ProblemError(f"not a readable JSON file ({exc})", file=str(path)) from None
    try:
        return _parts(doc, name, vehicle_type, layout, join_tolerance_m, kink_tolerance_rad)
    except ProblemError as exc:
        raise (exc if isinstance(source, Mapping) else exc.in_file(str(source))) from None


def _parts(doc, name, vehicle_type, layout_id, tol, kink_tol) -> dict:
    warns = [f"schema: {e}" for e in lif_schema_errors(doc)]
    dropped: dict[str, list[str]] = {}

    def drop(kind: str, where: str) -> None:
        dropped.setdefault(kind, []).append(where)

    layouts = _get(doc, "layouts", "", list)
    if not layouts:
        raise ProblemError("a LIF document needs at least one layout", "layouts")
    ids = [_get(lay, "layoutId", f"layouts[{i}]", str, f"#{i}") for i, lay in enumerate(layouts)]
    if layout_id is None:
        if len(ids) > 1:  # no silent choice: which floor a site means is the user's call
            raise ProblemError(f"the document holds {len(ids)} layouts {ids}: choose one",
                               "layout")
        li = 0
    elif layout_id in ids:
        li = ids.index(layout_id)
    else:
        raise ProblemError(f"no layout {layout_id!r} (layouts: {ids})", "layout")
    for i, lid in enumerate(ids):
        if i != li:
            drop("other layouts", f"layouts[{i}] ({lid!r})")
    lay, lw = layouts[li], f"layouts[{li}]"
    edges = _get(lay, "edges", lw, list)
    types = []
    for j, ed in enumerate(edges):
        for k, prop in enumerate(_get(ed, "vehicleTypeEdgeProperties", f"{lw}.edges[{j}]", list)):
            vt = _get(prop, "vehicleTypeId", f"{lw}.edges[{j}].vehicleTypeEdgeProperties[{k}]", str)
            if vt not in types:
                types.append(vt)
    if vehicle_type is None:
        if len(types) != 1:
            raise ProblemError(
                f"the layout's edges name {len(types)} vehicle types {types}: choose one",
                "vehicle_type",
            )
        vehicle_type = types[0]
    elif vehicle_type not in types:
        raise ProblemError(
            f"no edge of layout {ids[li]!r} is for vehicle type {vehicle_type!r} (types: {types})",
            "vehicle_type",
        )

    xy: dict[str, tuple[float, float]] = {}
    theta: dict[str, float] = {}
    elsewhere = {
        str(n.get("nodeId"))
        for i, other in enumerate(layouts)
        if i != li
        for n in (other.get("nodes") or [])
        if isinstance(n, dict)
    }
    for j, nd in enumerate(_get(lay, "nodes", lw, list)):
        w = f"{lw}.nodes[{j}]"
        nid = _get(nd, "nodeId", w, str)
        if nid in xy:
            raise ProblemError(f"duplicate node id {nid!r}", f"{w}.nodeId")
        pos = _get(nd, "nodePosition", w, dict)
        props = [
            p
            for p in _get(nd, "vehicleTypeNodeProperties", w, list, [])
            if isinstance(p, dict) and p.get("vehicleTypeId") == vehicle_type
        ]
        if not props:
            drop("nodes of other vehicle types", w)
            continue
        xy[nid] = (
            _get(pos, "x", f"{w}.nodePosition", float),
            _get(pos, "y", f"{w}.nodePosition", float),
        )
        if "theta" in props[0]:
            theta[nid] = _get(props[0], "theta", w, float)
        if props[0].get("actions"):
            drop("actions", w)

    lanes: list[CurveLane] = []
    for j, ed in enumerate(edges):
        w = f"{lw}.edges[{j}]"
        eid = _get(ed, "edgeId", w, str)
        a, b = _get(ed, "startNodeId", w, str), _get(ed, "endNodeId", w, str)
        props = ed["vehicleTypeEdgeProperties"]
        k = next((k for k, p in enumerate(props) if p.get("vehicleTypeId") == vehicle_type), None)
        if k is None:
            drop("edges of other vehicle types", w)
            continue
        if b in elsewhere or a in elsewhere:
            drop("edges to other layouts", w)
            continue
        for key, nid in (("startNodeId", a), ("endNodeId", b)):
            if nid not in xy:
                raise ProblemError(
                    f"unknown node {nid!r} (or not for vehicle type {vehicle_type!r})", f"{w}.{key}"
                )
        pw, prop = f"{w}.vehicleTypeEdgeProperties[{k}]", props[k]
        for key, kind in _EDGE_DROPS.items():
            if prop.get(key) not in (None, [], "BOTH"):
                drop(kind, f"{pw}.{key}")
        orient = prop.get("vehicleOrientation", 0.0)
        if prop.get("orientationType", "TANGENTIAL") != "TANGENTIAL" or orient not in (0, 0.0):
            kind = (
                "reverse travel"
                if isinstance(orient, (int, float)) and abs(abs(orient) - math.pi) < 1e-6
                else "vehicle orientations"
            )
            drop(kind, f"{pw}.vehicleOrientation")
        v_max = _get(prop, "maxSpeed", pw, float, None)
        if v_max is not None and v_max <= 0:
            raise ProblemError(f"must be > 0, got {v_max}", f"{pw}.maxSpeed")
        traj = _get(prop, "trajectory", pw, dict, None)
        if traj is None and xy[a] == xy[b]:  # e.g. a rotation station's turn on the spot
            drop("zero-length edges", w)
            continue
        if traj is None:
            lane = CurveLane.polyline(eid, a, b, [xy[a], xy[b]], v_max_mps=v_max)
        else:
            lane = _trajectory(traj, f"{pw}.trajectory", eid, a, b, xy, v_max, tol, warns)
        lanes.append(lane)

    by_node: dict[str, float] = dict(theta)
    for lane in lanes:
        by_node.setdefault(lane.start, float(lane.start_pose()[2]))
    for lane in lanes:
        by_node.setdefault(lane.end, float(lane.end_pose()[2]))
    nodes = tuple(Node(n, x, y, by_node.get(n, 0.0)) for n, (x, y) in xy.items())

    locations: dict[str, tuple[str, ...]] = {}
    for j, st in enumerate(_get(lay, "stations", lw, list, [])):
        w = f"{lw}.stations[{j}]"
        sid = _get(st, "stationId", w, str)
        nids = [n for n in _get(st, "interactionNodeIds", w, list, []) if n in xy]
        if not nids:
            drop("stations without nodes for the vehicle type", w)
            continue
        if st.get("stationHeight") not in (None, 0, 0.0):
            drop("heights", f"{w}.stationHeight")
        locations[sid] = tuple(nids)
    report = ImportReport(
        source=name,
        format="lif",
        counts={"nodes": len(nodes), "lanes": len(lanes), "locations": len(locations)},
        kinks=0,
        kink_tolerance_rad=float(kink_tol),
        dropped={k: tuple(v) for k, v in dropped.items()},
        warnings=tuple(warns),
    )
    return {"nodes": nodes, "lanes": tuple(lanes), "locations": locations, "import_report": report}


def _trajectory(traj, w, eid, a, b, xy, v_max, tol, warns) -> CurveLane:
    degree = _get(traj, "degree", w, float, 1.0)
    if degree != int(degree) or degree < 1:
        raise ProblemError(f"expected an integer degree >= 1, got {degree}", f"{w}.degree")
    knots = [
        _get({"k": v}, "k", f"{w}.knotVector[{i}]", float)
        for i, v in enumerate(_get(traj, "knotVector", w, list))
    ]
    cps = _get(traj, "controlPoints", w, list)
    pts = np.array(
        [
            [
                _get(c, "x", f"{w}.controlPoints[{i}]", float),
                _get(c, "y", f"{w}.controlPoints[{i}]", float),
            ]
            for i, c in enumerate(cps)
        ]
    )
    weights = [_get(c, "weight", f"{w}.controlPoints[{i}]", float, 1.0) for i, c in enumerate(cps)]
    p = int(degree)

    def build(points):
        try:
            return CurveLane.nurbs(eid, a, b, points, weights, knots, p, v_max_mps=v_max)
        except ProblemError as exc:
            raise ProblemError(exc.reason, w) from None

    lane = build(pts.reshape(-1, 2))
    misses = [
        math.hypot(*(pose[:2] - np.array(xy[nid])))
        for pose, nid in ((lane.start_pose(), a), (lane.end_pose(), b))
    ]
    if max(misses) > tol:
        raise ProblemError(
            f"the trajectory runs from ({lane.start_pose()[0]:.4g}, {lane.start_pose()[1]:.4g}) "
            f"to ({lane.end_pose()[0]:.4g}, {lane.end_pose()[1]:.4g}), missing its nodes "
            f"{a!r} at {xy[a]} and {b!r} at {xy[b]} by {misses[0]:.3g} m and {misses[1]:.3g} m "
            f"(tolerance {tol:g} m)",
            w,
        )
    t = np.asarray(knots)
    clamped = np.all(t[: p + 1] == t[0]) and np.all(t[-p - 1 :] == t[-1])
    if max(misses) > 0 and clamped:  # its end control points are its ends
        pts = pts.copy()
        pts[0], pts[-1] = xy[a], xy[b]
        lane = build(pts)
    elif max(misses) > 1e-7:
        raise ProblemError(
            f"an unclamped trajectory misses its nodes by up to "
            f"{max(misses):.3g} m and cannot be moved onto them",
            w,
        )
    if max(misses) > 1e-9:  # more than rounding: say so
        warns.append(
            f"{w}: end control points moved onto the nodes by {misses[0]:.3g} m and "
            f"{misses[1]:.3g} m"
        )
    return lane


# --------------------------------------------------------------------------------------------
# Export
# --------------------------------------------------------------------------------------------


def _nurbs_of(lane, tolerance_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """``(points, weights, knots in [0, 1], degree)`` of a lane."""
    if isinstance(lane, CurveLane):
        t = lane.knots
        # LIF.schema wants weights >= 1; scaling all weights leaves a NURBS unchanged
        w = lane.weights / lane.weights.min()
        return lane.points_m, w, (t - t[0]) / (t[-1] - t[0]), lane.degree
    if lane.is_straight:
        x, y, _, _ = lane.evaluate([0.0, lane.length_m])
        return np.column_stack([x, y]), np.ones(2), np.array([0.0, 0, 1, 1]), 1
    n = 4
    while True:  # interpolate at n + 1 arc lengths; check halfway between them
        s = np.linspace(0.0, lane.length_m, n + 1)
        x, y, _, _ = lane.evaluate(s)
        spl = make_interp_spline(s, np.column_stack([x, y]), k=3)
        mid = (s[:-1] + s[1:]) / 2
        xm, ym, _, _ = lane.evaluate(mid)
        err = float(np.max(np.hypot(*(spl(mid) - np.column_stack([xm, ym])).T)))
        if err <= tolerance_m or n >= 4096:
            break
        n *= 2
    t = spl.t / lane.length_m
    return np.asarray(spl.c), np.ones(len(spl.c)), t, 3


def lif_document(
    roadmap,
    *,
    vehicle_type: str = "traffic_opt_vehicle",
    layout_id: str = "layout",
    project: str = "traffic_opt roadmap",
    tolerance_m: float = 1e-4,
) -> dict:
    """The LIF document of ``roadmap`` (a :class:`~traffic_opt.geometry.Roadmap`)."""
    if not (math.isfinite(tolerance_m) and tolerance_m > 0):
        raise ProblemError(f"must be finite and > 0, got {tolerance_m}", "tolerance_m")
    nodes = [
        {
            "nodeId": n.id,
            "mapId": layout_id,
            "nodePosition": {"x": n.x_m, "y": n.y_m},
            "vehicleTypeNodeProperties": [
                {
                    "vehicleTypeId": vehicle_type,
                    "theta": (n.theta_rad + math.pi) % (2 * math.pi) - math.pi,
                }
            ],
        }
        for n in roadmap.nodes
    ]
    edges = []
    for lane in roadmap.lanes:
        pts, w, t, p = _nurbs_of(lane, tolerance_m)
        prop = {
            "vehicleTypeId": vehicle_type,
            "rotationAllowed": False,
            "trajectory": {
                "degree": p,
                "knotVector": [float(v) for v in t],
                "controlPoints": [
                    {"x": float(x), "y": float(y), "weight": float(wi)}
                    for (x, y), wi in zip(pts, w)
                ],
            },
        }
        if lane.v_max_mps is not None:
            prop["maxSpeed"] = lane.v_max_mps
        edges.append(
            {
                "edgeId": lane.id,
                "startNodeId": lane.start,
                "endNodeId": lane.end,
                "vehicleTypeEdgeProperties": [prop],
            }
        )
    stations = [
        {"stationId": name, "interactionNodeIds": list(nids)}
        for name, nids in roadmap.locations.items()
    ]
    return {
        "metaInformation": {
            "projectIdentification": project,
            "creator": "traffic_opt",
            "exportTimestamp": datetime.now(UTC).isoformat(),
            "lifVersion": LIF_VERSION,
        },
        "layouts": [
            {
                "layoutId": layout_id,
                "layoutVersion": "1",
                "nodes": nodes,
                "edges": edges,
                "stations": stations,
            }
        ],
    }
