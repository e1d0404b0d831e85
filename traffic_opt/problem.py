"""The scheduling problem: vehicles on segmented paths, conflict zones, optional geometry.

A :class:`Problem` is immutable data. Its vehicles and conflicts are small frozen dataclasses
holding numpy arrays; the flat arrays that the formulations use (all segments of all vehicles
concatenated, ``offsets`` marking where each vehicle starts) are derived once and cached.

JSON format ``traffic_opt.problem/1`` (see DESIGN.md)::

    {"format": "traffic_opt.problem/1", "clearance_time": 0.0,
     "vehicles": [{"id": "agv1", "release_time": 0.0, "v0": 0.0, "a0": 0.0,
                   "a_max": 1.0, "j_max": 2.0,
                   "segments": [{"length": 1.0, "v_min": 0.02, "v_max": 1.5}]}],
     "conflicts": [{"vehicles": ["agv1", "agv2"], "segments": [[3, 5], [7, 8]]}],
     "geometry": {"footprint_radius": 0.6,
                  "vehicles": {"agv1": {"s": [0.0], "x": [0.0], "y": [0.0]}}}}

``a_max``/``j_max`` (acceleration and jerk limits of the vehicle) and ``geometry`` are optional.
Every validation error is a :class:`~traffic_opt.errors.ProblemError` naming the JSON path of
the offending field.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ProblemError

FORMAT = "traffic_opt.problem/1"

__all__ = [
    "FORMAT",
    "Conflict",
    "Geometry",
    "PathGeometry",
    "Problem",
    "Vehicle",
    "load_problem",
]


def _frozen_array(values, path: str, *, name: str) -> np.ndarray:
    try:
        arr = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f"{name} must be numbers", path) from None
    arr.setflags(write=False)
    return arr


def _finite_number(value, path: str, *, allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ProblemError(f"expected a number, got {type(value).__name__}", path)
    try:
        value = float(value)
    except OverflowError:
        raise ProblemError("must be finite, got an integer too large for a float", path) from None
    if not math.isfinite(value):
        raise ProblemError(f"must be finite, got {value}", path)
    return value


# --------------------------------------------------------------------------------------------
# Input objects
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Vehicle:
    """One vehicle and its segmented path.

    Parameters
    ----------
    id
        Unique name of the vehicle.
    length_m, v_min_mps, v_max_mps
        Per-segment length and speed bounds, shape ``(n,)``; ``0 < v_min <= v_max``.
    release_time_s
        The time the vehicle may start its path (before it, it stands at the path start).
    v0_mps, a0_mps2
        Speed and acceleration at the release time (the smoother starts from them).
    a_max_mps2, j_max_mps3
        Optional drivability limits (peak |a| and |j| of the smoothed plan).
    """

    id: str
    length_m: np.ndarray
    v_min_mps: np.ndarray
    v_max_mps: np.ndarray
    release_time_s: float = 0.0
    v0_mps: float = 0.0
    a0_mps2: float = 0.0
    a_max_mps2: float | None = None
    j_max_mps3: float | None = None

    def __post_init__(self):
        self._validate(f"vehicles[{self.id!r}]")

    def _validate(self, path: str) -> None:
        if not isinstance(self.id, str) or not self.id:
            raise ProblemError("vehicle id must be a non-empty string", f"{path}.id")
        for name in ("length_m", "v_min_mps", "v_max_mps"):
            arr = _frozen_array(getattr(self, name), f"{path}.segments", name=name)
            if arr.ndim != 1:
                raise ProblemError(f"{name} must be one-dimensional", f"{path}.segments")
            object.__setattr__(self, name, arr)
        n = self.length_m.size
        if n == 0:
            raise ProblemError("a vehicle needs at least one segment", f"{path}.segments")
        if self.v_min_mps.size != n or self.v_max_mps.size != n:
            raise ProblemError(
                "length, v_min and v_max must have one entry per segment", f"{path}.segments"
            )
        for name, arr, key in (
            ("length", self.length_m, "length"),
            ("v_min", self.v_min_mps, "v_min"),
            ("v_max", self.v_max_mps, "v_max"),
        ):
            bad = np.flatnonzero(~np.isfinite(arr) | (arr <= 0))
            if bad.size:
                k = int(bad[0])
                raise ProblemError(
                    f"{name} must be finite and > 0, got {arr[k]}", f"{path}.segments[{k}].{key}"
                )
        bad = np.flatnonzero(self.v_min_mps > self.v_max_mps)
        if bad.size:
            k = int(bad[0])
            raise ProblemError(
                f"v_min ({self.v_min_mps[k]}) exceeds v_max ({self.v_max_mps[k]})",
                f"{path}.segments[{k}].v_min",
            )
        for name, key in (
            ("release_time_s", "release_time"),
            ("v0_mps", "v0"),
            ("a0_mps2", "a0"),
        ):
            object.__setattr__(self, name, _finite_number(getattr(self, name), f"{path}.{key}"))
        if self.v0_mps < 0:
            raise ProblemError(f"must be >= 0, got {self.v0_mps}", f"{path}.v0")
        if self.v0_mps == 0 and self.a0_mps2 < 0:
            # No trajectory with v >= 0 starts at rest while braking.
            raise ProblemError(
                f"a vehicle at rest cannot start braking (a0 = {self.a0_mps2} < 0)", f"{path}.a0"
            )
        for name, key in (("a_max_mps2", "a_max"), ("j_max_mps3", "j_max")):
            value = _finite_number(getattr(self, name), f"{path}.{key}", allow_none=True)
            if value is not None and value <= 0:
                raise ProblemError(f"must be > 0, got {value}", f"{path}.{key}")
            object.__setattr__(self, name, value)

    @property
    def n_segments(self) -> int:
        return int(self.length_m.size)

    @property
    def path_length_m(self) -> float:
        return float(self.length_m.sum())

    @cached_property
    def segment_start_m(self) -> np.ndarray:
        """Arc length at the start of every segment and at the path end, shape ``(n+1,)``."""
        out = np.concatenate(([0.0], np.cumsum(self.length_m)))
        out.setflags(write=False)
        return out


@dataclass(frozen=True)
class Conflict:
    """A conflict zone shared by two vehicles.

    ``segments`` gives, for each vehicle, the inclusive range ``(first, last)`` of its
    segments that lie in the zone. Vehicle ``a`` occupies the zone from the entry of its
    segment ``first`` to the exit of its segment ``last``.
    """

    vehicles: tuple[str, str]
    segments: tuple[tuple[int, int], tuple[int, int]]

    def __post_init__(self):
        object.__setattr__(self, "vehicles", tuple(self.vehicles))
        object.__setattr__(self, "segments", tuple(tuple(int(v) for v in r) for r in self.segments))


@dataclass(frozen=True)
class PathGeometry:
    """A vehicle's path in the plane, as a polyline sampled in arc length ``s``."""

    s_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray

    def point(self, s) -> np.ndarray:
        """Linear interpolation of the position at arc length(s) ``s``; returns ``(..., 2)``."""
        s = np.asarray(s, dtype=float)
        return np.stack(
            [np.interp(s, self.s_m, self.x_m), np.interp(s, self.s_m, self.y_m)], axis=-1
        )


