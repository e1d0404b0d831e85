"""The scheduling problem: vehicles on segmented paths, conflict zones, optional geometry.

A :class:`Problem` is immutable data. Its vehicles and conflicts are small frozen dataclasses
holding numpy arrays; the flat arrays that the formulations use (all segments of all vehicles
concatenated, ``offsets`` marking where each vehicle starts) are derived once and cached.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ProblemError
from ..jsonio import finite_number, read_document
from .document import problem_parts_from_dict, problem_to_dict
from .parts import Conflict, Geometry, Vehicle

__all__ = ["Problem", "load_problem"]


@dataclass(frozen=True, eq=False)
class Problem:
    """An immutable scheduling problem.

    Parameters
    ----------
    vehicles
        The vehicles, each with its segments.
    conflicts
        Conflict zones, each with k ≥ 2 occupancies; the formulations and the order see
        their pairwise expansion (:attr:`conflict_vehicles`, :attr:`n_conflicts`).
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
        ct = finite_number(self.clearance_time_s, "clearance_time")
        if ct < 0:
            raise ProblemError(f"must be >= 0, got {ct}", "clearance_time")
        object.__setattr__(self, "clearance_time_s", ct)
        self._validate_conflicts()
        if self.geometry is not None:
            self._validate_geometry()

    def _validate_conflicts(self) -> None:
        """Vectorised checks of all zones; the first bad one gets the precise message.

        Fast path: once every conflict is known to have as many ranges as vehicles (at least
        two) and every range two entries, ``np.fromiter`` over flattened C-level iterators
        (no per-conflict Python code, which dominated on tens of thousands of zones) builds
        the occupancy arrays. Anything else (a wrong shape, an unknown id, a non-number)
        takes the conflict-by-conflict loop, which hands the first bad conflict to
        :meth:`_validate_conflict`. Then the pairwise expansion is derived (see
        :attr:`conflict_vehicles`).
        """
        from itertools import chain
        from operator import attrgetter

        C = len(self.conflicts)
        index = self._index
        occ_veh = occ_seg = sizes = None
        try:
            vehicles = list(map(attrgetter("vehicles"), self.conflicts))
            segments = list(map(attrgetter("segments"), self.conflicts))
            sizes = np.fromiter(map(len, vehicles), dtype=int, count=C)
            n_ranges = np.fromiter(map(len, segments), dtype=int, count=C)
            ranges = list(chain.from_iterable(segments))
            if np.all(sizes == n_ranges) and np.all(sizes >= 2) and set(map(len, ranges)) <= {2}:
                n_occ = int(sizes.sum())
                occ_veh = np.fromiter(map(index.__getitem__, chain.from_iterable(vehicles)),
                                      dtype=int, count=n_occ)
                occ_seg = np.fromiter(chain.from_iterable(ranges), dtype=int,
                                      count=2 * n_occ).reshape(n_occ, 2)
        except (KeyError, TypeError, ValueError, OverflowError):  # (an index beyond int64)
            occ_veh = occ_seg = None
        if occ_veh is None:
            # Shapes and ids first, over all conflicts, then the ranges (a shape error later
            # in the list is reported before an earlier range error).
            for c, conflict in enumerate(self.conflicts):
                self._check_structure(c, conflict)
            for c, conflict in enumerate(self.conflicts):
                self._validate_conflict(c, conflict)
            raise AssertionError("unreachable: a bad conflict was not reported")  # pragma: no cover
        zone_offsets = np.concatenate(([0], np.cumsum(sizes))).astype(int)
        occ_zone = np.repeat(np.arange(C), sizes)
        n = np.array([v.n_segments for v in self.vehicles])
        bad_occ = (occ_seg[:, 0] > occ_seg[:, 1]) | (occ_seg[:, 0] < 0) | (
            occ_seg[:, 1] >= n[occ_veh])
        bad = np.zeros(C, dtype=bool)
        bad[occ_zone[bad_occ]] = True
        # One vehicle only: it would exclude itself.
        vmin = np.full(C, np.iinfo(int).max)
        vmax = np.full(C, -1)
        np.minimum.at(vmin, occ_zone, occ_veh)
        np.maximum.at(vmax, occ_zone, occ_veh)
        bad |= vmin == vmax
        # Overlapping occupancies of one vehicle in one zone (sorted by zone, vehicle, first).
        o = np.lexsort((occ_seg[:, 0], occ_veh, occ_zone))
        same = (occ_zone[o][1:] == occ_zone[o][:-1]) & (occ_veh[o][1:] == occ_veh[o][:-1])
        over = same & (occ_seg[o][1:, 0] <= occ_seg[o][:-1, 1])
        bad[occ_zone[o][1:][over]] = True
        if bad.any():
            c = int(np.flatnonzero(bad)[0])
            self._validate_conflict(c, self.conflicts[c])
        for arr in (zone_offsets, occ_zone, occ_veh, occ_seg):
            arr.setflags(write=False)
        # Seed the cached arrays (cached_property reads the instance dict first).
        d = self.__dict__
        d["zone_offsets"], d["occupancy_zone"] = zone_offsets, occ_zone
        d["occupancy_vehicle"], d["occupancy_segments"] = occ_veh, occ_seg
        self._expand_pairs()

    def _expand_pairs(self) -> None:
        """The pairwise expansion: every two occupancies of a zone of different vehicles, in
        zone order and, within a zone, in occupancy order ``(i, j)``, ``i < j``. A two-vehicle
        zone expands to itself (pair ``c`` is zone ``c`` when every zone has two vehicles)."""
        off = self.zone_offsets
        occ_zone = self.occupancy_zone
        O = occ_zone.size
        later = off[1:][occ_zone] - np.arange(O) - 1  # occupancies after each in its zone
        i = np.repeat(np.arange(O), later)
        j = i + 1 + (np.arange(i.size) - np.repeat(np.cumsum(later) - later, later))
        veh = self.occupancy_vehicle
        keep = veh[i] != veh[j]
        i, j = i[keep], j[keep]
        pair_occ = np.stack([i, j], axis=1).reshape(-1, 2)
        pair_veh = veh[pair_occ]
        pair_seg = self.occupancy_segments[pair_occ].reshape(-1, 2, 2)
        pair_zone = occ_zone[i]
        for arr in (pair_occ, pair_veh, pair_seg, pair_zone):
            arr.setflags(write=False)
        d = self.__dict__
        d["pair_occupancies"], d["pair_zone"] = pair_occ, pair_zone
        d["conflict_vehicles"], d["conflict_segments"] = pair_veh, pair_seg

    def _check_structure(self, c: int, conflict: Conflict) -> None:
        """The shape of a conflict and its vehicle ids (:class:`ProblemError` naming them)."""
        path = f"conflicts[{c}]"
        vehicles, segments = conflict.vehicles, conflict.segments
        if len(vehicles) < 2:
            raise ProblemError("a conflict names at least two occupancies (vehicles)",
                               f"{path}.vehicles")
        if len(segments) != len(vehicles) or any(len(r) != 2 for r in segments):
            raise ProblemError(
                f"segments must be {len(vehicles)} [first, last] ranges, one per entry of "
                "vehicles", f"{path}.segments"
            )
        for j, vid in enumerate(vehicles):
            if vid not in self._index:
                raise ProblemError(f"unknown vehicle id {vid!r}", f"{path}.vehicles[{j}]")
        for j, r in enumerate(segments):
            for m, v in enumerate(r):
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                    raise ProblemError(f"expected an integer, got {type(v).__name__}",
                                       f"{path}.segments[{j}][{m}]")

    def _validate_conflict(self, c: int, conflict: Conflict) -> None:
        self._check_structure(c, conflict)
        path = f"conflicts[{c}]"
        vehicles, segments = conflict.vehicles, conflict.segments
        if len(set(vehicles)) == 1:
            raise ProblemError(
                f"vehicle {vehicles[0]!r} is in conflict with itself (a zone needs two "
                "different vehicles)", f"{path}.vehicles"
            )
        for j, (vid, (first, last)) in enumerate(zip(vehicles, segments)):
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
        for j, (vid, (first, last)) in enumerate(zip(vehicles, segments)):
            for m in range(j):
                f2, l2 = segments[m]
                if vehicles[m] == vid and first <= l2 and f2 <= last:
                    raise ProblemError(
                        f"vehicle {vid!r} occupies the zone twice with overlapping ranges "
                        f"[{f2}, {l2}] (segments[{m}]) and [{first}, {last}]: merge them",
                        f"{path}.segments[{j}]",
                    )

    def _validate_geometry(self) -> None:
        g = self.geometry
        r = finite_number(g.footprint_radius_m, "geometry.footprint_radius")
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

    # ---- zones and their pairwise expansion (seeded by the validation) --------------------

    @property
    def n_zones(self) -> int:
        """The number of conflict zones, ``len(conflicts)``."""
        return len(self.conflicts)

    @property
    def n_occupancies(self) -> int:
        """The number of (vehicle, zone) occupancies over all zones."""
        return int(self.zone_offsets[-1])

    @property
    def n_conflicts(self) -> int:
        """The number of *pairwise* conflicts: the pairs of occupancies of different vehicles
        in one zone (the rows of :attr:`conflict_vehicles`, the length of a crossing order).
        Equal to :attr:`n_zones` when every zone has two vehicles."""
        return int(self.pair_zone.size)

    @cached_property
    def zone_offsets(self) -> np.ndarray:
        """Start of each zone's occupancies in the occupancy arrays, shape ``(Z+1,)``."""
        raise AssertionError("seeded by the validation")  # pragma: no cover

    @cached_property
    def occupancy_zone(self) -> np.ndarray:
        """Zone of every occupancy, shape ``(O,)``."""
        raise AssertionError("seeded by the validation")  # pragma: no cover

    @cached_property
    def occupancy_vehicle(self) -> np.ndarray:
        """Vehicle index of every occupancy, shape ``(O,)``."""
        raise AssertionError("seeded by the validation")  # pragma: no cover

    @cached_property
    def occupancy_segments(self) -> np.ndarray:
        """Inclusive segment range ``(first, last)`` of every occupancy, shape ``(O, 2)``."""
        raise AssertionError("seeded by the validation")  # pragma: no cover

    @cached_property
    def pair_occupancies(self) -> np.ndarray:
        """The two occupancies (indices into the occupancy arrays) of every pairwise
        conflict, shape ``(C, 2)``."""
        raise AssertionError("seeded by the validation")  # pragma: no cover

    @cached_property
    def pair_zone(self) -> np.ndarray:
        """The zone (index into :attr:`conflicts`) of every pairwise conflict, shape ``(C,)``."""
        raise AssertionError("seeded by the validation")  # pragma: no cover

    @cached_property
    def conflict_vehicles(self) -> np.ndarray:
        """Vehicle indices of every pairwise conflict, shape ``(C, 2)`` (see
        :attr:`n_conflicts`; for two-vehicle zones, row ``c`` is zone ``c``)."""
        raise AssertionError("seeded by the validation")  # pragma: no cover

    @cached_property
    def conflict_segments(self) -> np.ndarray:
        """Inclusive segment ranges of every pairwise conflict, shape ``(C, 2, 2)``:
        ``[c, j] = (first, last)``."""
        raise AssertionError("seeded by the validation")  # pragma: no cover

    def occupancy_time_indices(self) -> np.ndarray:
        """Indices into flat time arrays of every occupancy, shape ``(O, 2)``: (entry, exit)."""
        tof = self.time_offsets[self.occupancy_vehicle]
        seg = self.occupancy_segments
        return np.stack([tof + seg[:, 0], tof + seg[:, 1] + 1], axis=-1)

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
    def stop_slots(self) -> np.ndarray:
        """Indices into flat time arrays of every rest node (:attr:`Vehicle.stop_boundaries
        <traffic_opt.problem.Vehicle.stop_boundaries>`), vehicle after vehicle: the entry
        times τ_k at which a vehicle is at rest."""
        out = np.concatenate([self.time_offsets[i] + v.stop_boundaries
                              for i, v in enumerate(self.vehicles)]).astype(int)
        out.setflags(write=False)
        return out

    @cached_property
    def stop_segments(self) -> np.ndarray:
        """Flat index of the segment that starts at every rest node (same order as
        :attr:`stop_slots`): the boundary between it and the segment before (flat index − 1)."""
        out = np.concatenate([self.offsets[i] + v.stop_boundaries
                              for i, v in enumerate(self.vehicles)]).astype(int)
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

        Entry of vehicle j in conflict c is τ[first], exit is τ[last + 1]. Computed once
        per problem (read-only): the order phase asks for it several times, 1 s a call on
        the 6.7 million pairs of 300 jam AGVs.
        """
        known = self.__dict__.get("_conflict_time_indices")
        if known is None:
            occ = self.occupancy_time_indices()
            known = occ[self.pair_occupancies]  # (C, 2, 2), gathered per occupancy
            known.setflags(write=False)
            self.__dict__["_conflict_time_indices"] = known
        return known

    # ---- JSON ------------------------------------------------------------------------------

    @classmethod
    def from_json(cls, source: str | os.PathLike | Mapping[str, Any]) -> Problem:
        """Load a ``traffic_opt.problem/1`` document from a path, a JSON string or a dict.

        Raises
        ------
        ProblemError
            For a bad document, naming the JSON path of the offending field (and, for a
            path, starting with the file name).
        """
        return read_document(source, lambda doc: Problem(*problem_parts_from_dict(doc)))

    def to_json(self, path: str | os.PathLike | None = None, *, indent: int | None = None):
        """Return the JSON document as a dict; if ``path`` is given, also write it there."""
        doc = problem_to_dict(self)
        if path is not None:
            Path(path).write_text(json.dumps(doc, indent=indent))
        return doc

    def replace_vehicles(self, vehicles: Sequence[Vehicle]) -> Problem:
        """A copy with other vehicle data (same ids), keeping conflicts and geometry."""
        return Problem(tuple(vehicles), self.conflicts, self.clearance_time_s, self.geometry)

    def __repr__(self) -> str:
        pairs = "" if self.n_conflicts == self.n_zones else f" ({self.n_conflicts} pairs)"
        return (
            f"Problem({self.n_vehicles} vehicles, {self.n_segments} segments, "
            f"{self.n_zones} conflicts{pairs}, clearance_time_s={self.clearance_time_s})"
        )


def load_problem(path: str | os.PathLike) -> Problem:
    """Load a problem from a ``traffic_opt.problem/1`` JSON file."""
    return Problem.from_json(Path(path))
