"""The ``traffic_opt.problem/1`` JSON document: read into a problem's parts, written back.

The reader checks every field (a :class:`~traffic_opt.errors.ProblemError` naming its JSON
path) and returns the parts; :meth:`Problem.from_json <traffic_opt.problem.Problem.from_json>`
builds the problem from them, so this module never needs the :class:`Problem` class itself.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..errors import ProblemError
from ..jsonio import (
    check_format,
    check_keys,
    check_unique_keys,
    field_of,
    number_list,
    objects_with_ids,
)
from .parts import Conflict, Geometry, PathGeometry, Vehicle

if TYPE_CHECKING:
    from .model import Problem

FORMAT = "traffic_opt.problem/1"

__all__ = ["FORMAT", "ProblemParts", "problem_parts_from_dict", "problem_to_dict"]

# The fields of each object of the format (any other key, unless an ``x-`` extension, is an
# error: a misspelt optional field would silently take its default).
_TOP = ("format", "clearance_time", "vehicles", "conflicts", "geometry")
_VEHICLE = ("id", "release_time", "v0", "a0", "a_max", "j_max", "segments", "stops")
_SEGMENT = ("length", "v_min", "v_max")
_STOP = ("boundary",)
_CONFLICT = ("vehicles", "segments")
_GEOMETRY = ("footprint_radius", "vehicles")
_PATH = ("s", "x", "y")


class ProblemParts(NamedTuple):
    """The arguments of :class:`~traffic_opt.problem.Problem`, in its order."""

    vehicles: tuple[Vehicle, ...]
    conflicts: tuple[Conflict, ...]
    clearance_time_s: float
    geometry: Geometry | None


def problem_parts_from_dict(doc: Mapping) -> ProblemParts:
    """The parts of a ``traffic_opt.problem/1`` document (a parsed JSON object).

    Raises
    ------
    ProblemError
        For a bad format tag or field, naming its JSON path (the checks that need the whole
        problem, such as conflict ranges, are left to :class:`~traffic_opt.problem.Problem`).
    """
    check_format(doc, FORMAT)
    check_keys(doc, _TOP, "")
    clearance = field_of(doc, "clearance_time", "", "number", 0.0)
    vehicles_doc = field_of(doc, "vehicles", "", "list")
    vehicles = []
    for path, vd, vid in objects_with_ids(vehicles_doc, "vehicles", _VEHICLE, "vehicle"):
        segs = field_of(vd, "segments", path, "list")
        if not segs:
            raise ProblemError("a vehicle needs at least one segment", f"{path}.segments")
        cols = np.empty((3, len(segs)))
        for k, sd in enumerate(segs):
            sp = f"{path}.segments[{k}]"
            if not isinstance(sd, dict):
                raise ProblemError(f"expected an object, got {type(sd).__name__}", sp)
            check_keys(sd, _SEGMENT, sp)
            for j, key in enumerate(_SEGMENT):
                cols[j, k] = field_of(sd, key, sp, "number")
        optional = {}
        for key, name in (("a_max", "a_max_mps2"), ("j_max", "j_max_mps3")):
            if key in vd and vd[key] is not None:
                optional[name] = field_of(vd, key, path, "number")
        stops = []
        for j, sd in enumerate(field_of(vd, "stops", path, "list", [])):
            sp = f"{path}.stops[{j}]"
            if not isinstance(sd, dict):
                raise ProblemError(f"expected an object, got {type(sd).__name__}", sp)
            check_keys(sd, _STOP, sp)
            stops.append(field_of(sd, "boundary", sp, "int"))
        try:
            vehicles.append(
                Vehicle(
                    id=vid,
                    length_m=cols[0],
                    v_min_mps=cols[1],
                    v_max_mps=cols[2],
                    release_time_s=field_of(vd, "release_time", path, "number", 0.0),
                    v0_mps=field_of(vd, "v0", path, "number", 0.0),
                    a0_mps2=field_of(vd, "a0", path, "number", 0.0),
                    stop_boundaries=stops,
                    **optional,
                )
            )
        except ProblemError as exc:
            # Re-anchor the vehicle's own messages on its list position.
            where = (exc.path or "").replace(f"vehicles[{vid!r}]", path)
            raise ProblemError(exc.reason, where) from None
    conflicts = []
    for c, cd in enumerate(field_of(doc, "conflicts", "", "list", [])):
        path = f"conflicts[{c}]"
        if not isinstance(cd, dict):
            raise ProblemError(f"expected an object, got {type(cd).__name__}", path)
        check_keys(cd, _CONFLICT, path)
        pair = field_of(cd, "vehicles", path, "list")
        if len(pair) < 2:
            raise ProblemError("a conflict names at least two occupancies (vehicles)",
                               f"{path}.vehicles")
        for j, vid in enumerate(pair):
            if not isinstance(vid, str):
                raise ProblemError(
                    f"expected a vehicle id string, got {type(vid).__name__}",
                    f"{path}.vehicles[{j}]",
                )
        ranges = field_of(cd, "segments", path, "list")
        if len(ranges) != len(pair):
            raise ProblemError(f"expected {len(pair)} [first, last] ranges, one per entry of "
                               "vehicles", f"{path}.segments")
        for j, r in enumerate(ranges):
            if not isinstance(r, list) or len(r) != 2:
                raise ProblemError("expected a [first, last] pair", f"{path}.segments[{j}]")
            for m, v in enumerate(r):
                if isinstance(v, bool) or not isinstance(v, int):
                    raise ProblemError(
                        f"expected an integer, got {type(v).__name__}", f"{path}.segments[{j}][{m}]"
                    )
        conflicts.append(Conflict(tuple(pair), tuple(tuple(r) for r in ranges)))
    geometry = None
    if "geometry" in doc and doc["geometry"] is not None:
        gd = field_of(doc, "geometry", "", "dict")
        check_keys(gd, _GEOMETRY, "geometry")
        radius = field_of(gd, "footprint_radius", "geometry", "number")
        paths = {}
        by_id = field_of(gd, "vehicles", "geometry", "dict")
        check_unique_keys(by_id, "geometry.vehicles")
        for vid, pd in by_id.items():
            gp = f"geometry.vehicles.{vid}"
            if not isinstance(pd, dict):
                raise ProblemError(f"expected an object, got {type(pd).__name__}", gp)
            check_keys(pd, _PATH, gp)
            arrays = [
                number_list(field_of(pd, key, gp, "list"), f"{gp}.{key}") for key in "sxy"
            ]
            for arr in arrays:
                arr.setflags(write=False)
            paths[vid] = PathGeometry(*arrays)
        geometry = Geometry(radius, paths)
    return ProblemParts(tuple(vehicles), tuple(conflicts), clearance, geometry)



def problem_to_dict(p: Problem) -> dict:
    """The ``traffic_opt.problem/1`` document of a problem, as a JSON-ready dict."""
    vehicles = []
    for v in p.vehicles:
        vd = {
            "id": v.id,
            "release_time": v.release_time_s,
            "v0": v.v0_mps,
            "a0": v.a0_mps2,
        }
        if v.a_max_mps2 is not None:
            vd["a_max"] = v.a_max_mps2
        if v.j_max_mps3 is not None:
            vd["j_max"] = v.j_max_mps3
        vd["segments"] = [
            {"length": float(ln), "v_min": float(lo), "v_max": float(hi)}
            for ln, lo, hi in zip(v.length_m, v.v_min_mps, v.v_max_mps)
        ]
        if v.stop_boundaries.size:
            vd["stops"] = [{"boundary": int(b)} for b in v.stop_boundaries]
        vehicles.append(vd)
    doc = {
        "format": FORMAT,
        "clearance_time": p.clearance_time_s,
        "vehicles": vehicles,
        "conflicts": [
            {"vehicles": list(c.vehicles), "segments": [list(r) for r in c.segments]}
            for c in p.conflicts
        ],
    }
    if p.geometry is not None:
        doc["geometry"] = {
            "footprint_radius": p.geometry.footprint_radius_m,
            "vehicles": {
                vid: {"s": g.s_m.tolist(), "x": g.x_m.tolist(), "y": g.y_m.tolist()}
                for vid, g in p.geometry.paths.items()
            },
        }
    return doc