@dataclass(frozen=True)
class Geometry:
    """Optional plane geometry of a problem: each vehicle's path and the footprint radius."""

    footprint_radius_m: float
    paths: Mapping[str, PathGeometry]


# --------------------------------------------------------------------------------------------
# The problem
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Problem:
    """An immutable scheduling problem.

    Parameters
    ----------
    vehicles
        The vehicles, each with its segments.
    conflicts
        Conflict zones between pairs of vehicles.
    clearance_time_s
        Minimum time between one vehicle leaving a zone and the next entering it.
    geometry
        Optional plane geometry, used by the verifier's distance check.
    """

    vehicles: tuple[Vehicle, ...]
    conflicts: tuple[Conflict, ...] = ()
    clearance_time_s: float = 0.0
    geometry: Geometry | None = None
    _index: dict = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self):
        object.__setattr__(self, "vehicles", tuple(self.vehicles))
        object.__setattr__(self, "conflicts", tuple(self.conflicts))
        if not self.vehicles:
            raise ProblemError("a problem needs at least one vehicle", "vehicles")
        index: dict[str, int] = {}
        for i, v in enumerate(self.vehicles):
            if not isinstance(v, Vehicle):
                raise ProblemError("expected a Vehicle", f"vehicles[{i}]")
            if v.id in index:
                raise ProblemError(f"duplicate vehicle id {v.id!r}", f"vehicles[{i}].id")
            index[v.id] = i
        object.__setattr__(self, "_index", index)
        ct = _finite_number(self.clearance_time_s, "clearance_time")
        if ct < 0:
            raise ProblemError(f"must be >= 0, got {ct}", "clearance_time")
        object.__setattr__(self, "clearance_time_s", ct)
        self._validate_conflicts()
        if self.geometry is not None:
            self._validate_geometry()

    def _validate_conflicts(self) -> None:
        """Vectorised checks of all conflicts; the first bad one gets the precise message.

        Fast path: once every conflict is known to have two vehicles and two ``(first,
        last)`` ranges, ``np.fromiter`` over flattened C-level iterators (no per-conflict
        Python code, which dominated on tens of thousands of zones) builds the index arrays.
        Anything else (a wrong shape, an unknown id, a non-number) takes the conflict-by-
        conflict loop, which hands the first bad conflict to :meth:`_validate_conflict`.
        """
        from itertools import chain
        from operator import attrgetter

        C = len(self.conflicts)
        index = self._index
        veh = seg = None
        try:
            vehicles = list(map(attrgetter("vehicles"), self.conflicts))
            segments = list(map(attrgetter("segments"), self.conflicts))
            ranges = list(chain.from_iterable(segments))
            if set(map(len, vehicles)) | set(map(len, segments)) | set(map(len, ranges)) <= {2}:
                veh = np.fromiter(map(index.__getitem__, chain.from_iterable(vehicles)),
                                  dtype=int, count=2 * C).reshape(C, 2)
                seg = np.fromiter(chain.from_iterable(ranges), dtype=int,
                                  count=4 * C).reshape(C, 2, 2)
        except (KeyError, TypeError, ValueError):
            veh = seg = None
        if veh is None:
            veh = np.empty((C, 2), dtype=int)
            seg = np.empty((C, 2, 2), dtype=int)
            for c, conflict in enumerate(self.conflicts):
                try:
                    (va, vb), ((fa, la), (fb, lb)) = conflict.vehicles, conflict.segments
                    veh[c] = index[va], index[vb]
                    seg[c] = (fa, la), (fb, lb)
                except (KeyError, TypeError, ValueError):
                    self._validate_conflict(c, conflict)
                    raise  # pragma: no cover - the slow path raises the precise error
        n = np.array([v.n_segments for v in self.vehicles])
        bad = (
            (veh[:, 0] == veh[:, 1])
            | np.any(seg[:, :, 0] > seg[:, :, 1], axis=1)
            | np.any(seg[:, :, 0] < 0, axis=1)
            | np.any(seg[:, :, 1] >= n[veh], axis=1)
        )
        if bad.any():
            c = int(np.flatnonzero(bad)[0])
            self._validate_conflict(c, self.conflicts[c])
        veh.setflags(write=False)
        seg.setflags(write=False)
        # Seed the cached index arrays (cached_property reads the instance dict first).
        self.__dict__["conflict_vehicles"] = veh
        self.__dict__["conflict_segments"] = seg

    def _validate_conflict(self, c: int, conflict: Conflict) -> None:
        path = f"conflicts[{c}]"
        if len(conflict.vehicles) != 2:
            raise ProblemError("a conflict names exactly two vehicles", f"{path}.vehicles")
        if len(conflict.segments) != 2 or any(len(r) != 2 for r in conflict.segments):
            raise ProblemError(
                "segments must be two [first, last] ranges, one per vehicle", f"{path}.segments"
            )
        for j, vid in enumerate(conflict.vehicles):
            if vid not in self._index:
                raise ProblemError(f"unknown vehicle id {vid!r}", f"{path}.vehicles[{j}]")
        if conflict.vehicles[0] == conflict.vehicles[1]:
            raise ProblemError(
                f"vehicle {conflict.vehicles[0]!r} is in conflict with itself", f"{path}.vehicles"
            )
        for j, (vid, (first, last)) in enumerate(zip(conflict.vehicles, conflict.segments)):
            n = self.vehicles[self._index[vid]].n_segments
            if first > last:
                raise ProblemError(
                    f"segment range [{first}, {last}] is reversed", f"{path}.segments[{j}]"
                )
            if first < 0 or last >= n:
                raise ProblemError(
                    f"segment range [{first}, {last}] is out of bounds for vehicle {vid!r} "
                    f"with {n} segments",
                    f"{path}.segments[{j}]",
                )

    def _validate_geometry(self) -> None:
        g = self.geometry
        r = _finite_number(g.footprint_radius_m, "geometry.footprint_radius")
        if r <= 0:
            raise ProblemError(f"must be > 0, got {r}", "geometry.footprint_radius")
        for vid in g.paths:
            if vid not in self._index:
                raise ProblemError(f"unknown vehicle id {vid!r}", f"geometry.vehicles.{vid}")
        for v in self.vehicles:
            path = f"geometry.vehicles.{v.id}"
            if v.id not in g.paths:
                raise ProblemError("every vehicle needs a path in the geometry block", path)
            p = g.paths[v.id]
            n = p.s_m.size
            if n < 2 or p.x_m.size != n or p.y_m.size != n:
                raise ProblemError("s, x and y must have the same length >= 2", path)
            for name, arr in (("s", p.s_m), ("x", p.x_m), ("y", p.y_m)):
                if not np.all(np.isfinite(arr)):
                    raise ProblemError("must be finite", f"{path}.{name}")
            if np.any(np.diff(p.s_m) <= 0):
                raise ProblemError("must be strictly increasing", f"{path}.s")
            if abs(p.s_m[0]) > 1e-9:
                raise ProblemError(f"must start at 0, got {p.s_m[0]}", f"{path}.s")
            total = v.path_length_m
            if abs(p.s_m[-1] - total) > 1e-6 * max(1.0, total):
                raise ProblemError(
                    f"ends at {p.s_m[-1]} but the segments add up to {total}", f"{path}.s"
                )

    # ---- lookups --------------------------------------------------------------------------

    @property
    def n_vehicles(self) -> int:
        return len(self.vehicles)

    @property
    def n_conflicts(self) -> int:
        return len(self.conflicts)

    @cached_property
    def vehicle_ids(self) -> tuple[str, ...]:
        return tuple(v.id for v in self.vehicles)

    def vehicle_index(self, vehicle_id: str) -> int:
        """Index of the vehicle with this id (``KeyError`` naming it if unknown)."""
        try:
            return self._index[vehicle_id]
        except KeyError:
            raise KeyError(f"unknown vehicle id {vehicle_id!r}") from None

    # ---- flat arrays (cached) -------------------------------------------------------------

    @cached_property
    def offsets(self) -> np.ndarray:
        """Start of each vehicle's segments in the flat arrays, shape ``(V+1,)``."""
        out = np.concatenate(([0], np.cumsum([v.n_segments for v in self.vehicles])))
        out.setflags(write=False)
        return out

    @property
    def n_segments(self) -> int:
        return int(self.offsets[-1])

    def _flat(self, name: str) -> np.ndarray:
        out = np.concatenate([getattr(v, name) for v in self.vehicles])
        out.setflags(write=False)
        return out

    @cached_property
    def length_m(self) -> np.ndarray:
        """All segment lengths, concatenated over vehicles."""
        return self._flat("length_m")

    @cached_property
    def v_min_mps(self) -> np.ndarray:
        return self._flat("v_min_mps")

    @cached_property
    def v_max_mps(self) -> np.ndarray:
        return self._flat("v_max_mps")

    @cached_property
    def segment_vehicle(self) -> np.ndarray:
        """Vehicle index of every flat segment."""
        out = np.repeat(np.arange(self.n_vehicles), np.diff(self.offsets))
        out.setflags(write=False)
        return out

    @cached_property
    def release_time_s(self) -> np.ndarray:
        out = np.array([v.release_time_s for v in self.vehicles])
        out.setflags(write=False)
        return out

    @cached_property
    def conflict_vehicles(self) -> np.ndarray:
        """Vehicle indices of every conflict, shape ``(C, 2)``."""
        out = np.array(
            [[self._index[a], self._index[b]] for a, b in (c.vehicles for c in self.conflicts)],
            dtype=int,
        ).reshape(-1, 2)
        out.setflags(write=False)
        return out

    @cached_property
    def conflict_segments(self) -> np.ndarray:
        """Inclusive segment ranges, shape ``(C, 2, 2)``: ``[c, j] = (first, last)``."""
        out = np.array([c.segments for c in self.conflicts], dtype=int).reshape(-1, 2, 2)
        out.setflags(write=False)
        return out

    def free_flow_times(self) -> np.ndarray:
        """Entry times of every segment (and arrival) at full speed, flat ``(N̄ + V,)``.

        Vehicle ``i``'s times are ``out[offsets[i] + i : offsets[i+1] + i + 1]``.
        """
        return self.entry_times(self.length_m / self.v_max_mps)

    def entry_times(self, seconds_per_segment: np.ndarray) -> np.ndarray:
        """Segment entry times τ (and the arrival) from per-segment durations, flat ``(N̄+V,)``.

        The layout puts vehicle ``i``'s ``n_i + 1`` times at
        ``time_offsets[i] : time_offsets[i+1]``.
        """
        dt = np.asarray(seconds_per_segment, dtype=float)
        # A per-vehicle cumulative sum on a zero-padded (V, n_max + 1) grid: exact per vehicle,
        # unlike one long cumsum with the earlier vehicles' totals subtracted again.
        rows, cols = self._time_grid
        grid = np.zeros((self.n_vehicles, int(self.n_times.max())))
        grid[:, 0] = self.release_time_s
        grid[rows[self.segment_slot], cols[self.segment_slot] + 1] = dt
        return np.cumsum(grid, axis=1)[rows, cols]

    @cached_property
    def _time_grid(self) -> tuple[np.ndarray, np.ndarray]:
        rows = np.repeat(np.arange(self.n_vehicles), self.n_times)
        starts = np.repeat(self.time_offsets[:-1], self.n_times)
        cols = np.arange(int(self.time_offsets[-1])) - starts
        return rows, cols

    @cached_property
    def segment_slot(self) -> np.ndarray:
        """Index into flat time arrays of every flat segment's entry time τ_k."""
        out = np.arange(self.n_segments) + self.segment_vehicle
        out.setflags(write=False)
        return out

    @cached_property
    def time_offsets(self) -> np.ndarray:
        """Start of each vehicle's block of ``n_i + 1`` times in flat time arrays."""
        out = self.offsets + np.arange(self.n_vehicles + 1)
        out.setflags(write=False)
        return out

    @cached_property
    def n_times(self) -> np.ndarray:
        out = np.diff(self.time_offsets)
        out.setflags(write=False)
        return out

    def conflict_time_indices(self) -> np.ndarray:
        """Indices into flat time arrays, shape ``(C, 2, 2)``: ``[c, j] = (entry, exit)``.

        Entry of vehicle j in conflict c is τ[first], exit is τ[last + 1].
        """
        tof = self.time_offsets[self.conflict_vehicles]  # (C, 2)
        seg = self.conflict_segments
        return np.stack([tof + seg[:, :, 0], tof + seg[:, :, 1] + 1], axis=-1)

    # ---- JSON ------------------------------------------------------------------------------

    @classmethod
    def from_json(cls, source: str | os.PathLike | Mapping[str, Any]) -> Problem:
        """Load a ``traffic_opt.problem/1`` document from a path, a JSON string or a dict."""
        return _problem_from_dict(_read_json(source))

    def to_json(self, path: str | os.PathLike | None = None, *, indent: int | None = None):
        """Return the JSON document as a dict; if ``path`` is given, also write it there."""
        doc = _problem_to_dict(self)
        if path is not None:
            Path(path).write_text(json.dumps(doc, indent=indent))
        return doc

    def replace_vehicles(self, vehicles: Sequence[Vehicle]) -> Problem:
        """A copy with other vehicle data (same ids), keeping conflicts and geometry."""
        return Problem(tuple(vehicles), self.conflicts, self.clearance_time_s, self.geometry)

    def __repr__(self) -> str:
        return (
            f"Problem({self.n_vehicles} vehicles, {self.n_segments} segments, "
            f"{self.n_conflicts} conflicts, clearance_time_s={self.clearance_time_s})"
        )


