"""openTCS plant models (XML, model version 6–7) as roadmap parts.

What is read, and how (measured on openTCS's Demo-01, see the tests):

- ``point`` → a node at ``positionX/Y`` (mm → m). Its heading is that of its first outgoing
  lane (else its first incoming one); openTCS points carry none (``NaN``).
- ``path`` → a directed lane from ``sourcePoint`` to ``destinationPoint``, drawn as in the
  model editor: ``DIRECT`` a straight line, ``BEZIER`` the cubic Bézier whose two inner
  control points are given, ``BEZIER_3`` the chain of cubic Béziers of its ``3k + 1``
  control points, ``POLYPATH`` the polyline through them. Control points are in *layout
  units*: ``scaleX``/``scaleY`` mm per unit (50 in Demo-01) with y flipped. ``maxVelocity``
  (mm/s) is the lane's ``v_max``; ``length`` is openTCS's routing cost, not geometry: it is
  kept in :attr:`ImportReport.declared_length_m` and every lane whose drawn length differs
  from it by more than ``length_tolerance`` (relative) is warned about.
- ``location`` with links → a named place at its linked points (where tasks go).
- ``block`` of type ``SINGLE_VEHICLE_ONLY`` → a roadmap block of its paths (a member point
  stands for the paths that enter or leave it): one vehicle at a time, its lanes conflict.

Dropped, and reported by kind: locked paths, paths with ``maxVelocity`` 0 (no forward
travel), reverse travel (``maxReverseVelocity`` > 0: the roadmap's lanes are one-way
forward), vehicle envelopes (``vehicleEnvelope``, vehicles' ``envelopeKey``), peripheral
operations and location actions, unlinked locations, other block types, other connection
types (``ELBOW``, ``SLANTED``: their shape is the editor's, not the model's).

This module builds the roadmap's parts, not the :class:`~traffic_opt.geometry.Roadmap`
(which calls it), so that the two never import each other.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import ProblemError
from .curves import KINK_TOLERANCE_RAD, CurveLane
from .imports import ImportReport
from .lanes import Node

__all__ = ["opentcs_parts"]

_CURVED = ("BEZIER", "BEZIER_3", "POLYPATH")


def _num(el, key: str, where: str, default=None) -> float:
    raw = el.get(key)
    if raw is None:
        if default is None:
            raise ProblemError(f"missing attribute {key!r}", where)
        return default
    try:
        return float(raw)
    except ValueError:
        raise ProblemError(f"attribute {key!r} is not a number: {raw!r}", where) from None


def opentcs_parts(
    path: str | os.PathLike,
    *,
    length_tolerance: float = 0.1,
    kink_tolerance_rad: float = KINK_TOLERANCE_RAD,
) -> dict:
    """The keyword arguments of :class:`~traffic_opt.geometry.Roadmap` for an openTCS model.

    Returns
    -------
    dict
        ``nodes``, ``lanes``, ``locations``, ``blocks`` and ``import_report`` (an
        :class:`ImportReport` whose ``kinks`` is filled in by the caller).

    Raises
    ------
    ProblemError
        For a file that is not an openTCS model, or an element that cannot be imported
        (naming it as ``path[name=...]``).
    """
    if not math.isfinite(length_tolerance) or length_tolerance < 0:
        raise ProblemError(f"must be finite and >= 0, got {length_tolerance}", "length_tolerance")
    src = Path(path)
    try:
        root = ET.parse(src).getroot()
    except (ET.ParseError, OSError) as exc:
        raise ProblemError(f"not a readable XML file ({exc})", file=str(src)) from None
    if root.tag != "model":
        raise ProblemError(f"expected an openTCS <model>, got <{root.tag}>", file=str(src))
    dropped: dict[str, list[str]] = {}
    warns: list[str] = []

    def drop(kind: str, name: str) -> None:
        dropped.setdefault(kind, []).append(name)

    layout = root.find("visualLayout")
    sx = _num(layout, "scaleX", "visualLayout", 50.0) if layout is not None else 50.0
    sy = _num(layout, "scaleY", "visualLayout", 50.0) if layout is not None else 50.0

    xy: dict[str, tuple[float, float]] = {}
    for el in root.findall("point"):
        name = el.get("name")
        where = f"point[name={name!r}]"
        if not name:
            raise ProblemError("a point needs a name", "point")
        if name in xy:
            raise ProblemError(f"duplicate point {name!r}", where)
        xy[name] = (_num(el, "positionX", where) / 1000, _num(el, "positionY", where) / 1000)
        if el.find("vehicleEnvelope") is not None:
            drop("envelopes", where)

    lanes: list[CurveLane] = []
    declared: dict[str, float] = {}
    reverse: list[str] = []
    for el in root.findall("path"):
        name = el.get("name")
        where = f"path[name={name!r}]"
        a, b = el.get("sourcePoint"), el.get("destinationPoint")
        for key, p in (("sourcePoint", a), ("destinationPoint", b)):
            if p not in xy:
                raise ProblemError(f"unknown point {p!r}", f"{where}.{key}")
        if el.find("vehicleEnvelope") is not None:
            drop("envelopes", where)
        if el.find("peripheralOperation") is not None:
            drop("actions", where)
        if el.get("locked", "false") == "true":
            drop("locked paths", where)
            continue
        if _num(el, "maxReverseVelocity", where, 0.0) > 0:
            reverse.append(where)
        v_fwd = _num(el, "maxVelocity", where, 0.0)
        if v_fwd <= 0:
            drop("paths without forward travel", where)
            continue
        lay = el.find("pathLayout")
        kind = lay.get("connectionType", "DIRECT") if lay is not None else "DIRECT"
        inner = [
            (_num(c, "x", where) * sx / 1000, -_num(c, "y", where) * sy / 1000)
            for c in (lay.findall("controlPoint") if lay is not None else [])
        ]
        pts = np.array([xy[a], *inner, xy[b]]) if kind in _CURVED else np.array([xy[a], xy[b]])
        if kind not in ("DIRECT", *_CURVED):
            drop(f"{kind} paths", where)
            continue
        try:
            if kind in ("DIRECT", "POLYPATH"):
                lane = CurveLane.polyline(name, a, b, pts, v_max_mps=v_fwd / 1000)
            elif kind == "BEZIER" and len(inner) == 2:
                lane = CurveLane.bezier(name, a, b, pts, v_max_mps=v_fwd / 1000)
            elif kind == "BEZIER_3" and len(pts) % 3 == 1 and len(pts) >= 4:
                k = (len(pts) - 1) // 3  # k cubic pieces: triple interior knots
                knots = np.concatenate(([0.0] * 4, np.repeat(np.arange(1, k), 3), [k] * 4))
                lane = CurveLane.nurbs(
                    name, a, b, pts, np.ones(len(pts)), knots, 3, v_max_mps=v_fwd / 1000
                )
            else:
                raise ProblemError(f"a {kind} path with {len(inner)} control points", where)
        except ProblemError as exc:
            raise ProblemError(exc.reason, where) from None
        lanes.append(lane)
        if el.get("length") is not None:
            want = _num(el, "length", where) / 1000
            declared[name] = want
            if want > 0 and abs(lane.length_m - want) > length_tolerance * want:
                warns.append(
                    f"{where}: drawn length {lane.length_m:.4g} m differs from the declared "
                    f"length {want:.4g} m by {100 * (lane.length_m / want - 1):+.1f} % (more "
                    f"than {100 * length_tolerance:.3g} %)"
                )
    if reverse:
        dropped["reverse travel"] = reverse

    by_node: dict[str, list[float]] = {}
    for lane in lanes:  # a point's heading: its first outgoing lane's, else an incoming one's
        by_node.setdefault(lane.start, []).insert(0, float(lane.start_pose()[2]))
    for lane in lanes:
        by_node.setdefault(lane.end, []).append(float(lane.end_pose()[2]))
    nodes = tuple(Node(n, x, y, by_node.get(n, [0.0])[0]) for n, (x, y) in xy.items())

    locations: dict[str, tuple[str, ...]] = {}
    for el in root.findall("location"):
        name = el.get("name")
        where = f"location[name={name!r}]"
        links = [lk.get("point") for lk in el.findall("link")]
        for p in links:
            if p not in xy:
                raise ProblemError(f"unknown point {p!r}", f"{where}.link")
        if not links:
            drop("unlinked locations", where)
            continue
        locations[name] = tuple(links)
    for el in root.findall("locationType"):
        ops = el.findall("allowedOperation") + el.findall("allowedPeripheralOperation")
        if ops:
            drop("actions", f"locationType[name={el.get('name')!r}]")
    for el in root.findall("vehicle"):
        if el.get("envelopeKey"):
            drop("envelopes", f"vehicle[name={el.get('name')!r}]")

    lane_ids = {ln.id for ln in lanes}
    blocks: dict[str, tuple[str, ...]] = {}
    for el in root.findall("block"):
        name = el.get("name")
        where = f"block[name={name!r}]"
        if el.get("type", "SINGLE_VEHICLE_ONLY") != "SINGLE_VEHICLE_ONLY":
            drop(f"{el.get('type')} blocks", where)
            continue
        members: list[str] = []
        for m in el.findall("member"):
            ref = m.get("name")
            if ref in lane_ids:
                members.append(ref)
            elif ref in xy:
                members += [ln.id for ln in lanes if ref in (ln.start, ln.end)]
            elif ref in locations:
                continue  # a location is reached over its points' lanes
            else:
                warns.append(f"{where}: member {ref!r} is not an imported path or point")
        members = list(dict.fromkeys(members))
        if len(members) >= 2:
            blocks[name] = tuple(members)
        else:
            drop("blocks of fewer than two lanes", where)

    report = ImportReport(
        source=src.name,
        format="opentcs",
        counts={
            "nodes": len(nodes),
            "lanes": len(lanes),
            "locations": len(locations),
            "blocks": len(blocks),
        },
        kinks=0,
        kink_tolerance_rad=float(kink_tolerance_rad),
        dropped={k: tuple(v) for k, v in dropped.items()},
        warnings=tuple(warns),
        declared_length_m=declared,
    )
    return {
        "nodes": nodes,
        "lanes": tuple(lanes),
        "locations": locations,
        "blocks": blocks,
        "import_report": report,
    }
