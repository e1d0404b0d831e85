"""The roadmap: nodes with poses, directed lanes between them, named locations, blocks.

A lane joins the poses of its two end nodes with a clothoid curve built by pyclothoids (the
Clothoids library the paper cites): ``"g1"`` is the single G1 Hermite clothoid through the two
poses (a straight line or a circular arc when they allow it), ``"g2"`` the three-piece G2
clothoid list that also matches a curvature at each end (``kappa_from``, ``kappa_to``; 0 makes
a turn curvature-continuous with straight lanes). Every lane is checked against the map's
curvature limit (minimum turning radius) and sharpness limit (``|dκ/ds|``); a violation is a
:class:`~traffic_opt.errors.ProblemError` naming the lane. Joints between G1 lanes may jump in
curvature: the limits are per lane, as in the paper.

Lanes drawn elsewhere (:class:`~traffic_opt.geometry.curves.CurveLane`: polylines, Bézier
curves, NURBS, from :meth:`Roadmap.from_lif` or :meth:`Roadmap.from_opentcs`) keep their
drawn shape. They must start and end at their nodes' positions (within
:data:`CURVE_JOIN_TOLERANCE_M`), but not at their headings: where two lanes meet at a heading
jump the joint is a kink, and the segmentation makes the vehicle stop there. Any lane may
carry its own speed limit ``v_max_mps``. A *block* names a set of lanes of which only one
vehicle at a time may use any (openTCS blocks): every two of its lanes conflict.

A location names one place that may carry several nodes (the same point, one per heading);
routes may start and end at any of them. Node ids are valid route ends too. The JSON format
``traffic_opt.map/1`` is described in :mod:`.map_format`.

Modules: :mod:`.lanes` (:class:`Node`, :class:`Lane`), :mod:`.tables` (:class:`FlatTable`,
:class:`LaneSamples`) and :mod:`.map_format` (the JSON document); their public names are
re-exported here.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from ..errors import ProblemError
from ..jsonio import read_document
from .curves import KINK_TOLERANCE_RAD, CurveLane, heading_jump
from .lanes import SHAPES, Lane, Node, wrap_angle
from .map_format import MAP_FORMAT, roadmap_parts_from_dict, roadmap_to_dict
from .tables import FlatTable, LaneSamples

T = TypeVar("T")

CURVE_JOIN_TOLERANCE_M = 1e-6

__all__ = [
    "CURVE_JOIN_TOLERANCE_M",
    "MAP_FORMAT",
    "SHAPES",
    "CurveLane",
    "FlatTable",
    "Lane",
    "LaneSamples",
    "Node",
    "Roadmap",
    "load_roadmap",
    "roadmap_from_spec",
]


@dataclass(frozen=True, eq=False)
class Roadmap:
    """Nodes, directed lanes, named locations and blocks; validated on construction.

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
    blocks
        Named sets of lane ids that one vehicle at a time may use (their lanes conflict).
    import_report
        What an importer kept, dropped and warned about (``None`` for a map built here).
    """

    nodes: tuple[Node, ...]
    lanes: tuple[Lane | CurveLane, ...]
    locations: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    min_turn_radius_m: float | None = None
    max_sharpness_1pm2: float | None = None
    racks_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    gates: tuple[str, ...] = ()
    blocks: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    import_report: Any = field(default=None, repr=False, compare=False)
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "nodes", tuple(self.nodes))
        object.__setattr__(self, "lanes", tuple(self.lanes))
        object.__setattr__(
            self, "locations", {str(k): tuple(v) for k, v in dict(self.locations).items()}
        )
        object.__setattr__(self, "gates", tuple(self.gates))
        object.__setattr__(
            self, "blocks", {str(k): tuple(v) for k, v in dict(self.blocks).items()}
        )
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
            drawn = isinstance(lane, CurveLane)
            for key, nid, xyz in (("from", lane.start, lane.start_pose()),
                                  ("to", lane.end, lane.end_pose())):
                n = self.nodes[index[nid]]
                miss = math.hypot(xyz[0] - n.x_m, xyz[1] - n.y_m)
                if drawn and miss > CURVE_JOIN_TOLERANCE_M:
                    raise ProblemError(
                        f"lane {lane.id!r} misses the position of node {nid!r} by {miss:.3g} m",
                        f"{where}.{key}",
                    )
                if not drawn and (miss > 1e-7 or abs(wrap_angle(xyz[2] - n.theta_rad)) > 1e-7):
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
        for name, lids in self.blocks.items():
            for j, lid in enumerate(lids):
                if lid not in lane_ids:
                    raise ProblemError(f"unknown lane {lid!r}", f"blocks.{name}[{j}]")
        self._cache["node_index"] = index
        self._cache["lane_index"] = lane_ids

    # ---- lookups --------------------------------------------------------------------------

    @property
    def node_index(self) -> dict[str, int]:
        return self._cache["node_index"]

    @property
    def lane_index(self) -> dict[str, int]:
        return self._cache["lane_index"]

    def cached(self, key: Hashable, build: Callable[[], T]) -> T:
        """A value derived from this roadmap: ``build()`` on first use, then kept.

        The roadmap is immutable, so tables derived from it (the routing graph, proximity
        tables) are cached on it, under a ``key`` that names the value and its parameters.
        """
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]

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
        out = np.array([(idx[ln.start], idx[ln.end]) for ln in self.lanes],
                       dtype=int).reshape(-1, 2)  # (0, 2) without lanes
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
        """All curvature pieces, concatenated: ``s0_m``/``s1_m`` (along the lane), ``k0``,
        ``dk`` (``|k0 + dk u|`` bounds ``|κ|`` on the piece: exact for clothoids) and
        ``v_max_mps`` (the lane's speed limit, ``inf`` if none)."""
        if "pieces" not in self._cache:
            parts = [ln.curvature_pieces() for ln in self.lanes]
            p0 = [p[0] for p in parts]
            self._cache["pieces"] = FlatTable.of(
                p0, s0_m=p0, s1_m=[p[1] for p in parts], k0=[p[2] for p in parts],
                dk=[p[3] for p in parts],
                v_max_mps=[np.full(p[0].size, math.inf if ln.v_max_mps is None
                                   else ln.v_max_mps) for p, ln in zip(parts, self.lanes)],
            )
        return self._cache["pieces"]

    @cached_property
    def lane_start_heading_rad(self) -> np.ndarray:
        """Heading at the start of every lane, shape ``(L,)``."""
        return np.array([ln.start_pose()[2] for ln in self.lanes]).reshape(-1)

    @cached_property
    def lane_end_heading_rad(self) -> np.ndarray:
        """Heading at the end of every lane, shape ``(L,)``."""
        return np.array([ln.end_pose()[2] for ln in self.lanes]).reshape(-1)

    def kinks(self, tolerance_rad: float) -> int:
        """The number of kinks: lane pairs meeting at a node (one arriving, one leaving, not
        the reverse of each other) with a heading jump above ``tolerance_rad``, plus the
        kinks inside lanes (polyline vertices)."""
        ends = self.lane_ends
        into, out = np.nonzero(ends[:, 1][:, None] == ends[:, 0][None, :])
        keep = ends[into, 0] != ends[out, 1]
        jump = heading_jump(self.lane_end_heading_rad[into[keep]],
                            self.lane_start_heading_rad[out[keep]])
        return int(np.sum(jump > tolerance_rad)) + sum(ln.kinks_s.size for ln in self.lanes)

    def __repr__(self) -> str:
        return (f"Roadmap({len(self.nodes)} nodes, {len(self.lanes)} lanes, "
                f"{len(self.locations)} locations, {self.total_length_m:.0f} m of lanes)")

    # ---- imported layouts --------------------------------------------------------------------

    @classmethod
    def from_opentcs(cls, path: str | os.PathLike, *, length_tolerance: float = 0.1,
                     kink_tolerance_rad: float = KINK_TOLERANCE_RAD,
                     warn: bool = True) -> Roadmap:
        """Import an openTCS plant model (see :mod:`.opentcs` for what is read and dropped).

        The roadmap's :attr:`import_report` lists what was dropped, the kinks and the
        warnings (declared lengths off by more than ``length_tolerance``, relative); with
        ``warn`` each warning is also issued as a :class:`~.imports.LayoutWarning`.
        """
        from .opentcs import opentcs_parts

        parts = opentcs_parts(path, length_tolerance=length_tolerance,
                              kink_tolerance_rad=kink_tolerance_rad)
        return cls._imported(parts, path, kink_tolerance_rad, warn)

    @classmethod
    def from_lif(cls, source: str | os.PathLike | Mapping[str, Any], *,
                 vehicle_type: str | None = None, layout: str | None = None,
                 join_tolerance_m: float = 1e-3,
                 kink_tolerance_rad: float = KINK_TOLERANCE_RAD, warn: bool = True) -> Roadmap:
        """Import one layout of a VDA LIF document for one vehicle type (see :mod:`.lif`).

        ``layout`` is the ``layoutId`` to import; by default the document's only layout (a
        document with several is refused with a message listing their ids).

        Schema errors are warnings (in :attr:`import_report`, and issued as
        :class:`~.imports.LayoutWarning` with ``warn``); what cannot be imported (e.g. a
        trajectory missing its nodes by more than ``join_tolerance_m``) is a
        :class:`~traffic_opt.errors.ProblemError` naming the element's JSON path.
        """
        from .lif import lif_parts

        parts = lif_parts(source, vehicle_type=vehicle_type, layout=layout,
                          join_tolerance_m=join_tolerance_m,
                          kink_tolerance_rad=kink_tolerance_rad)
        where = source if not isinstance(source, Mapping) else None
        return cls._imported(parts, where, kink_tolerance_rad, warn)

    def to_lif(self, path: str | os.PathLike | None = None, *,
               vehicle_type: str = "traffic_opt_vehicle", tolerance_m: float = 1e-4,
               indent: int | None = 2) -> dict:
        """This roadmap as a LIF 1.0 document (one layout, one vehicle type; it validates
        against the LIF schema). Drawn lanes keep their NURBS exactly; clothoids become
        cubic B-splines within ``tolerance_m`` of them. Also written to ``path`` if given.
        """
        from .lif import lif_document

        doc = lif_document(self, vehicle_type=vehicle_type, tolerance_m=tolerance_m)
        if path is not None:
            Path(path).write_text(json.dumps(doc, indent=indent))
        return doc

    @classmethod
    def _imported(cls, parts: dict, path, kink_tolerance_rad: float, warn: bool) -> Roadmap:
        report = parts.pop("import_report")
        try:
            rm = cls(**parts)
        except ProblemError as exc:
            raise (exc.in_file(str(path)) if path is not None else exc) from None
        report = replace(report, kinks=rm.kinks(kink_tolerance_rad))
        object.__setattr__(rm, "import_report", report)
        if warn:
            report.emit()
        return rm

    # ---- JSON ------------------------------------------------------------------------------

    @classmethod
    def from_json(cls, source: str | os.PathLike | Mapping[str, Any]) -> Roadmap:
        """Load a ``traffic_opt.map/1`` document from a path, a JSON string or a dict (errors
        name the JSON path, and for a path start with the file name)."""
        return read_document(source, lambda doc: Roadmap(*roadmap_parts_from_dict(doc)))

    def to_json(self, path: str | os.PathLike | None = None, *, indent: int | None = None):
        """Return the JSON document as a dict; if ``path`` is given, also write it there."""
        doc = roadmap_to_dict(self)
        if path is not None:
            Path(path).write_text(json.dumps(doc, indent=indent))
        return doc


def load_roadmap(path: str | os.PathLike) -> Roadmap:
    """Load a roadmap from a ``traffic_opt.map/1`` JSON file."""
    return Roadmap.from_json(Path(path))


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