def load_problem(path: str | os.PathLike) -> Problem:
    """Load a problem from a ``traffic_opt.problem/1`` JSON file."""
    return Problem.from_json(Path(path))


# --------------------------------------------------------------------------------------------
# JSON reading with path-aware errors
# --------------------------------------------------------------------------------------------


def _read_json(source) -> dict:
    if isinstance(source, Mapping):
        return dict(source)
    if isinstance(source, os.PathLike) or (
        isinstance(source, str) and not source.lstrip().startswith("{")
    ):
        p = Path(source)
        try:
            text = p.read_text()
        except OSError as exc:
            raise ProblemError(f"cannot read {p}: {exc.strerror or exc}") from None
        except UnicodeDecodeError as exc:
            raise ProblemError(f"cannot read {p}: not UTF-8 text ({exc.reason})") from None
    elif isinstance(source, str):
        text = source
    else:
        raise ProblemError(f"expected a path, a JSON string or a dict, got {type(source).__name__}")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ProblemError(
            f"invalid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}"
        ) from None
    if not isinstance(doc, dict):
        raise ProblemError(f"the document must be a JSON object, got {type(doc).__name__}")
    return doc


_MISSING = object()


def field_of(d: Mapping, key: str, path: str, kind, default=_MISSING):
    """Read ``d[key]`` and check its type; errors name ``path.key``.

    ``kind`` is one of ``"number"``, ``"int"``, ``"str"``, ``"list"``, ``"dict"``.
    """
    where = f"{path}.{key}" if path else key
    if key not in d:
        if default is _MISSING:
            raise ProblemError("missing field", where)
        return default
    value = d[key]
    if kind == "number":
        return _finite_number(value, where)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ProblemError(f"expected an integer, got {type(value).__name__}", where)
        return value
    expected = {"str": str, "list": list, "dict": dict}[kind]
    if not isinstance(value, expected):
        raise ProblemError(f"expected a {kind}, got {type(value).__name__}", where)
    return value


def check_format(doc: Mapping, expected: str) -> None:
    """Raise a ProblemError unless ``doc["format"]`` is the expected version string."""
    fmt = field_of(doc, "format", "", "str")
    if fmt != expected:
        raise ProblemError(f"unknown format {fmt!r}, expected {expected!r}", "format")


def _number_list(value, path: str) -> np.ndarray:
    if not isinstance(value, list):
        raise ProblemError(f"expected a list, got {type(value).__name__}", path)
    for k, item in enumerate(value):
        _finite_number(item, f"{path}[{k}]")
    return np.array(value, dtype=float)


def _problem_from_dict(doc: Mapping) -> Problem:
    check_format(doc, FORMAT)
    clearance = field_of(doc, "clearance_time", "", "number", 0.0)
    vehicles_doc = field_of(doc, "vehicles", "", "list")
    vehicles = []
    ids: dict[str, int] = {}
    for i, vd in enumerate(vehicles_doc):
        path = f"vehicles[{i}]"
        if not isinstance(vd, dict):
            raise ProblemError(f"expected an object, got {type(vd).__name__}", path)
        vid = field_of(vd, "id", path, "str")
        if not vid:
            raise ProblemError("must be a non-empty string", f"{path}.id")
        if vid in ids:
            raise ProblemError(
                f"duplicate vehicle id {vid!r} (also vehicles[{ids[vid]}])", f"{path}.id"
            )
        ids[vid] = i
        segs = field_of(vd, "segments", path, "list")
        if not segs:
            raise ProblemError("a vehicle needs at least one segment", f"{path}.segments")
        cols = np.empty((3, len(segs)))
        for k, sd in enumerate(segs):
            sp = f"{path}.segments[{k}]"
            if not isinstance(sd, dict):
                raise ProblemError(f"expected an object, got {type(sd).__name__}", sp)
            for j, key in enumerate(("length", "v_min", "v_max")):
                cols[j, k] = field_of(sd, key, sp, "number")
        optional = {}
        for key, name in (("a_max", "a_max_mps2"), ("j_max", "j_max_mps3")):
            if key in vd and vd[key] is not None:
                optional[name] = field_of(vd, key, path, "number")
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
        pair = field_of(cd, "vehicles", path, "list")
        if len(pair) != 2:
            raise ProblemError("a conflict names exactly two vehicles", f"{path}.vehicles")
        for j, vid in enumerate(pair):
            if not isinstance(vid, str):
                raise ProblemError(
                    f"expected a vehicle id string, got {type(vid).__name__}",
                    f"{path}.vehicles[{j}]",
                )
        ranges = field_of(cd, "segments", path, "list")
        if len(ranges) != 2:
            raise ProblemError("expected two [first, last] ranges", f"{path}.segments")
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
        radius = field_of(gd, "footprint_radius", "geometry", "number")
        paths = {}
        for vid, pd in field_of(gd, "vehicles", "geometry", "dict").items():
            gp = f"geometry.vehicles.{vid}"
            if not isinstance(pd, dict):
                raise ProblemError(f"expected an object, got {type(pd).__name__}", gp)
            arrays = [
                _number_list(field_of(pd, key, gp, "list"), f"{gp}.{key}") for key in "sxy"
            ]
            for arr in arrays:
                arr.setflags(write=False)
            paths[vid] = PathGeometry(*arrays)
        geometry = Geometry(radius, paths)
    return Problem(tuple(vehicles), tuple(conflicts), clearance, geometry)


def _problem_to_dict(p: Problem) -> dict:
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
