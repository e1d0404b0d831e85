"""The roadmap: nodes with poses, directed clothoid lanes between them, named locations.

A lane joins the poses of its two end nodes with a clothoid curve built by pyclothoids (the
Clothoids library the paper cites): ``"g1"`` is the single G1 Hermite clothoid through the two
poses (a straight line or a circular arc when they allow it), ``"g2"`` the three-piece G2
clothoid list that also matches a curvature at each end (``kappa_from``, ``kappa_to``; 0 makes
a turn curvature-continuous with straight lanes). Every lane is checked against the map's
curvature limit (minimum turning radius) and sharpness limit (``|dκ/ds|``); a violation is a
:class:`~traffic_opt.errors.ProblemError` naming the lane. Joints between G1 lanes may jump in
curvature: the limits are per lane, as in the paper.

JSON format ``traffic_opt.map/1``::

    {"format": "traffic_opt.map/1",
     "limits": {"min_turn_radius": 1.5, "max_sharpness": 0.5},
     "nodes": [{"id": "n0", "x": 0.0, "y": 0.0, "theta": 0.0}],
     "lanes": [{"id": "l0", "from": "n0", "to": "n1", "shape": "g1"},
               {"id": "l1", "from": "n1", "to": "n2", "shape": "g2",
                "kappa_from": 0.0, "kappa_to": 0.0}],
     "locations": {"dock": ["n2"]},
     "racks": [[x0, y0, x1, y1]], "gates": ["dock"]}

``limits``, ``locations``, ``racks`` and ``gates`` are optional. A location names one place
that may carry several nodes (the same point, one per heading); routes may start and end at
any of them. Node ids are valid route ends too.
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
from pyclothoids import Clothoid, SolveG2

from ..errors import ProblemError
from ..problem import _read_json, check_format, field_of

MAP_FORMAT = "traffic_opt.map/1"
SHAPES = ("g1", "g2")
_POSE_TOL_M = 1e-9

__all__ = [
    "MAP_FORMAT",
    "FlatTable",
    "Lane",
    "LaneSamples",
    "Node",
    "Roadmap",
    "load_roadmap",
    "roadmap_from_spec",
]


@dataclass(frozen=True)
class Node:
    """A pose in the plane: position (m) and heading (rad, counter-clockwise from +x)."""

    id: str
    x_m: float
    y_m: float
    theta_rad: float


@dataclass(frozen=True, eq=False)
class Lane:
    """A directed clothoid lane from node ``start`` to node ``end``.

    Build lanes with :meth:`between`. ``pieces`` holds the clothoid parameters
    ``(x0, y0, θ0, κ0, dκ/ds, length)`` of each piece, shape ``(P, 6)``.
    """

    id: str
    start: str
    end: str
    shape: str
    kappa_start_1pm: float
    kappa_end_1pm: float
    pieces: np.ndarray
    clothoids: tuple[Clothoid, ...] = field(repr=False)

    @classmethod
    def between(
        cls,
        lane_id: str,
        a: Node,
        b: Node,
        shape: str = "g1",
        kappa_start_1pm: float = 0.0,
        kappa_end_1pm: float = 0.0,
        *,
        path: str | None = None,
    ) -> Lane:
        """The clothoid lane from pose ``a`` to pose ``b``.

        Raises
        ------
        ProblemError
            For an unknown shape or when the clothoid cannot be fitted (naming ``path``).
        """
        where = path or f"lane {lane_id!r}"
        if shape not in SHAPES:
            raise ProblemError(f"unknown lane shape {shape!r}, expected one of {SHAPES}", where)
        if a.x_m == b.x_m and a.y_m == b.y_m:
            raise ProblemError(
                f"nodes {a.id!r} and {b.id!r} are at the same point: no clothoid joins them",
                where,
            )

        def fail(why: str) -> ProblemError:
            return ProblemError(
                f"cannot fit a {shape.upper()} clothoid from node {a.id!r} to node {b.id!r} "
                f"({why})",
                where,
            )

        try:
            if shape == "g1":
                curves = (
                    Clothoid.G1Hermite(a.x_m, a.y_m, a.theta_rad, b.x_m, b.y_m, b.theta_rad),
                )
            else:
                curves = tuple(
                    SolveG2(
                        a.x_m, a.y_m, a.theta_rad, kappa_start_1pm,
                        b.x_m, b.y_m, b.theta_rad, kappa_end_1pm,
                    )
                )
            pieces = np.array([c.Parameters for c in curves], dtype=float)
            if not np.all(np.isfinite(pieces)) or np.any(pieces[:, 5] < 0):
                raise fail("the fitted curve is degenerate")
            # The solvers report no failure: check that the curve really joins the two poses.
            end = curves[-1]
            miss = math.hypot(end.XEnd - b.x_m, end.YEnd - b.y_m)
            turn = abs(_wrap(end.ThetaEnd - b.theta_rad))
        except RuntimeError as exc:  # the Clothoids library throws, e.g. on a tiny distance
            lines = str(exc).strip().splitlines()
            raise fail(f"the Clothoids library failed: {lines[-1] if lines else 'no detail'}") \
                from None
        pieces.setflags(write=False)
        lane = cls(lane_id, a.id, b.id, shape, float(kappa_start_1pm), float(kappa_end_1pm),
                   pieces, curves)
        if lane.length_m <= 0 or not math.isfinite(lane.length_m) or miss > 1e-7 or turn > 1e-7:
            raise fail(f"end misses by {miss:.3g} m, {turn:.3g} rad")
        return lane

    # ---- shape figures ---------------------------------------------------------------------

    @cached_property
    def piece_start_m(self) -> np.ndarray:
        """Arc length at the start of each piece and at the lane end, shape ``(P+1,)``."""
        out = np.concatenate(([0.0], np.cumsum(self.pieces[:, 5])))
        out.setflags(write=False)
        return out

    @property
    def length_m(self) -> float:
        return float(self.piece_start_m[-1])

    @cached_property
    def max_abs_curvature_1pm(self) -> float:
        """``max |κ|`` over the lane (κ is linear on each piece: its ends bound it)."""
        k0, dk, ln = self.pieces[:, 3], self.pieces[:, 4], self.pieces[:, 5]
        return float(np.max(np.maximum(np.abs(k0), np.abs(k0 + dk * ln))))

    @cached_property
    def max_abs_sharpness_1pm2(self) -> float:
        """``max |dκ/ds|`` over the lane."""
        return float(np.max(np.abs(self.pieces[:, 4])))

    @property
    def is_straight(self) -> bool:
        return bool(np.all(self.pieces[:, 3:5] == 0.0))

    # ---- evaluation ------------------------------------------------------------------------

    def evaluate(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, heading and curvature at arc length(s) ``s`` (clipped to the lane).

        Straight and circular pieces are evaluated in closed form (vectorised); true spirals
        go through the Clothoids library point by point.
        """
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length_m)
        k = np.clip(np.searchsorted(self.piece_start_m, s, side="right") - 1, 0,
                    len(self.pieces) - 1)
        u = s - self.piece_start_m[k]
        x0, y0, th0, k0, dk, _ = self.pieces[k].T
        theta = th0 + k0 * u + 0.5 * dk * u * u
        kappa = k0 + dk * u
        x = np.empty_like(s)
        y = np.empty_like(s)
        line = (k0 == 0) & (dk == 0)
        x[line] = x0[line] + u[line] * np.cos(th0[line])
        y[line] = y0[line] + u[line] * np.sin(th0[line])
        arc = (k0 != 0) & (dk == 0)
        if np.any(arc):
            kk = k0[arc]
            x[arc] = x0[arc] + (np.sin(theta[arc]) - np.sin(th0[arc])) / kk
            y[arc] = y0[arc] - (np.cos(theta[arc]) - np.cos(th0[arc])) / kk
        for j in np.flatnonzero(dk != 0):
            c = self.clothoids[k[j]]
            x[j] = c.X(float(u[j]))
            y[j] = c.Y(float(u[j]))
        return x, y, theta, kappa

    def sample(self, max_step_m: float) -> np.ndarray:
        """Uniform arc lengths ``0 … length`` with a spacing of at most ``max_step_m``."""
        n = max(1, math.ceil(self.length_m / max_step_m - 1e-9))
        return np.linspace(0.0, self.length_m, n + 1)

    def polyline_s(self, tolerance_m: float) -> np.ndarray:
        """Arc lengths of a polyline within ``tolerance_m`` of the curve.

        Straight pieces need only their ends; a curved piece of curvature up to κ is sampled
        every ``sqrt(8 tol / κ)`` (its chords then stray at most ``tol`` from the arc). Piece
        boundaries are always included.
        """
        parts = [self.piece_start_m[:1]]
        for (_, _, _, k0, dk, ln), s0 in zip(self.pieces, self.piece_start_m[:-1]):
            kmax = max(abs(k0), abs(k0 + dk * ln))
            n = 1 if kmax == 0 else max(1, math.ceil(ln / math.sqrt(8 * tolerance_m / kmax)))
            parts.append(s0 + np.linspace(0.0, ln, n + 1)[1:])
        out = np.concatenate(parts)
        out[-1] = self.length_m
        return out

    def to_dict(self) -> dict:
        d = {"id": self.id, "from": self.start, "to": self.end, "shape": self.shape}
        if self.shape == "g2":
            d["kappa_from"] = self.kappa_start_1pm
            d["kappa_to"] = self.kappa_end_1pm
        return d


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True, eq=False)
class Roadmap:
    """Nodes, directed clothoid lanes and named locations; validated on construction.

    Parameters
    ----------
    nodes
        The poses.
    lanes
        Lanes between them (each must start and end exactly at its nodes' poses).
    locations
        Named places: name → ids of the nodes at that place (e.g. one per heading).
    min_turn_radius_m, max_sharpness_1pm2
        Per-lane limits on ``1/|κ|`` and ``|dκ/ds|`` (``None``: unchecked).
    racks_m
        Rectangles ``[x0, y0, x1, y1]`` of racks (drawing only), shape ``(R, 4)``.
    gates
        Names of the locations that are loading gates (drawing only).
    """

    nodes: tuple[Node, ...]
    lanes: tuple[Lane, ...]
    locations: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    min_turn_radius_m: float | None = None
    max_sharpness_1pm2: float | None = None
    racks_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    gates: tuple[str, ...] = ()
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "nodes", tuple(self.nodes))
        object.__setattr__(self, "lanes", tuple(self.lanes))
        object.__setattr__(
            self, "locations", {str(k): tuple(v) for k, v in dict(self.locations).items()}
        )
        object.__setattr__(self, "gates", tuple(self.gates))
        racks = np.array(self.racks_m, dtype=float).reshape(-1, 4)
        racks.setflags(write=False)
        object.__setattr__(self, "racks_m", racks)
        self._validate()

    def _validate(self) -> None:
        index: dict[str, int] = {}
        for i, n in enumerate(self.nodes):
            if not isinstance(n.id, str) or not n.id:
                raise ProblemError("node id must be a non-empty string", f"nodes[{i}].id")
            if n.id in index:
                raise ProblemError(f"duplicate node id {n.id!r}", f"nodes[{i}].id")
            index[n.id] = i
        lane_ids: dict[str, int] = {}
        r_min, sharp = self.min_turn_radius_m, self.max_sharpness_1pm2
        for name, value in (("min_turn_radius", r_min), ("max_sharpness", sharp)):
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ProblemError(f"must be finite and > 0, got {value}", f"limits.{name}")
        for k, lane in enumerate(self.lanes):
            where = f"lanes[{k}]"
            if lane.id in lane_ids:
                raise ProblemError(f"duplicate lane id {lane.id!r}", f"{where}.id")
            lane_ids[lane.id] = k
            for key, nid in (("from", lane.start), ("to", lane.end)):
                if nid not in index:
                    raise ProblemError(f"unknown node {nid!r}", f"{where}.{key}")
            for key, nid, xyz in (("from", lane.start, lane.pieces[0, :3]),
                                  ("to", lane.end, _lane_end_pose(lane))):
                n = self.nodes[index[nid]]
                if (math.hypot(xyz[0] - n.x_m, xyz[1] - n.y_m) > 1e-7
                        or abs(_wrap(xyz[2] - n.theta_rad)) > 1e-7):
                    raise ProblemError(
                        f"lane {lane.id!r} does not meet the pose of node {nid!r}", f"{where}.{key}"
                    )
            if r_min is not None and lane.max_abs_curvature_1pm > (1 + 1e-9) / r_min:
                raise ProblemError(
                    f"lane {lane.id!r} turns with radius {1 / lane.max_abs_curvature_1pm:.4g} m, "
                    f"below the minimum turning radius {r_min:.4g} m",
                    where,
                )
            if sharp is not None and lane.max_abs_sharpness_1pm2 > sharp * (1 + 1e-9):
                raise ProblemError(
                    f"lane {lane.id!r} has sharpness |dκ/ds| = "
                    f"{lane.max_abs_sharpness_1pm2:.4g} 1/m², above the limit {sharp:.4g} 1/m²",
                    where,
                )
        for name, nids in self.locations.items():
            if not nids:
                raise ProblemError("a location needs at least one node", f"locations.{name}")
            for j, nid in enumerate(nids):
                if nid not in index:
                    raise ProblemError(f"unknown node {nid!r}", f"locations.{name}[{j}]")
        for j, g in enumerate(self.gates):
            if g not in self.locations:
                raise ProblemError(f"unknown location {g!r}", f"gates[{j}]")
        self._cache["node_index"] = index
        self._cache["lane_index"] = lane_ids

    # ---- lookups --------------------------------------------------------------------------

    @property
    def node_index(self) -> dict[str, int]:
        return self._cache["node_index"]

    @property
    def lane_index(self) -> dict[str, int]:
        return self._cache["lane_index"]

    def node(self, node_id: str) -> Node:
        return self.nodes[self.node_index[node_id]]

    def resolve(self, place: str) -> tuple[str, ...]:
        """Node ids of a location name or of a node id (``KeyError`` if neither)."""
        if place in self.locations:
            return self.locations[place]
        if place in self.node_index:
            return (place,)
        raise KeyError(f"unknown location or node {place!r}")

    def position(self, place: str) -> np.ndarray:
        """``(x, y)`` of a location or node (a location's first node)."""
        n = self.node(self.resolve(place)[0])
        return np.array([n.x_m, n.y_m])

    @cached_property
    def lane_length_m(self) -> np.ndarray:
        out = np.array([ln.length_m for ln in self.lanes])
        out.setflags(write=False)
        return out

    @cached_property
    def lane_ends(self) -> np.ndarray:
        """Node indices ``(start, end)`` of every lane, shape ``(L, 2)``."""
        idx = self.node_index
        out = np.array([(idx[ln.start], idx[ln.end]) for ln in self.lanes], dtype=int)
        out.setflags(write=False)
        return out

    @cached_property
    def node_xy(self) -> np.ndarray:
        out = np.array([(n.x_m, n.y_m) for n in self.nodes], dtype=float).reshape(-1, 2)
        out.setflags(write=False)
        return out

    @property
    def total_length_m(self) -> float:
        return float(self.lane_length_m.sum())

    def lane_samples(self, max_step_m: float) -> LaneSamples:
        """All lanes sampled uniformly (spacing ≤ ``max_step_m``), cached per step."""
        key = ("samples", float(max_step_m))
        if key not in self._cache:
            self._cache[key] = LaneSamples.of(self, max_step_m)
        return self._cache[key]

    def lane_polyline(self, k: int, tolerance_m: float) -> tuple[np.ndarray, np.ndarray]:
        """``(s, xy)`` of lane ``k`` as a polyline within ``tolerance_m`` (cached)."""
        flat = self.polylines(tolerance_m)
        sl = slice(flat.ptr[k], flat.ptr[k + 1])
        return flat.s_m[sl], flat.xy_m[sl]

    def polylines(self, tolerance_m: float) -> FlatTable:
        """All lanes as polylines within ``tolerance_m``, concatenated (cached)."""
        key = ("polylines", float(tolerance_m))
        if key not in self._cache:
            s_parts, xy_parts = [], []
            for lane in self.lanes:
                s = lane.polyline_s(tolerance_m)
                x, y, _, _ = lane.evaluate(s)
                s_parts.append(s)
                xy_parts.append(np.stack([x, y], axis=1))
            self._cache[key] = FlatTable.of(s_parts, s_m=s_parts, xy_m=xy_parts)
        return self._cache[key]

    @property
    def pieces(self) -> FlatTable:
        """All clothoid pieces, concatenated: ``s0_m``/``s1_m`` (along the lane), ``k0``, ``dk``."""
        if "pieces" not in self._cache:
            p0 = [ln.piece_start_m[:-1] for ln in self.lanes]
            self._cache["pieces"] = FlatTable.of(
                p0, s0_m=p0, s1_m=[ln.piece_start_m[1:] for ln in self.lanes],
                k0=[ln.pieces[:, 3] for ln in self.lanes],
                dk=[ln.pieces[:, 4] for ln in self.lanes],
            )
        return self._cache["pieces"]

    def __repr__(self) -> str:
        return (f"Roadmap({len(self.nodes)} nodes, {len(self.lanes)} lanes, "
                f"{len(self.locations)} locations, {self.total_length_m:.0f} m of lanes)")

    # ---- JSON ------------------------------------------------------------------------------

    @classmethod
    def from_json(cls, source: str | os.PathLike | Mapping[str, Any]) -> Roadmap:
        """Load a ``traffic_opt.map/1`` document from a path, a JSON string or a dict."""
        return _roadmap_from_dict(_read_json(source))

    def to_json(self, path: str | os.PathLike | None = None, *, indent: int | None = None):
        """Return the JSON document as a dict; if ``path`` is given, also write it there."""
        doc: dict[str, Any] = {"format": MAP_FORMAT}
        limits = {}
        if self.min_turn_radius_m is not None:
            limits["min_turn_radius"] = self.min_turn_radius_m
        if self.max_sharpness_1pm2 is not None:
            limits["max_sharpness"] = self.max_sharpness_1pm2
        if limits:
            doc["limits"] = limits
        doc["nodes"] = [
            {"id": n.id, "x": n.x_m, "y": n.y_m, "theta": n.theta_rad} for n in self.nodes
        ]
        doc["lanes"] = [ln.to_dict() for ln in self.lanes]
        doc["locations"] = {k: list(v) for k, v in self.locations.items()}
        if len(self.racks_m):
            doc["racks"] = self.racks_m.tolist()
        if self.gates:
            doc["gates"] = list(self.gates)
        if path is not None:
            Path(path).write_text(json.dumps(doc, indent=indent))
        return doc


def _lane_end_pose(lane: Lane) -> np.ndarray:
    c = lane.clothoids[-1]
    return np.array([c.XEnd, c.YEnd, c.ThetaEnd])


def load_roadmap(path: str | os.PathLike) -> Roadmap:
    """Load a roadmap from a ``traffic_opt.map/1`` JSON file."""
    return Roadmap.from_json(Path(path))


class FlatTable:
    """Per-lane arrays concatenated over lanes: lane ``k`` owns rows ``ptr[k]:ptr[k+1]``."""

    def __init__(self, ptr: np.ndarray, **columns: np.ndarray):
        self.ptr = ptr
        for name, arr in columns.items():
            arr.setflags(write=False)
            setattr(self, name, arr)
        ptr.setflags(write=False)

    @classmethod
    def of(cls, lengths_from, **parts) -> FlatTable:
        counts = np.array([len(x) for x in lengths_from], dtype=int)
        ptr = np.concatenate(([0], np.cumsum(counts)))
        return cls(ptr, **{k: np.concatenate(v) for k, v in parts.items()})

    def rows(self, lanes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row indices of the given lanes in order, and the position in ``lanes`` of each."""
        counts = self.ptr[lanes + 1] - self.ptr[lanes]
        owner = np.repeat(np.arange(lanes.size), counts)
        starts = np.cumsum(counts) - counts
        return self.ptr[lanes][owner] + np.arange(owner.size) - starts[owner], owner


@dataclass(frozen=True, eq=False)
class LaneSamples:
    """Every lane sampled uniformly, concatenated: lane ``k`` owns ``ptr[k]:ptr[k+1]``."""

    max_step_m: float
    ptr: np.ndarray
    lane: np.ndarray
    s_m: np.ndarray
    xy_m: np.ndarray
    step_m: np.ndarray  # the actual spacing on each lane

    @classmethod
    def of(cls, roadmap: Roadmap, max_step_m: float) -> LaneSamples:
        s_parts, xy_parts, steps = [], [], []
        for lane in roadmap.lanes:
            s = lane.sample(max_step_m)
            x, y, _, _ = lane.evaluate(s)
            s_parts.append(s)
            xy_parts.append(np.stack([x, y], axis=1))
            steps.append(s[1] - s[0])
        counts = np.array([len(s) for s in s_parts])
        ptr = np.concatenate(([0], np.cumsum(counts)))
        out = cls(
            float(max_step_m),
            ptr,
            np.repeat(np.arange(len(roadmap.lanes)), counts),
            np.concatenate(s_parts),
            np.concatenate(xy_parts),
            np.array(steps),
        )
        for arr in (out.ptr, out.lane, out.s_m, out.xy_m, out.step_m):
            arr.setflags(write=False)
        return out


# --------------------------------------------------------------------------------------------
# JSON reading
# --------------------------------------------------------------------------------------------


def _roadmap_from_dict(doc: Mapping) -> Roadmap:
    check_format(doc, MAP_FORMAT)
    limits = field_of(doc, "limits", "", "dict", {})
    r_min = field_of(limits, "min_turn_radius", "limits", "number", None) if limits else None
    sharp = field_of(limits, "max_sharpness", "limits", "number", None) if limits else None
    nodes: list[Node] = []
    index: dict[str, int] = {}
    for i, nd in enumerate(field_of(doc, "nodes", "", "list")):
        where = f"nodes[{i}]"
        if not isinstance(nd, dict):
            raise ProblemError(f"expected an object, got {type(nd).__name__}", where)
        nid = field_of(nd, "id", where, "str")
        if not nid:
            raise ProblemError("must be a non-empty string", f"{where}.id")
        if nid in index:
            raise ProblemError(f"duplicate node id {nid!r} (also nodes[{index[nid]}])",
                               f"{where}.id")
        index[nid] = i
        pose = (field_of(nd, key, where, "number") for key in ("x", "y", "theta"))
        nodes.append(Node(nid, *pose))
    lanes: list[Lane] = []
    seen: dict[str, int] = {}
    for k, ld in enumerate(field_of(doc, "lanes", "", "list")):
        where = f"lanes[{k}]"
        if not isinstance(ld, dict):
            raise ProblemError(f"expected an object, got {type(ld).__name__}", where)
        lid = field_of(ld, "id", where, "str")
        if lid in seen:
            raise ProblemError(f"duplicate lane id {lid!r} (also lanes[{seen[lid]}])",
                               f"{where}.id")
        seen[lid] = k
        ends = []
        for key in ("from", "to"):
            nid = field_of(ld, key, where, "str")
            if nid not in index:
                raise ProblemError(f"unknown node {nid!r}", f"{where}.{key}")
            ends.append(nodes[index[nid]])
        shape = field_of(ld, "shape", where, "str", "g1")
        if shape not in SHAPES:
            raise ProblemError(f"unknown lane shape {shape!r}, expected one of {SHAPES}",
                               f"{where}.shape")
        k0 = field_of(ld, "kappa_from", where, "number", 0.0)
        k1 = field_of(ld, "kappa_to", where, "number", 0.0)
        if shape == "g1" and (k0 != 0.0 or k1 != 0.0):
            raise ProblemError("end curvatures need shape 'g2'", f"{where}.shape")
        if ends[0].id == ends[1].id:
            raise ProblemError(f"lane starts and ends at node {ends[0].id!r}", f"{where}.to")
        lanes.append(Lane.between(lid, ends[0], ends[1], shape, k0, k1, path=where))
    locations = {}
    for name, nids in field_of(doc, "locations", "", "dict", {}).items():
        where = f"locations.{name}"
        if not isinstance(nids, list) or not all(isinstance(n, str) for n in nids):
            raise ProblemError("expected a list of node ids", where)
        locations[name] = tuple(nids)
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
    return Roadmap(tuple(nodes), tuple(lanes), locations, r_min, sharp,
                   np.array(racks, dtype=float).reshape(-1, 4), tuple(gates))


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except OverflowError:  # an int of hundreds of digits (json.loads keeps it exact)
        return False


def roadmap_from_spec(
    nodes: Sequence[tuple[str, float, float, float]],
    lanes: Sequence[tuple],
    locations: Mapping[str, Sequence[str]] | None = None,
    **kwargs,
) -> Roadmap:
    """A roadmap from plain tuples: ``nodes=[(id, x, y, θ)]``, ``lanes=[(id, from, to[, shape[,
    κ_from, κ_to]])]`` (a shortcut for hand-built maps in code and tests)."""
    ns = [Node(str(i), float(x), float(y), float(t)) for i, x, y, t in nodes]
    by_id = {n.id: n for n in ns}
    built = []
    for k, spec in enumerate(lanes):
        lid, a, b, *rest = spec
        for key, nid in (("from", a), ("to", b)):
            if nid not in by_id:
                raise ProblemError(f"unknown node {nid!r}", f"lanes[{k}].{key}")
        built.append(Lane.between(lid, by_id[a], by_id[b], *rest, path=f"lanes[{k}]"))
    return Roadmap(tuple(ns), tuple(built), locations or {}, **kwargs)
