"""Drawn lane shapes beside the clothoids: polylines, Bézier curves and (rational) NURBS.

Layouts drawn in a fleet manager (VDA LIF, openTCS) carry their own curves; they are kept
as drawn, never refitted (LIF §7.3: changing the integrator's layout shifts liability).
All three shapes are one :class:`CurveLane`: a NURBS of degree ``p`` with control points
``P_i``, weights ``w_i`` and a knot vector, evaluated exactly in homogeneous coordinates
with :class:`scipy.interpolate.BSpline` (``A(u) = Σ N_i(u) w_i P_i``, ``w(u) = Σ N_i(u)
w_i``, ``C = A / w``). A polyline is the degree-1 NURBS through its vertices, a Bézier curve
of ``n`` control points the NURBS of degree ``n − 1`` on the knots ``0ⁿ 1ⁿ``.

Guarantees.

- Position, tangent (heading) and curvature are exact closed forms of the derivatives of
  ``A`` and ``w`` (``C' = (A' − w' C) / w``, ``C'' = (A'' − 2 w' C' − w'' C) / w``,
  ``κ = (x' y'' − y' x'') / |C'|³``).
- The arc length is integrated by adaptive composite Gauss–Legendre quadrature span by
  span (sub-intervals halved until the integral changes twice in a row by less than the
  span's share of :data:`ARC_TOLERANCE_M` per lane; a span that does not converge in 4096
  pieces, e.g. at a cusp, is finished by ``scipy.integrate.quad``; the tests check it against
  ``scipy.integrate.quad``);
  the arc-length parametrisation ``u(s)`` inverts that table of ``s(u)`` with safeguarded
  Newton steps, vectorised.
- Curvature bounds per piece (for the speed cap ``sqrt(a_lat / κ)``) are the maximum of
  ``|κ|`` sampled on a grid of at most :data:`CURVATURE_STEP_M` (a sampled bound, not a
  proven one: drawn curves have no closed-form curvature extrema).
- Interior knots where the tangent jumps (the vertices of a polyline, a repeated knot of a
  NURBS) are reported in ``kinks_s`` (the arc lengths of the heading jumps above
  :data:`KINK_TOLERANCE_RAD`); the segmentation stops the vehicle there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.integrate import quad
from scipy.interpolate import BSpline

from ..errors import ProblemError

CURVE_SHAPES = ("polyline", "bezier", "nurbs")
ARC_TOLERANCE_M = 1e-9
CURVATURE_STEP_M = 0.05
KINK_TOLERANCE_RAD = math.radians(5.0)

__all__ = [
    "ARC_TOLERANCE_M",
    "CURVATURE_STEP_M",
    "CURVE_SHAPES",
    "KINK_TOLERANCE_RAD",
    "CurveLane",
    "heading_jump",
]

# Gauss–Legendre nodes on [0, 1]: 10 points integrate a smooth span's speed to ~1e-15.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)
_GL_X, _GL_W = (_GL_X + 1) / 2, _GL_W / 2
_MAX_PIECES = 4096  # per span; beyond, scipy.integrate.quad finishes the span


def heading_jump(a_rad, b_rad):
    """``|a − b|`` wrapped into ``[0, π]`` (rad), vectorised."""
    return np.abs((np.asarray(b_rad) - np.asarray(a_rad) + np.pi) % (2 * np.pi) - np.pi)


@dataclass(frozen=True, eq=False)
class CurveLane:
    """A directed lane drawn as a polyline, a Bézier curve or a NURBS.

    Build lanes with :meth:`polyline`, :meth:`bezier` or :meth:`nurbs`.

    Parameters
    ----------
    id, start, end
        The lane's id and its end node ids.
    shape
        ``"polyline"``, ``"bezier"`` or ``"nurbs"`` (how it is written back).
    points_m
        Control points (a polyline's vertices), shape ``(n, 2)``.
    weights
        Positive weights, shape ``(n,)`` (all 1 but for a rational NURBS).
    knots
        The knot vector, ``n + degree + 1`` non-decreasing numbers.
    degree
        The degree ``p >= 1``.
    v_max_mps
        The lane's speed limit (``None``: none).
    """

    id: str
    start: str
    end: str
    shape: str
    points_m: np.ndarray
    weights: np.ndarray
    knots: np.ndarray
    degree: int
    v_max_mps: float | None = None
    _spline: BSpline = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        where = f"lane {self.id!r}"
        if self.shape not in CURVE_SHAPES:
            raise ProblemError(
                f"unknown curve shape {self.shape!r}, expected one of {CURVE_SHAPES}", where
            )
        pts = np.array(self.points_m, dtype=float)
        w = np.array(self.weights, dtype=float).reshape(-1)
        t = np.array(self.knots, dtype=float).reshape(-1)
        p = self.degree
        if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
            raise ProblemError("control points must be finite (x, y) pairs", f"{where}.points")
        n = len(pts)
        if not isinstance(p, (int, np.integer)) or p < 1:
            raise ProblemError(f"degree must be an integer >= 1, got {p!r}", f"{where}.degree")
        if n < p + 1:
            raise ProblemError(
                f"a degree-{p} curve needs at least {p + 1} control points, got {n}",
                f"{where}.points",
            )
        if w.size != n or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ProblemError(f"expected {n} finite weights > 0", f"{where}.weights")
        if t.size != n + p + 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
            raise ProblemError(
                f"expected {n + p + 1} finite non-decreasing knots, got {t.size}", f"{where}.knots"
            )
        if not t[n] > t[p]:
            raise ProblemError("the knot vector spans no interval", f"{where}.knots")
        if self.v_max_mps is not None and not (
            math.isfinite(self.v_max_mps) and self.v_max_mps > 0
        ):
            raise ProblemError(f"must be finite and > 0, got {self.v_max_mps}", f"{where}.v_max")
        for arr in (pts, w, t):
            arr.setflags(write=False)
        object.__setattr__(self, "points_m", pts)
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "knots", t)
        object.__setattr__(self, "degree", int(p))
        homog = np.column_stack([pts * w[:, None], w])
        object.__setattr__(self, "_spline", BSpline(t, homog, int(p), extrapolate=False))
        if self.length_m <= 0:
            raise ProblemError("the curve has zero length", where)

    # ---- constructors ----------------------------------------------------------------------

    @classmethod
    def polyline(
        cls, lane_id: str, start: str, end: str, points_m, *, v_max_mps: float | None = None
    ) -> CurveLane:
        """Straight legs through ``points_m`` (its first and last points are the ends)."""
        pts = np.asarray(points_m, dtype=float)
        n = len(pts)
        knots = np.concatenate(([0.0], np.arange(n, dtype=float), [n - 1.0]))
        return cls(lane_id, start, end, "polyline", pts, np.ones(n), knots, 1, v_max_mps)

    @classmethod
    def bezier(
        cls, lane_id: str, start: str, end: str, points_m, *, v_max_mps: float | None = None
    ) -> CurveLane:
        """The Bézier curve of the control points ``points_m`` (4 points: a cubic)."""
        pts = np.asarray(points_m, dtype=float)
        n = len(pts)
        knots = np.concatenate((np.zeros(n), np.ones(n)))
        return cls(lane_id, start, end, "bezier", pts, np.ones(n), knots, n - 1, v_max_mps)

    @classmethod
    def nurbs(
        cls,
        lane_id: str,
        start: str,
        end: str,
        points_m,
        weights,
        knots,
        degree: int,
        *,
        v_max_mps: float | None = None,
    ) -> CurveLane:
        """A NURBS (rational when the weights differ)."""
        return cls(lane_id, start, end, "nurbs", points_m, weights, knots, degree, v_max_mps)

    # ---- the parameter domain --------------------------------------------------------------

    @cached_property
    def breaks_u(self) -> np.ndarray:
        """The distinct knots inside the domain ``[t_p, t_n]``, both ends included."""
        t, p, n = self.knots, self.degree, len(self.points_m)
        out = np.unique(t[p : n + 1])
        out.setflags(write=False)
        return out

    def _derivs(self, u: np.ndarray):
        """``C, C', C''`` at parameters ``u`` (each shape ``(m, 2)``)."""
        sp = self._spline
        u = np.clip(u, self.breaks_u[0], self.breaks_u[-1])
        h0, h1 = sp(u), sp(u, 1)
        h2 = sp(u, 2) if self.degree >= 2 else np.zeros_like(h0)
        w, w1, w2 = h0[:, 2:], h1[:, 2:], h2[:, 2:]
        c = h0[:, :2] / w
        c1 = (h1[:, :2] - w1 * c) / w
        c2 = (h2[:, :2] - 2 * w1 * c1 - w2 * c) / w
        return c, c1, c2

    def _speed(self, u: np.ndarray) -> np.ndarray:
        return np.hypot(*self._derivs(np.asarray(u, dtype=float).reshape(-1))[1].T)

    @cached_property
    def _table(self) -> tuple[np.ndarray, np.ndarray]:
        """``(u_k, s_k)``: the arc length at sub-interval ends of every span.

        Adaptive composite Gauss–Legendre quadrature, vectorised over spans: a span's
        sub-intervals are halved until its integral changes by at most its share of
        :data:`ARC_TOLERANCE_M`.
        """
        a, b = self.breaks_u[:-1], self.breaks_u[1:]
        n_spans = a.size
        tol = ARC_TOLERANCE_M / n_spans
        done: list = [None] * n_spans
        active = np.arange(n_spans)
        prev = self._gauss(a, b, 1).sum(axis=1)
        prev_step = np.full(n_spans, np.inf)
        m = 2
        while active.size:
            parts = self._gauss(a[active], b[active], m)
            total = parts.sum(axis=1)
            step = np.abs(total - prev)
            # two successive agreements: a cusp (zero speed) can make one by chance
            ok = ((step <= tol) & (prev_step <= 10 * tol)) | (m >= _MAX_PIECES)
            for j in np.flatnonzero(ok):
                k = active[j]
                part = parts[j]
                if m >= _MAX_PIECES:  # not converged: scipy's adaptive quad sets the total
                    exact = quad(
                        lambda x: float(self._speed(np.array([x]))[0]),
                        a[k],
                        b[k],
                        epsabs=tol,
                        epsrel=0.0,
                        limit=500,
                    )[0]
                    part = part * (exact / part.sum()) if part.sum() > 0 else part
                done[k] = (np.linspace(a[k], b[k], m + 1)[1:], part)
            active, prev, prev_step = active[~ok], total[~ok], step[~ok]
            m *= 2
        u = np.concatenate([a[:1], *[d[0] for d in done]])
        s = np.concatenate([[0.0], np.cumsum(np.concatenate([d[1] for d in done]))])
        u.setflags(write=False)
        s.setflags(write=False)
        return u, s

    def _gauss(self, a: np.ndarray, b: np.ndarray, m: int) -> np.ndarray:
        """10-point Gauss–Legendre integrals of the speed on ``m`` equal sub-intervals of
        each ``[a_k, b_k]``, shape ``(K, m)``."""
        h = (b - a) / m
        lo = a[:, None] + h[:, None] * np.arange(m)
        nodes = lo[:, :, None] + h[:, None, None] * _GL_X
        speed = self._speed(nodes.ravel()).reshape(nodes.shape)
        return speed @ _GL_W * h[:, None]

    @property
    def length_m(self) -> float:
        return float(self._table[1][-1])

    def u_of_s(self, s) -> np.ndarray:
        """The curve parameter at arc length(s) ``s`` (clipped to the lane), vectorised."""
        tu, ts = self._table
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length_m)
        k = np.clip(np.searchsorted(ts, s, side="right") - 1, 0, len(tu) - 2)
        lo, hi, s_lo = tu[k], tu[k + 1], ts[k]
        frac = np.divide(s - s_lo, ts[k + 1] - s_lo, out=np.zeros_like(s), where=ts[k + 1] > s_lo)
        u = lo + frac * (hi - lo)
        for _ in range(8):  # Newton on S(u) − s, kept inside the sub-interval
            nodes = lo[:, None] + (u - lo)[:, None] * _GL_X
            arc = s_lo + self._speed(nodes.ravel()).reshape(nodes.shape) @ _GL_W * (u - lo)
            speed = self._speed(u)
            step = np.divide(arc - s, speed, out=np.zeros_like(s), where=speed > 0)
            u = np.clip(u - step, lo, hi)
            if np.all(np.abs(arc - s) <= ARC_TOLERANCE_M):
                break
        return u

    # ---- evaluation ------------------------------------------------------------------------

    def evaluate(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, heading and curvature at arc length(s) ``s`` (clipped to the lane)."""
        c, c1, c2 = self._derivs(self.u_of_s(s))
        sp = np.hypot(c1[:, 0], c1[:, 1])
        # Where the parametrisation stalls (|C'| = 0, e.g. a Bézier whose first control
        # points coincide) the tangent is along C''.
        d = np.where(sp[:, None] > 1e-12, c1, c2)
        theta = np.arctan2(d[:, 1], d[:, 0])
        cross = c1[:, 0] * c2[:, 1] - c1[:, 1] * c2[:, 0]
        kappa = np.divide(cross, sp**3, out=np.zeros_like(sp), where=sp > 1e-12)
        return c[:, 0].copy(), c[:, 1].copy(), theta, kappa

    @cached_property
    def _end_poses(self) -> np.ndarray:
        """``(x, y, θ)`` at both ends, shape ``(2, 3)``, from the parameter domain's ends."""
        c, c1, c2 = self._derivs(self.breaks_u[[0, -1]])
        d = np.where(np.hypot(c1[:, 0], c1[:, 1])[:, None] > 1e-12, c1, c2)
        out = np.column_stack([c, np.arctan2(d[:, 1], d[:, 0])])
        out.setflags(write=False)
        return out

    def start_pose(self) -> np.ndarray:
        """``(x, y, θ)`` at the lane start."""
        return self._end_poses[0].copy()

    def end_pose(self) -> np.ndarray:
        """``(x, y, θ)`` at the lane end."""
        return self._end_poses[1].copy()

    @cached_property
    def break_s(self) -> np.ndarray:
        """Arc lengths of the span boundaries (both lane ends included)."""
        tu, ts = self._table
        out = ts[np.searchsorted(tu, self.breaks_u)]
        out[0], out[-1] = 0.0, self.length_m
        out.setflags(write=False)
        return out

    @cached_property
    def kinks_s(self) -> np.ndarray:
        """Arc lengths of interior span boundaries where the heading jumps (above
        :data:`KINK_TOLERANCE_RAD`)."""
        b = self.breaks_u[1:-1]
        if b.size == 0:
            return np.zeros(0)
        eps = 1e-9 * (self.breaks_u[-1] - self.breaks_u[0])
        left, right = self._derivs(b - eps)[1], self._derivs(b + eps)[1]
        jump = heading_jump(
            np.arctan2(left[:, 1], left[:, 0]), np.arctan2(right[:, 1], right[:, 0])
        )
        out = self.break_s[1:-1][jump > KINK_TOLERANCE_RAD]
        out.setflags(write=False)
        return out

    @cached_property
    def _curvature_grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s0, s1, max|κ|)`` of pieces of at most :data:`CURVATURE_STEP_M` per span."""
        s0s, s1s, ks = [], [], []
        for a, b in zip(self.break_s[:-1], self.break_s[1:]):
            m = max(1, math.ceil((b - a) / CURVATURE_STEP_M))
            edges = np.linspace(a, b, m + 1)
            if self.shape == "polyline":
                k = np.zeros(m)
            else:
                inner = edges[:-1, None] + np.diff(edges)[:, None] * np.linspace(0, 1, 5)
                # stay inside the span so that a kink's neighbour is not sampled
                inner = np.clip(inner, a + 1e-12 * (b - a), b - 1e-12 * (b - a))
                k = np.abs(self.evaluate(inner.ravel())[3]).reshape(inner.shape).max(axis=1)
            s0s.append(edges[:-1])
            s1s.append(edges[1:])
            ks.append(k)
        return np.concatenate(s0s), np.concatenate(s1s), np.concatenate(ks)

    def curvature_pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(s0, s1, κ0, dκ/ds)`` per piece, with ``|κ0 + dκ/ds · u|`` bounding ``|κ|``
        on the piece: here constant pieces of the sampled maximum."""
        s0, s1, k = self._curvature_grid
        return s0, s1, k, np.zeros_like(k)

    @cached_property
    def max_abs_curvature_1pm(self) -> float:
        return float(self._curvature_grid[2].max())

    @cached_property
    def max_abs_sharpness_1pm2(self) -> float:
        """``max |dκ/ds|``, by differences of ``κ`` on the curvature grid (within spans)."""
        if self.shape == "polyline":
            return 0.0
        a, b = self.break_s[:-1], self.break_s[1:]
        n = np.maximum(2, np.ceil((b - a) / CURVATURE_STEP_M).astype(int)) + 1
        span = np.repeat(np.arange(a.size), n)
        frac = np.concatenate([np.linspace(0, 1, k) for k in n])
        eps = 1e-9 * (b - a)[span]
        s = np.clip(a[span] + frac * (b - a)[span], a[span] + eps, b[span] - eps)
        k = self.evaluate(s)[3]
        same = span[1:] == span[:-1]
        return float(np.max(np.abs(np.diff(k)[same] / np.diff(s)[same]), initial=0.0))

    @property
    def is_straight(self) -> bool:
        return self.shape == "polyline" and self.kinks_s.size == 0

    def sample(self, max_step_m: float) -> np.ndarray:
        """Uniform arc lengths ``0 … length`` with a spacing of at most ``max_step_m``."""
        n = max(1, math.ceil(self.length_m / max_step_m - 1e-9))
        return np.linspace(0.0, self.length_m, n + 1)

    def polyline_s(self, tolerance_m: float) -> np.ndarray:
        """Arc lengths of a polyline within ``tolerance_m`` of the curve: the span boundaries,
        and on a piece of curvature up to κ a point every ``sqrt(8 tol / κ)``."""
        s0, s1, k = self._curvature_grid
        span_end = np.isin(s1, self.break_s)
        parts, last = [np.zeros(1)], 0.0
        for a, b, kk, at_break in zip(s0, s1, k, span_end):
            if kk == 0 and not at_break:  # straight: its end point is not needed
                continue
            if kk > 0 and a > last:  # after skipped straight pieces, the curve starts at a
                parts.append(np.array([a]))
            n = 1 if kk == 0 else max(1, math.ceil((b - a) / math.sqrt(8 * tolerance_m / kk)))
            parts.append(np.linspace(a, b, n + 1)[1:])
            last = b
        out = np.concatenate(parts)
        out[-1] = self.length_m
        return out

    def to_dict(self) -> dict:
        d = {
            "id": self.id,
            "from": self.start,
            "to": self.end,
            "shape": self.shape,
            "points": self.points_m.tolist(),
        }
        if self.shape == "nurbs":
            d["weights"] = self.weights.tolist()
            d["knots"] = self.knots.tolist()
            d["degree"] = self.degree
        if self.v_max_mps is not None:
            d["v_max"] = self.v_max_mps
        return d
