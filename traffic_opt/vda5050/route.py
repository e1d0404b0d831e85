"""A vehicle's path as VDA 5050 nodes and edges: one node per segment boundary, one edge per
segment, and the projection of a reported position back onto the path.

Node ``k`` stands at the path's arc length ``bounds_m[k]`` (``k = 0..n``), edge ``k`` joins
nodes ``k`` and ``k + 1``; their ``sequenceId`` are ``2k`` and ``2k + 1``. A node's θ is the
direction of travel there (of the path's polyline piece that leaves it; at the last node, of
the piece that reaches it), rounded to 1 µrad and clamped to the schema's range
``[-3.14159265359, 3.14159265359]`` (``round(math.pi, 6)`` is above it).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import ProblemError

__all__ = ["THETA_MAX", "Route", "floor_speed"]

THETA_MAX = 3.14159265359  # the schema's bound on nodePosition.theta
_MOVE_M = 1e-9


def floor_speed(v_mps, v_max_mps, step_mps: float = 1e-3) -> np.ndarray:
    """``min(v, v_max)`` rounded *down* to a multiple of ``step_mps`` (never above either).

    A speed below one step keeps more digits (steps of ``step_mps / 1000``), and one below
    that is kept as it is: ``maxSpeed`` 0 would stop the vehicle.
    """
    x = np.minimum(np.asarray(v_mps, dtype=float), np.asarray(v_max_mps, dtype=float))
    out = x.copy()
    for step in (step_mps, step_mps * 1e-3):
        m = np.round(np.floor(x / step + 1e-9) * step, 12)  # 0.3 / 1e-3 is 299.99…
        m = np.where(m > x, np.round(m - step, 12), m)  # a product that rounded up
        out = np.where((out == x) & (m > 0), m, out)
    return out


@dataclass(frozen=True, eq=False)
class Route:
    """One vehicle's path as VDA 5050 nodes and edges.

    Parameters
    ----------
    serial
        The vehicle's ``serialNumber`` (its id in the problem).
    bounds_m
        Arc length of every node, shape ``(n + 1,)``, increasing.
    v_max_mps
        Speed bound of every edge, shape ``(n,)``.
    s_m, x_m, y_m
        The path's polyline, sampled in arc length (it covers ``bounds_m``).
    """

    serial: str
    bounds_m: np.ndarray
    v_max_mps: np.ndarray
    s_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray

    def __post_init__(self):
        for name in ("bounds_m", "v_max_mps", "s_m", "x_m", "y_m"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if self.bounds_m.size < 2 or np.any(np.diff(self.bounds_m) <= 0):
            raise ProblemError("node positions must increase along the path", "bounds_m")
        if self.v_max_mps.shape != (self.bounds_m.size - 1,):
            raise ProblemError("one speed bound per edge expected", "v_max_mps")
        if not (self.s_m.size >= 2 and self.s_m.shape == self.x_m.shape == self.y_m.shape):
            raise ProblemError("the polyline needs at least two samples of s, x, y", "s_m")
        if np.any(np.diff(self.s_m) < 0):
            raise ProblemError("polyline arc lengths must not decrease", "s_m")

    @classmethod
    def of_problem(cls, problem, vehicle_id: str) -> Route:
        """The route of ``vehicle_id`` in a problem with its plane ``geometry`` block."""
        v = problem.vehicles[problem.vehicle_index(vehicle_id)]
        geo = problem.geometry
        if geo is None or vehicle_id not in geo.paths:
            raise ProblemError(
                f"vehicle {vehicle_id!r} has no path in the problem's geometry: "
                "VDA 5050 node positions need it",
                "geometry",
            )
        p = geo.paths[vehicle_id]
        return cls(vehicle_id, v.segment_start_m, v.v_max_mps, p.s_m, p.x_m, p.y_m)

    @classmethod
    def of_itinerary(cls, serial: str, itinerary) -> Route:
        """The route of a TMS :class:`~traffic_opt.tms.Itinerary` (a dwell is one short edge)."""
        s, x, y = itinerary.polyline
        return cls(serial, itinerary.bounds_m, itinerary.v_max_mps, s, x, y)

    # ---- nodes -----------------------------------------------------------------------------

    @property
    def n_edges(self) -> int:
        return int(self.v_max_mps.size)

    @property
    def length_m(self) -> np.ndarray:
        """Edge lengths, shape ``(n,)``."""
        return np.diff(self.bounds_m)

    def point(self, s) -> np.ndarray:
        """Position(s) at arc length(s) ``s``, shape ``(..., 2)``."""
        s = np.asarray(s, dtype=float)
        return np.stack(
            [np.interp(s, self.s_m, self.x_m), np.interp(s, self.s_m, self.y_m)], axis=-1
        )

    @cached_property
    def _moving(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Start arc length and direction of every polyline piece that moves in the plane
        (a dwell's piece stands still)."""
        dx, dy = np.diff(self.x_m), np.diff(self.y_m)
        keep = np.hypot(dx, dy) > _MOVE_M
        if not keep.any():
            raise ProblemError("the path does not move in the plane", "x_m")
        return self.s_m[:-1][keep], dx[keep], dy[keep]

    @cached_property
    def node_xy_m(self) -> np.ndarray:
        """Node positions, shape ``(n + 1, 2)``."""
        return self.point(self.bounds_m)

    @cached_property
    def node_theta_rad(self) -> np.ndarray:
        """Direction of travel at every node, rounded and clamped to the schema's range."""
        s0, dx, dy = self._moving
        j = np.clip(np.searchsorted(s0, self.bounds_m + _MOVE_M, side="right") - 1, 0, s0.size - 1)
        theta = np.round(np.arctan2(dy[j], dx[j]), 6)
        return np.clip(theta, -THETA_MAX, THETA_MAX)

    def heading(self, s) -> np.ndarray:
        """Direction of travel at arc length(s) ``s`` (radians)."""
        s0, dx, dy = self._moving
        j = np.clip(
            np.searchsorted(s0, np.asarray(s, dtype=float) + _MOVE_M, side="right") - 1,
            0,
            s0.size - 1,
        )
        return np.arctan2(dy[j], dx[j])

    def edge_polyline(self, k: int) -> np.ndarray:
        """The polyline of edge ``k`` from node to node, shape ``(m, 2)``, no repeated points."""
        a, b = self.bounds_m[k], self.bounds_m[k + 1]
        inside = (self.s_m > a) & (self.s_m < b)
        s = np.concatenate(([a], self.s_m[inside], [b]))
        xy = self.point(s)
        keep = np.concatenate(([True], np.hypot(*np.diff(xy, axis=0).T) > _MOVE_M))
        keep[-1] = True
        return xy[keep]

    # ---- the way back: position → arc length -----------------------------------------------

    def project(
        self, x: float, y: float, *, near_m: float | None = None, window_m: float = 5.0
    ) -> tuple[float, float]:
        """Arc length of the path point nearest to ``(x, y)``, and its distance.

        ``near_m``: only the stretch ``[near_m - window_m, near_m + window_m]`` is searched
        (a path that passes one place twice is then not confused). The nearest point of
        every polyline piece is found exactly (a clamped orthogonal projection).
        """
        s, px, py = self.s_m, self.x_m, self.y_m
        if near_m is not None:
            lo = np.searchsorted(s, near_m - window_m, side="right") - 1
            hi = np.searchsorted(s, near_m + window_m, side="left") + 1
            lo, hi = max(int(lo), 0), min(int(hi), s.size - 1)
            s, px, py = s[lo : hi + 1], px[lo : hi + 1], py[lo : hi + 1]
            if s.size < 2:
                s, px, py = self.s_m, self.x_m, self.y_m
        dx, dy = np.diff(px), np.diff(py)
        den = dx * dx + dy * dy
        u = np.where(
            den > 0, ((x - px[:-1]) * dx + (y - py[:-1]) * dy) / np.where(den > 0, den, 1.0), 0.0
        )
        u = np.clip(u, 0.0, 1.0)
        d = np.hypot(px[:-1] + u * dx - x, py[:-1] + u * dy - y)
        k = int(np.argmin(d))
        return float(s[k] + u[k] * (s[k + 1] - s[k])), float(d[k])

    def node_at(self, s_m: float) -> int:
        """Index of the last node at or before arc length ``s_m``."""
        return int(
            np.clip(np.searchsorted(self.bounds_m, s_m + 1e-9, side="right") - 1, 0, self.n_edges)
        )

    def __repr__(self) -> str:
        return f"Route({self.serial!r}, {self.n_edges} edges, {self.bounds_m[-1]:.1f} m)"
