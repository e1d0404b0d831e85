"""The ``traffic_opt.map/1`` JSON document: read into a roadmap's parts, written back.

JSON format ``traffic_opt.map/1``::

    {"format": "traffic_opt.map/1",
     "limits": {"min_turn_radius": 1.5, "max_sharpness": 0.5},
     "nodes": [{"id": "n0", "x": 0.0, "y": 0.0, "theta": 0.0}],
     "lanes": [{"id": "l0", "from": "n0", "to": "n1", "shape": "g1"},
               {"id": "l1", "from": "n1", "to": "n2", "shape": "g2",
                "kappa_from": 0.0, "kappa_to": 0.0, "v_max": 1.0},
               {"id": "l2", "from": "n2", "to": "n3", "shape": "polyline",
                "points": [[x, y], ...]},
               {"id": "l3", "from": "n3", "to": "n4", "shape": "bezier",
                "points": [[x, y], [x, y], [x, y], [x, y]]},
               {"id": "l4", "from": "n4", "to": "n0", "shape": "nurbs",
                "points": [[x, y], ...], "weights": [...], "knots": [...], "degree": 2}],
     "locations": {"dock": ["n2"]},
     "blocks": {"b1": ["l0", "l2"]},
     "racks": [[x0, y0, x1, y1]], "gates": ["dock"]}

Shapes ``g1``/``g2`` are clothoids fitted to the node poses; ``polyline``, ``bezier`` and
``nurbs`` are drawn curves given by their control points (the first and last at the nodes'
positions; a ``nurbs`` also gives its weights, knot vector and degree), kept exactly as
drawn (:mod:`.curves`). ``v_max`` (m/s) is a lane's own speed limit. ``limits``,
``locations``, ``blocks``, ``racks`` and ``gates`` are optional. A location names one place
that may carry several nodes (the same point, one per heading); routes may start and end at
any of them. Node ids are valid route ends too.

:meth:`Roadmap.from_json <traffic_opt.geometry.Roadmap.from_json>` builds the roadmap
from the parts read here, so this module never needs the :class:`Roadmap` class itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..errors import ProblemError
from ..jsonio import check_format, check_keys, check_unique_keys, field_of, objects_with_ids
from .curves import CURVE_SHAPES, CurveLane
from .lanes import SHAPES, Lane, Node

if TYPE_CHECKING:
    from .roadmap import Roadmap

MAP_FORMAT = "traffic_opt.map/1"

__all__ = ["MAP_FORMAT", "RoadmapParts", "roadmap_parts_from_dict", "roadmap_to_dict"]

# The fields of each object of the format (any other key, unless an ``x-`` extension, is an
# error: a misspelt optional field would silently take its default). ``locations`` maps
# names, so every key of it is a name.
_TOP = ("format", "limits", "nodes", "lanes", "locations", "blocks", "racks", "gates")
_LIMITS = ("min_turn_radius", "max_sharpness")
_NODE = ("id", "x", "y", "theta")
_LANE = ("id", "from", "to", "shape", "kappa_from", "kappa_to", "v_max", "points", "weights",
         "knots", "degree")
_CLOTHOID_ONLY = ("kappa_from", "kappa_to")
_CURVE_ONLY = ("points", "weights", "knots", "degree")


class RoadmapParts(NamedTuple):
    """The arguments of :class:`~traffic_opt.geometry.Roadmap`, in its order."""

    nodes: tuple[Node, ...]
    lanes: tuple[Lane, ...]
    locations: dict[str, tuple[str, ...]]
    min_turn_radius_m: float | None
    max_sharpness_1pm2: float | None
    racks_m: np.ndarray
    gates: tuple[str, ...]
    blocks: dict[str, tuple[str, ...]]


def roadmap_parts_from_dict(doc: Mapping) -> RoadmapParts:
    """The parts of a ``traffic_opt.map/1`` document (a parsed JSON object).

    Lanes are fitted here (:meth:`Lane.between`); the checks that need the whole map
    (limits, poses, locations, gates) are left to :class:`~traffic_opt.geometry.Roadmap`.

    Raises
    ------
    ProblemError
        For a bad format tag or field, naming its JSON path.
    """
    check_format(doc, MAP_FORMAT)
    check_keys(doc, _TOP, "")
    limits = field_of(doc, "limits", "", "dict", {})
    check_keys(limits, _LIMITS, "limits")
    r_min = field_of(limits, "min_turn_radius", "limits", "number", None) if limits else None
    sharp = field_of(limits, "max_sharpness", "limits", "number", None) if limits else None
    nodes: list[Node] = []
    for where, nd, nid in objects_with_ids(field_of(doc, "nodes", "", "list"), "nodes", _NODE,
                                           "node"):
        pose = (field_of(nd, key, where, "number") for key in ("x", "y", "theta"))
        nodes.append(Node(nid, *pose))
    index = {n.id: i for i, n in enumerate(nodes)}
    lanes: list[Lane] = []
    for where, ld, lid in objects_with_ids(field_of(doc, "lanes", "", "list"), "lanes", _LANE,
                                           "lane"):
        ends = []
        for key in ("from", "to"):
            nid = field_of(ld, key, where, "str")
            if nid not in index:
                raise ProblemError(f"unknown node {nid!r}", f"{where}.{key}")
            ends.append(nodes[index[nid]])
        shape = field_of(ld, "shape", where, "str", "g1")
        if shape not in SHAPES + CURVE_SHAPES:
            raise ProblemError(f"unknown lane shape {shape!r}, expected one of "
                               f"{SHAPES + CURVE_SHAPES}", f"{where}.shape")
        v_max = field_of(ld, "v_max", where, "number", None)
        if ends[0].id == ends[1].id:
            raise ProblemError(f"lane starts and ends at node {ends[0].id!r}", f"{where}.to")
        if shape in CURVE_SHAPES:
            lanes.append(_curve_lane(ld, lid, shape, ends, v_max, where))
            continue
        for key in _CURVE_ONLY:
            if key in ld:
                raise ProblemError(f"a {shape!r} lane is fitted to its nodes: {key!r} needs a "
                                   f"drawn shape {CURVE_SHAPES}", f"{where}.{key}")
        k0 = field_of(ld, "kappa_from", where, "number", 0.0)
        k1 = field_of(ld, "kappa_to", where, "number", 0.0)
        if shape == "g1" and (k0 != 0.0 or k1 != 0.0):
            raise ProblemError("end curvatures need shape 'g2'", f"{where}.shape")
        lanes.append(Lane.between(lid, ends[0], ends[1], shape, k0, k1, path=where,
                                  v_max_mps=v_max))
    locations = {}
    by_name = field_of(doc, "locations", "", "dict", {})
    check_unique_keys(by_name, "locations")
    for name, nids in by_name.items():
        where = f"locations.{name}"
        if not isinstance(nids, list) or not all(isinstance(n, str) for n in nids):
            raise ProblemError("expected a list of node ids", where)
        locations[name] = tuple(nids)
    blocks = {}
    by_block = field_of(doc, "blocks", "", "dict", {})
    check_unique_keys(by_block, "blocks")
    for name, lids in by_block.items():
        if not isinstance(lids, list) or not all(isinstance(x, str) for x in lids):
            raise ProblemError("expected a list of lane ids", f"blocks.{name}")
        blocks[name] = tuple(lids)
    racks = field_of(doc, "racks", "", "list", [])
    for j, r in enumerate(racks):
        if (not isinstance(r, list) or len(r) != 4
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in r)):
            raise ProblemError("expected [x0, y0, x1, y1]", f"racks[{j}]")
        if not all(_finite(v) for v in r):
            raise ProblemError("expected four finite numbers [x0, y0, x1, y1]", f"racks[{j}]")
    gates = field_of(doc, "gates", "", "list", [])
    for j, g in enumerate(gates):
        if not isinstance(g, str):
            raise ProblemError(f"expected a location name, got {type(g).__name__}", f"gates[{j}]")
    return RoadmapParts(tuple(nodes), tuple(lanes), locations, r_min, sharp,
                        np.array(racks, dtype=float).reshape(-1, 4), tuple(gates), blocks)


def _curve_lane(ld: Mapping, lid: str, shape: str, ends, v_max, where: str) -> CurveLane:
    for key in _CLOTHOID_ONLY:
        if key in ld:
            raise ProblemError(f"a drawn {shape!r} lane has no {key!r}", f"{where}.{key}")
    pts = field_of(ld, "points", where, "list")
    for j, p in enumerate(pts):
        if (not isinstance(p, list) or len(p) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and _finite(v)
                           for v in p)):
            raise ProblemError("expected [x, y] (finite numbers)", f"{where}.points[{j}]")
    need = 2 if shape == "polyline" else 3
    if len(pts) < need:
        raise ProblemError(f"a {shape!r} lane needs at least {need} points, got {len(pts)}",
                           f"{where}.points")
    if shape == "nurbs":
        weights = field_of(ld, "weights", where, "list")
        knots = field_of(ld, "knots", where, "list")
        degree = field_of(ld, "degree", where, "int")
        for key, arr in (("weights", weights), ("knots", knots)):
            for j, v in enumerate(arr):
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
                    raise ProblemError("expected a finite number", f"{where}.{key}[{j}]")
    else:
        for key in ("weights", "knots", "degree"):
            if key in ld:
                raise ProblemError(f"only a 'nurbs' lane has {key!r}", f"{where}.{key}")
    try:
        if shape == "polyline":
            lane = CurveLane.polyline(lid, ends[0].id, ends[1].id, pts, v_max_mps=v_max)
        elif shape == "bezier":
            lane = CurveLane.bezier(lid, ends[0].id, ends[1].id, pts, v_max_mps=v_max)
        else:
            lane = CurveLane.nurbs(lid, ends[0].id, ends[1].id, pts, weights, knots, degree,
                                   v_max_mps=v_max)
    except ProblemError as exc:  # re-anchor "lane 'id'.points" at the JSON path
        head = f"lane {lid!r}"
        tail = exc.path[len(head):] if exc.path and exc.path.startswith(head) else ""
        raise ProblemError(exc.reason, where + tail) from None
    return lane


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except OverflowError:  # an int of hundreds of digits (json.loads keeps it exact)
        return False


def roadmap_to_dict(roadmap: Roadmap) -> dict[str, Any]:
    """The ``traffic_opt.map/1`` document of a roadmap, as a JSON-ready dict."""
    doc: dict[str, Any] = {"format": MAP_FORMAT}
    limits = {}
    if roadmap.min_turn_radius_m is not None:
        limits["min_turn_radius"] = roadmap.min_turn_radius_m
    if roadmap.max_sharpness_1pm2 is not None:
        limits["max_sharpness"] = roadmap.max_sharpness_1pm2
    if limits:
        doc["limits"] = limits
    doc["nodes"] = [
        {"id": n.id, "x": n.x_m, "y": n.y_m, "theta": n.theta_rad} for n in roadmap.nodes
    ]
    doc["lanes"] = [ln.to_dict() for ln in roadmap.lanes]
    doc["locations"] = {k: list(v) for k, v in roadmap.locations.items()}
    if len(roadmap.racks_m):
        doc["racks"] = roadmap.racks_m.tolist()
    if roadmap.blocks:
        doc["blocks"] = {k: list(v) for k, v in roadmap.blocks.items()}
    if roadmap.gates:
        doc["gates"] = list(roadmap.gates)
    return doc
