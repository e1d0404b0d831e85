"""A vehicle's remaining route: legs joined by dwells, with one global arc length."""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import ProblemError
from ..geometry.routing import SegmentedPath
from ..kinematics import mean_reachable_speed

__all__ = ["ARRIVED_M", "Itinerary", "readonly"]

_EPS_M = 1e-9
#: A vehicle this close to its itinerary's end is there (:meth:`Itinerary.arrived`).
ARRIVED_M = 1e-6


def readonly(a) -> np.ndarray:
    """``a`` as an array that cannot be written to (the TMS's types share their arrays)."""
    a = np.asarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Itinerary:
    """A vehicle's route: legs joined by dwells, with one global arc length ``s``.

    Parameters
    ----------
    legs
        The legs, each a :class:`~traffic_opt.geometry.SegmentedPath` (whole lanes).
    dwell_s
        Minimum stop at the end of every leg but the last (``len(legs) - 1`` entries).
    dwell_length_m
        Length of the creep segment that models a dwell.
    a_plan_mps2
        Acceleration used for the static speed caps (to rest before a dwell, a rest node
        and the end, from rest after a dwell and a rest node); keep it below the vehicles'
        ``a_max`` (quintics overshoot).
    start_m
        Arc length of the itinerary's start position along its first leg (a vehicle
        re-tasked mid-lane starts part-way along the lane it is on).

    Notes
    -----
    Global arc length: leg 0 on ``[0, L0]``, dwell 0 on ``[L0, L0 + d]``, leg 1 on
    ``[L0 + d, L0 + d + L1]``, and so on. Segments are numbered the same way.
    """

    legs: tuple[SegmentedPath, ...]
    dwell_s: tuple[float, ...] = ()
    dwell_length_m: float = 0.05
    a_plan_mps2: float = 0.5
    start_m: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "legs", tuple(self.legs))
        object.__setattr__(self, "dwell_s", tuple(float(d) for d in self.dwell_s))
        if not self.legs:
            raise ProblemError("an itinerary needs at least one leg", "legs")
        if len(self.dwell_s) != len(self.legs) - 1:
            raise ProblemError(f"expected {len(self.legs) - 1} dwell times, got "
                               f"{len(self.dwell_s)}", "dwell_s")
        if any(not (math.isfinite(d) and d > 0) for d in self.dwell_s):
            raise ProblemError("dwell times must be finite and > 0", "dwell_s")
        if not 0 <= self.start_m < self.legs[0].path_length_m:
            raise ProblemError("must lie on the first leg", "start_m")

    # ---- layout ----------------------------------------------------------------------------

    @cached_property
    def leg_start_m(self) -> np.ndarray:
        """Global arc length where every leg starts, and the end, shape ``(L+1,)``."""
        lengths = np.array([leg.path_length_m for leg in self.legs])
        gaps = np.append(np.full(len(self.legs) - 1, self.dwell_length_m), 0.0)
        return readonly(np.concatenate(([0.0], np.cumsum(lengths + gaps))))

    @cached_property
    def dwell_start_m(self) -> np.ndarray:
        """Global arc length where every dwell starts, shape ``(L-1,)``."""
        return readonly(self.leg_start_m[1:-1] - self.dwell_length_m)

    @cached_property
    def leg_first_segment(self) -> np.ndarray:
        """Global index of every leg's first segment, and the total, shape ``(L+1,)``."""
        n = np.array([leg.n_segments for leg in self.legs])
        first = np.concatenate(([0], np.cumsum(n + 1)))  # each leg but the last: + a dwell
        first[-1] -= 1
        return readonly(first)

    @property
    def length_m(self) -> float:
        return float(self.leg_start_m[-1])

    def arrived(self, s_m: float) -> bool:
        """Whether a vehicle at ``s_m`` is at the end (within :data:`ARRIVED_M`): the TMS
        leaves it out of its ticks, and a simulation counts it as arrived."""
        return s_m >= self.length_m - ARRIVED_M

    @cached_property
    def key(self) -> bytes:
        """An identity of the itinerary's content: a 128-bit digest of its legs' lanes,
        segment bounds and speed bounds, its dwells and its start. Two itineraries built
        alike (a simulation that undoes an assignment after a failed tick and makes it
        again) share their key, so the TMS keeps its zone table and the crossing orders
        named by it. A digest, not the content itself: the TMS hashes one key per zone and
        tick, and a short ``bytes`` caches its hash."""
        h = hashlib.blake2b(digest_size=16)
        h.update(np.int64(len(self.legs)).tobytes())
        for leg in self.legs:
            parts = (np.asarray(leg.route.lanes, dtype=np.int64), leg.bounds_m,
                     leg.v_min_mps, leg.v_max_mps)
            for a in parts:  # each array after its length, so that no two layouts collide
                a = np.ascontiguousarray(a)
                h.update(np.int64(a.size).tobytes())
                h.update(a.tobytes())
        h.update(np.array([*self.dwell_s, self.dwell_length_m, self.a_plan_mps2,
                           self.start_m], dtype=float).tobytes())
        return h.digest()

    @cached_property
    def _layout(self):
        bounds, vmin, vmax, dwell = [], [], [], []
        for j, leg in enumerate(self.legs):
            off = self.leg_start_m[j]
            bounds.append(leg.bounds_m[:-1] + off)
            vmin.append(leg.v_min_mps)
            vmax.append(leg.v_max_mps)
            dwell.append(np.full(leg.n_segments, -1))
            if j < len(self.dwell_s):
                bounds.append([self.dwell_start_m[j]])
                v = self.dwell_length_m / self.dwell_s[j]
                vmax.append([v])
                vmin.append([v * 1e-2])  # a vehicle may wait at a dwell up to 100 times longer
                dwell.append([j])
        bounds.append([self.length_m])
        b = np.concatenate(bounds)
        vmin, vmax, dwell = np.concatenate(vmin), np.concatenate(vmax), np.concatenate(dwell)
        vmax = np.where(dwell >= 0, vmax, np.minimum(vmax, self._static_caps(b, dwell)))
        vmin = np.minimum(vmin, vmax)
        return readonly(b), readonly(vmin), readonly(vmax), readonly(dwell)

    @cached_property
    def stop_boundaries(self) -> np.ndarray:
        """Global index of every rest node (the legs' kinks, :attr:`SegmentedPath.stop_boundaries
        <traffic_opt.geometry.SegmentedPath.stop_boundaries>`) among the segment
        boundaries, increasing."""
        parts = [leg.stop_boundaries + self.leg_first_segment[j]
                 for j, leg in enumerate(self.legs)]
        return readonly(np.concatenate(parts).astype(int))

    def _static_caps(self, b: np.ndarray, dwell: np.ndarray) -> np.ndarray:
        # The exact mean speed over [d0, d1] of a vehicle accelerating at a from rest at
        # d = 0 is (√(2 a d0) + √(2 a d1)) / 2: Step-1 speeds above it cannot be driven.
        a = self.a_plan_mps2
        rest = b[self.stop_boundaries]  # the kinks: to rest before, from rest after
        # to rest before these, from rest after those
        stops = np.sort(np.concatenate((self.dwell_start_m, rest, [self.length_m])))
        goes = np.sort(np.concatenate((self.leg_start_m[1:-1], rest)))
        s0, s1 = b[:-1], b[1:]
        k = np.searchsorted(stops, s1 - _EPS_M, side="left")
        ahead = stops[np.minimum(k, stops.size - 1)]
        cap = mean_reachable_speed(0.0, a, ahead - s0, ahead - s1)  # read backwards: to rest
        if goes.size:
            j = np.searchsorted(goes, s0 + _EPS_M, side="right") - 1
            back = np.where(j >= 0, goes[np.maximum(j, 0)], -np.inf)
            fwd = mean_reachable_speed(0.0, a, s0 - back, s1 - back)
            cap = np.minimum(cap, np.where(j >= 0, fwd, np.inf))
        return np.where(dwell >= 0, np.inf, cap)

    @property
    def bounds_m(self) -> np.ndarray:
        """Global segment boundaries, shape ``(n+1,)``."""
        return self._layout[0]

    @property
    def v_min_mps(self) -> np.ndarray:
        return self._layout[1]

    @property
    def v_max_mps(self) -> np.ndarray:
        """Speed bounds with the static acceleration caps."""
        return self._layout[2]

    @property
    def segment_dwell(self) -> np.ndarray:
        """Dwell index of every segment (``-1`` for a driving segment)."""
        return self._layout[3]

    @property
    def n_segments(self) -> int:
        return int(self.segment_dwell.size)

    @cached_property
    def polyline(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, x, y)`` of the whole itinerary (a dwell stands still over its creep)."""
        s, x, y = [], [], []
        for j, leg in enumerate(self.legs):
            s.append(leg.s_m + self.leg_start_m[j])
            x.append(leg.x_m)
            y.append(leg.y_m)
        return readonly(np.concatenate(s)), readonly(np.concatenate(x)), readonly(np.concatenate(y))

    def point(self, s) -> np.ndarray:
        """Position(s) at global arc length(s) ``s``, shape ``(..., 2)``."""
        ps, px, py = self.polyline
        s = np.asarray(s, dtype=float)
        return np.stack([np.interp(s, ps, px), np.interp(s, ps, py)], axis=-1)

    def segment_at(self, s: float) -> int:
        """Index of the segment containing arc length ``s`` (its start inclusive)."""
        k = int(np.searchsorted(self.bounds_m, s, side="right") - 1)
        return min(max(k, 0), self.n_segments - 1)

    def locate(self, s: float) -> tuple[int, int, float]:
        """``(leg, lane position in the leg's route, arc length along that lane)`` at ``s``.

        A position in a dwell belongs to the end of the leg before it.
        """
        j = int(np.clip(np.searchsorted(self.leg_start_m, s, side="right") - 1, 0,
                        len(self.legs) - 1))
        leg = self.legs[j]
        u = min(s - self.leg_start_m[j], leg.path_length_m)
        starts = leg.route.lane_start_m
        m = int(np.clip(np.searchsorted(starts, u, side="right") - 1, 0, len(leg.route.lanes) - 1))
        return j, m, float(u - starts[m])

    def __repr__(self) -> str:
        return (f"Itinerary({len(self.legs)} legs, {self.length_m:.1f} m, "
                f"{self.n_segments} segments, dwells {list(self.dwell_s)} s)")
