"""Roadmap nodes (poses) and directed clothoid lanes between them.

A lane joins the poses of its two end nodes with a clothoid curve built by pyclothoids (the
Clothoids library the paper cites): ``"g1"`` is the single G1 Hermite clothoid through the two
poses (a straight line or a circular arc when they allow it), ``"g2"`` the three-piece G2
clothoid list that also matches a curvature at each end (``kappa_from``, ``kappa_to``; 0 makes
a turn curvature-continuous with straight lanes). The map's limits are checked by
:class:`~traffic_opt.geometry.roadmap.Roadmap`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from pyclothoids import Clothoid, SolveG2

from ..errors import ProblemError

SHAPES = ("g1", "g2")

__all__ = ["SHAPES", "Lane", "Node", "wrap_angle"]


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
    v_max_mps: float | None = None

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
        v_max_mps: float | None = None,
    ) -> Lane:
        """The clothoid lane from pose ``a`` to pose ``b`` (``v_max_mps``: its speed limit).

        Raises
        ------
        ProblemError
            For an unknown shape or when the clothoid cannot be fitted (naming ``path``).
        """
        where = path or f"lane {lane_id!r}"
        if v_max_mps is not None and not (math.isfinite(v_max_mps) and v_max_mps > 0):
            raise ProblemError(f"must be finite and > 0, got {v_max_mps}", f"{where}.v_max")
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
            turn = abs(wrap_angle(end.ThetaEnd - b.theta_rad))
        except RuntimeError as exc:  # the Clothoids library throws, e.g. on a tiny distance
            lines = str(exc).strip().splitlines()
            raise fail(f"the Clothoids library failed: {lines[-1] if lines else 'no detail'}") \
                from None
        pieces.setflags(write=False)
        lane = cls(lane_id, a.id, b.id, shape, float(kappa_start_1pm), float(kappa_end_1pm),
                   pieces, curves, None if v_max_mps is None else float(v_max_mps))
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

    def start_pose(self) -> np.ndarray:
        """``(x, y, θ)`` at the lane start."""
        return np.array(self.pieces[0, :3])

    @property
    def kinks_s(self) -> np.ndarray:
        """Arc lengths of heading jumps inside the lane: none (clothoids are G1)."""
        return np.zeros(0)

    def curvature_pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(s0, s1, κ0, dκ/ds)`` per clothoid piece (κ is exactly linear on each)."""
        return (self.piece_start_m[:-1], self.piece_start_m[1:], self.pieces[:, 3],
                self.pieces[:, 4])

    def end_pose(self) -> np.ndarray:
        """``(x, y, θ)`` at the lane end, as the Clothoids library computes it."""
        c = self.clothoids[-1]
        return np.array([c.XEnd, c.YEnd, c.ThetaEnd])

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
        if self.v_max_mps is not None:
            d["v_max"] = self.v_max_mps
        return d


def wrap_angle(angle: float) -> float:
    """``angle`` wrapped into ``[-π, π)`` (rad)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi
