"""The parts of a problem: vehicles with their segments, conflict zones, plane geometry.

Small frozen dataclasses holding read-only numpy arrays; a :class:`Vehicle` validates itself
on construction (a :class:`~traffic_opt.errors.ProblemError` naming the field). The
:class:`~traffic_opt.problem.Problem` checks what needs all parts together (ids, conflict
ranges, geometry against the segments).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import ProblemError
from ..jsonio import finite_number

__all__ = ["Conflict", "Geometry", "PathGeometry", "Vehicle"]


def _frozen_array(values, path: str, *, name: str) -> np.ndarray:
    try:
        arr = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f"{name} must be numbers", path) from None
    arr.setflags(write=False)
    return arr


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
        The time the vehicle may start its path (before it, it stands at the path start):
        any finite time, negative ones included (the clock's origin is arbitrary; every
        stage depends on time differences only).
    v0_mps, a0_mps2
        Speed (>= 0) and acceleration at the release time (the smoother starts from them).
        ``v0`` may exceed every segment's ``v_max``: a vehicle re-planned while driving
        faster than its path now allows (the bounds limit the mean speed over each segment,
        and Step 2 brakes from ``v0``).
    a_max_mps2, j_max_mps3
        Optional drivability limits (peak |a| and |j| of the smoothed plan).
    stop_boundaries
        Rest nodes: the inner segment boundaries ``k`` (``1 <= k <= n - 1``, strictly
        increasing ints, shape ``(m,)``) where the vehicle's speed is 0 at ``τ_k``: a
        stop-and-turn at a kink of its path. Step 2 brakes to rest there and starts again
        from rest; with ``a_max`` the Step-1 kinematic rows treat every stretch between two
        rest nodes as a trip from rest to rest; the verifier checks ``v(τ_k) = 0``.
        (The JSON field ``stops`` holds one object per rest node, so that a stop can later
        carry more than its boundary.)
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
    stop_boundaries: np.ndarray = ()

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
            object.__setattr__(self, name, finite_number(getattr(self, name), f"{path}.{key}"))
        if self.v0_mps < 0:
            raise ProblemError(f"must be >= 0, got {self.v0_mps}", f"{path}.v0")
        if self.v0_mps == 0 and self.a0_mps2 < 0:
            # No trajectory with v >= 0 starts at rest while braking.
            raise ProblemError(
                f"a vehicle at rest cannot start braking (a0 = {self.a0_mps2} < 0)", f"{path}.a0"
            )
        for name, key in (("a_max_mps2", "a_max"), ("j_max_mps3", "j_max")):
            value = finite_number(getattr(self, name), f"{path}.{key}", allow_none=True)
            if value is not None and value <= 0:
                raise ProblemError(f"must be > 0, got {value}", f"{path}.{key}")
            object.__setattr__(self, name, value)
        self._validate_stops(path)

    def _validate_stops(self, path: str) -> None:
        raw = self.stop_boundaries
        values = raw.tolist() if isinstance(raw, np.ndarray) else list(raw)
        if isinstance(raw, np.ndarray) and raw.ndim > 1:
            raise ProblemError("must be one-dimensional", f"{path}.stops")
        for j, b in enumerate(values):
            if isinstance(b, (bool, np.bool_)) or not isinstance(b, (int, np.integer)):
                raise ProblemError(f"expected an integer, got {type(b).__name__}",
                                   f"{path}.stops[{j}].boundary")
        stops = np.array(values, dtype=int)
        n = self.length_m.size
        for j, b in enumerate(stops.tolist()):
            where = f"{path}.stops[{j}].boundary"
            if not 1 <= b <= n - 1:
                raise ProblemError(f"must be an inner segment boundary, 1 <= boundary <= {n - 1}"
                                   f" (the path starts at v0 and always ends at rest), got {b}",
                                   where)
            if j and b <= stops[j - 1]:
                raise ProblemError(f"must be greater than the previous stop's boundary "
                                   f"({stops[j - 1]})", where)
        stops = stops.copy()
        stops.setflags(write=False)
        object.__setattr__(self, "stop_boundaries", stops)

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

    def __repr__(self) -> str:
        # one line (the dataclass default printed the three arrays: kB per vehicle)
        limits = "".join(f", {k} {v:g}" for k, v in (("a_max", self.a_max_mps2),
                                                      ("j_max", self.j_max_mps3)) if v is not None)
        if self.stop_boundaries.size:
            limits += f", stops at {self.stop_boundaries.tolist()}"
        return (f"Vehicle({self.id!r}, {self.n_segments} segments, {self.path_length_m:g} m, "
                f"release {self.release_time_s:g} s, v0 {self.v0_mps:g} m/s{limits})")


@dataclass(frozen=True)
class Conflict:
    """A conflict zone: a place with k ≥ 2 occupancies (a vehicle and a range of its segments).

    ``vehicles[j]`` occupies the zone from the entry of its segment ``segments[j][0]`` to
    the exit of its segment ``segments[j][1]`` (inclusive ranges). Every two occupancies of
    *different* vehicles are mutually exclusive (with the problem's clearance time); a
    vehicle may occupy one zone more than once (a path that returns to the place), never
    excludes itself, and its occupancies of one zone must not overlap. A two-vehicle
    conflict is the case ``k = 2``.
    """

    vehicles: tuple[str, ...]
    segments: tuple[tuple[int, int], ...]

    def __post_init__(self):
        object.__setattr__(self, "vehicles", tuple(self.vehicles))
        object.__setattr__(self, "segments", tuple(tuple(int(v) for v in r) for r in self.segments))

    @property
    def n_occupancies(self) -> int:
        """The number k of occupancies of the zone."""
        return len(self.vehicles)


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

    def __repr__(self) -> str:
        return f"PathGeometry({np.size(self.s_m)} samples, {float(self.s_m[-1]):g} m)"


@dataclass(frozen=True)
class Geometry:
    """Optional plane geometry of a problem: each vehicle's path and the footprint radius."""

    footprint_radius_m: float
    paths: Mapping[str, PathGeometry]

    def __repr__(self) -> str:
        # (the dataclass default printed every sample of every path: 35 kB for 6 vehicles)
        return f"Geometry(footprint_radius_m={self.footprint_radius_m:g}, {len(self.paths)} paths)"
