"""The ``spline`` smoother (beyond the paper): boundary states chosen jointly by a QP.

The paper fixes every boundary state in advance (next segment's speed, zero acceleration)
and smooths each segment alone. Here the velocities and accelerations at all interior knots
of a vehicle are unknowns, and one convex QP minimises the vehicle's total ``∫ j² dt`` with
the **same knot times** — every segment entry time ``τ_k`` of the schedule is kept exactly,
and ``s(τ_k)`` is the arc length at the segment start.

Formulation
-----------
* Knots are the paper smoother's knots: the ``τ_k`` plus, inside segments that the paper
  rebuilt by the three-phase construction, its phase boundaries. At a knot that starts a
  segment ``s`` is fixed and ``(v, a)`` are free; at a three-phase knot ``(s, v, a)`` are all
  free. The first knot is ``(0, v0, a0)``, the last is at rest at the path end.
* On each piece the quintic is the FixFix of its end states (:func:`.fixfix.coefficient_map`),
  linear in the unknowns, and its ``∫ j²`` is an exact quadratic
  (:func:`.fixfix.jerk_hessian`): the objective is a sparse convex quadratic.
* ``v(t) ≥ 0`` is imposed through the Bernstein coefficients of ``v`` on ``m`` equal
  sub-intervals of each piece (linear in the unknowns) instead of a sampling grid. Every
  value of ``v`` is a convex combination of them, so the condition is *sufficient*: the QP
  solution has ``v ≥ 0`` everywhere (to the solver's feasibility tolerance, ~1e-10 m/s), not
  only at grid points. It is slightly conservative, so ``m`` is raised per piece (4…32) until
  the paper's own piece passes. The result is checked exactly from roots afterwards.
* Most of these rows are slack at the optimum, so they are generated lazily: solve with the
  rows of the pieces violated so far (first round: no rows, one sparse linear solve), add the
  pieces whose Bernstein coefficients the solution violates, repeat (≤ 12 rounds, usually
  2–3). Each round is a relaxation of the full QP and the last one is feasible for it, hence
  optimal for it.
* With ``a_max`` / ``j_max`` on the vehicle, ``|a| ≤ a_max`` and ``|j| ≤ j_max`` are imposed
  the same way (Bernstein coefficients of ``a`` and ``j``). If they cannot be met, the QP is
  solved in two stages: first the smallest excess ``e_a, e_j ≥ 0`` over the limits
  (``|a| ≤ a_max + e_a``), then the minimum jerk within that excess. The exact excess is
  reported in :attr:`SplineSmoother.last_info`.
* Solver: Clarabel (interior point, accurate enough for the 1e-9 checks); OSQP is
  available (``solver="osqp"``) but its ADMM accuracy often fails the exact ``v ≥ 0``
  check, in which case the paper result is used for that vehicle.

Why it never does worse than ``paper``
--------------------------------------
The paper's own trajectory is a feasible point of this QP: its pieces are exactly the
FixFix quintics of their end states (the three-phase hold is the quintic of two rest
states), its knots are the QP's knots, and its pieces pass the Bernstein test (``m`` is chosen
so; a piece that only touches ``v = 0`` may need a tolerance of 1e-12 m/s, allowed). So the QP
optimum is at most the paper's cost. Solvers stop at a tolerance,
so the result is compared with the paper's exact cost anyway, and the paper's trajectory is
returned for a vehicle whenever it is better (or the QP failed, or the solution does not pass
the exact ``v ≥ 0`` check). With limits the comparison prefers the trajectory within the
limits, then the smaller excess, then the lower cost — there the spline can cost more than
a paper plan that violates the limits.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

from . import fixfix
from .base import Smoother
from .paper import Pieces, paper_pieces
from .three_phase import V_TOL_MPS
from .trajectory import Trajectory, piece_jerk_cost, piece_range

__all__ = ["SplineInfo", "SplineSmoother"]

_LIMIT_RTOL = 1e-6  # a peak within limit·(1 + 1e-6) counts as within the limit


@dataclass(frozen=True)
class SplineInfo:
    """What the spline smoother did for one vehicle.

    Attributes
    ----------
    vehicle
        Vehicle id.
    source
        ``"spline"`` or ``"paper"`` (the trajectory actually returned).
    status
        ``"optimal"``; ``"limits_relaxed"`` (the limits could not be met with the Bernstein
        bounds, the excess over them was minimised; being conservative, the exact excess
        can still come out 0); ``"paper_better"``; ``"qp_failed"``; ``"negative_speed"`` (the
        QP solution failed the exact ``v ≥ 0`` check).
    jerk_cost, paper_jerk_cost
        Exact ``∫ j²`` of the returned trajectory and of the paper's.
    min_speed_mps, peak_abs_a_mps2, peak_abs_j_mps3
        Exact figures of the returned trajectory.
    a_excess_mps2, j_excess_mps3
        How far the returned trajectory is over the vehicle's limits (0 when within, ``nan``
        when the vehicle has no such limit).
    solve_time_s
        Wall-clock time of this vehicle's QP solves.
    """

    vehicle: str
    source: str
    status: str
    jerk_cost: float
    paper_jerk_cost: float
    min_speed_mps: float
    peak_abs_a_mps2: float
    peak_abs_j_mps3: float
    a_excess_mps2: float
    j_excess_mps3: float
    solve_time_s: float


_LEVELS = (2, 4, 8, 16, 32)  # sub-intervals tried per piece for the v ≥ 0 certificate
_MAX_ROUNDS = 12  # constraint-generation rounds
_V_SLACK = 1e-12  # Bernstein coefficients of v may be this negative (rounding of a rest end)


@functools.cache
def _bernstein_const(der: int, m: int) -> np.ndarray:
    """``(m·(6−der), 6)``: u-power coefficients of ``s`` → Bernstein coefficients of
    ``d^der s/du^der`` on ``m`` equal sub-intervals of ``[0, 1]``."""
    deg = 5 - der
    D = np.zeros((deg + 1, 6))  # derivative in u
    for i in range(deg + 1):
        D[i, i + der] = math.perm(i + der, der)
    to_bern = np.array(
        [
            [math.comb(i, k) / math.comb(deg, k) if k <= i else 0.0 for k in range(deg + 1)]
            for i in range(deg + 1)
        ]
    )
    blocks = []
    for j in range(m):
        a, w = j / m, 1.0 / m  # p(a + w x) in powers of x
        shift = np.array(
            [
                [math.comb(c, i) * a ** (c - i) * w**i if i <= c else 0.0 for c in range(deg + 1)]
                for i in range(deg + 1)
            ]
        )
        blocks.append(to_bern @ shift @ D)
    out = np.vstack(blocks)
    out.setflags(write=False)
    return out


def _bernstein_rows(h: np.ndarray, der: int, m: int) -> np.ndarray:
    """``(k, m·(6−der), 6)``: local t-coefficients → Bernstein coefficients of ``d^der s/dt^der``.

    Every value of the derivative on the piece is a convex combination of these, so
    ``rows ≥ 0`` (or ``≤ lim``) is a sufficient, exact condition — no sampling.
    """
    h = np.asarray(h, dtype=float)
    scale = h[:, None] ** (np.arange(6) - der)  # c_u[i] = c_t[i] h^i, then d/dt = h^-1 d/du
    return _bernstein_const(der, m)[None, :, :] * scale[:, None, :]


class _VehicleQP:
    """The QP of one vehicle: unknown node states, cost, constraint rows."""

    def __init__(self, knots, coeffs, segment, path_length_m, v0, a0):
        K = coeffs.shape[0]
        self.K = K
        self.h = np.diff(knots)
        self.M = fixfix.coefficient_map(self.h)
        H = fixfix.jerk_hessian(self.h)
        val = np.zeros((K + 1, 3))
        val[:K, 0], val[:K, 1], val[:K, 2] = coeffs[:, 0], coeffs[:, 1], 2 * coeffs[:, 2]
        val[0, 1:] = v0, a0
        val[K] = path_length_m, 0.0, 0.0
        free = np.ones((K + 1, 3), dtype=bool)
        free[0] = free[K] = False
        starts = np.r_[True, segment[1:] != segment[:-1]]
        free[:K, 0] &= ~starts
        self.val = val
        idx = np.full((K + 1) * 3, -1)
        idx[free.ravel()] = np.arange(int(free.sum()))
        self.n = int(free.sum())
        node = (3 * np.arange(K))[:, None] + np.arange(6)
        self.lidx = idx[node]  # (K, 6) variable index of each local dof, −1 if fixed
        self.lval = val.ravel()[node]
        self.lfix = np.where(self.lidx < 0, self.lval, 0.0)
        # cost dᵀHd with d = E x + f: P = 2 E'HE, q = 2 E'H f
        fr = self.lidx >= 0
        k, i, j = np.nonzero(fr[:, :, None] & fr[:, None, :])
        self.P = sps.coo_matrix(
            (2 * H[k, i, j], (self.lidx[k, i], self.lidx[k, j])), shape=(self.n, self.n)
        ).tocsc()
        hf = np.einsum("kij,kj->ki", H, self.lfix)
        k, i = np.nonzero(fr)
        self.q = np.bincount(self.lidx[k, i], weights=2 * hf[k, i], minlength=self.n)
        self.const = float(np.einsum("ki,ki->", self.lfix, np.einsum("kij,kj->ki", H, self.lfix)))

    def rows(self, pieces, W, bound):
        """Rows ``W[k] @ coeffs(piece k) ≤ bound`` in the unknowns: (row, col, val, rhs).

        ``W`` has shape ``(len(pieces), r, 6)`` and acts on the local quintic coefficients.
        """
        R = np.einsum("kri,kij->krj", W, self.M[pieces])  # on the local dofs
        rhs = (bound - np.einsum("krj,kj->kr", R, self.lfix[pieces])).ravel()
        li = np.broadcast_to(self.lidx[pieces][:, None, :], R.shape)
        k, r, j = np.nonzero(li >= 0)
        return k * W.shape[1] + r, li[k, r, j], R[k, r, j], rhs

    def coefficients(self, x: np.ndarray | None) -> np.ndarray:
        """Quintic coefficients of every piece for unknowns ``x`` (``None``: the paper's)."""
        if x is None:
            d = self.lval
        else:
            d = np.where(self.lidx >= 0, x[np.clip(self.lidx, 0, None)], self.lval)
        return np.einsum("kij,kj->ki", self.M, d)


class SplineSmoother(Smoother):
    """Minimum total ``∫ j²`` per vehicle over all boundary states, same segment times.

    Parameters
    ----------
    subdivisions
        Sub-intervals per piece for the Bernstein constraints (at least this many; more for
        ``v ≥ 0`` where the paper's piece needs them to be certified).
    limits
        Impose the vehicles' ``a_max_mps2`` / ``j_max_mps3`` where given.
    limit_subdivisions
        Sub-intervals per piece for the limit constraints. The Bernstein bound is
        conservative by O(1/m²) (with 4 about 1–2 % of the peak, with 8 about 0.1 %).
    solver
        ``"clarabel"`` (interior point, accurate; default) or ``"osqp"``.

    Attributes
    ----------
    last_info
        ``tuple[SplineInfo, ...]`` of the last :meth:`trajectories` call, one per vehicle.
    """

    name = "spline"
    continuous = True

    def __init__(
        self,
        *,
        subdivisions: int = 4,
        limits: bool = True,
        limit_subdivisions: int = 8,
        solver: str = "clarabel",
    ):
        self.subdivisions = subdivisions
        self.limits = limits
        self.limit_subdivisions = limit_subdivisions
        self.solver = solver

    # ---- public ----------------------------------------------------------------------------

    def trajectories(self, schedule) -> tuple[Trajectory, ...]:
        if self.solver not in ("clarabel", "osqp"):
            raise ValueError(f"unknown solver {self.solver!r}; use 'clarabel' or 'osqp'")
        pieces, _ = paper_pieces(schedule)
        paper = pieces.trajectories()
        p = schedule.problem
        out, info = [], []
        for i, veh in enumerate(p.vehicles):
            traj, inf = self._vehicle(pieces, i, veh, paper[i])
            out.append(traj)
            info.append(inf)
        self.last_info = tuple(info)
        return tuple(out)

    # ---- one vehicle -----------------------------------------------------------------------

    def _vehicle(self, pieces: Pieces, i: int, veh, paper_traj: Trajectory):
        t_start = time.perf_counter()
        a, b = pieces.offsets[i], pieces.offsets[i + 1]
        knots = pieces.vehicle_knots(i)
        qp = _VehicleQP(
            knots,
            pieces.coeffs[a:b],
            pieces.segment[a:b],
            veh.path_length_m,
            veh.v0_mps,
            veh.a0_mps2,
        )
        a_max = veh.a_max_mps2 if self.limits else None
        j_max = veh.j_max_mps3 if self.limits else None
        paper_cost = paper_traj.jerk_cost()
        coeffs, status = self._optimise(qp, a_max, j_max, paper_cost)
        elapsed = time.perf_counter() - t_start

        # choose: v ≥ 0 first, then within the limits, then the smaller excess, then ∫ j²
        cands = [("paper", paper_traj)]
        if coeffs is not None:
            cands.insert(0, ("spline", Trajectory(knots, coeffs)))
        scored = []
        for src, traj in cands:
            fig = _figures(traj, a_max, j_max)
            excess = sum(
                e / lim for e, lim in ((fig[3], a_max), (fig[4], j_max)) if lim is not None
            )
            within = excess <= _LIMIT_RTOL
            key = (fig[0] < -V_TOL_MPS, not within, 0.0 if within else excess, fig[5])
            scored.append((key, src, traj, fig))
        if coeffs is not None and scored[0][0][0]:
            status = "negative_speed"
        _, src, traj, fig = min(scored, key=lambda item: item[0])
        if src == "paper" and status in ("optimal", "limits_relaxed"):
            status = "paper_better"
        return traj, SplineInfo(
            vehicle=veh.id,
            source=src,
            status=status,
            jerk_cost=fig[5],
            paper_jerk_cost=paper_cost,
            min_speed_mps=fig[0],
            peak_abs_a_mps2=fig[1],
            peak_abs_j_mps3=fig[2],
            a_excess_mps2=fig[3],
            j_excess_mps3=fig[4],
            solve_time_s=elapsed,
        )

    def _optimise(self, qp: _VehicleQP, a_max, j_max, paper_cost):
        """Constraint generation over the Bernstein rows; returns (coeffs or None, status)."""
        K = qp.K
        # v ≥ 0: per piece the fewest sub-intervals whose Bernstein test certifies the
        # paper's piece, so that the paper's trajectory stays a feasible point
        m_v = np.full(K, self.subdivisions)
        paper_c = qp.coefficients(None)
        for m in (lv for lv in _LEVELS if lv >= self.subdivisions):
            rows = np.flatnonzero(m_v == m)
            if rows.size == 0 or m == _LEVELS[-1]:
                break
            b = np.einsum("kij,kj->ki", _bernstein_rows(qp.h[rows], 1, m), paper_c[rows])
            m_v[rows[b.min(axis=1) < -_V_SLACK]] = 2 * m
        # (derivative, sub-intervals per piece, sign, bound, excess key)
        specs = [(1, m_v, -1.0, _V_SLACK, None)]
        for der, lim, key in ((2, a_max, "a"), (3, j_max, "j")):
            if lim is not None:
                for sg in (1.0, -1.0):
                    specs.append((der, np.full(K, self.limit_subdivisions), sg, lim, key))
        active = [np.zeros(K, dtype=bool) for _ in specs]
        scale = 1.0 / max(paper_cost, 1e-12)
        relaxed = False
        excess = np.zeros(0)
        x = None
        # Most rows are slack at the optimum: solve with the rows of the pieces that were
        # violated so far (a relaxation, so never worse than the paper), add the pieces the
        # solution violates, repeat. It ends optimal for the full row set.
        for _ in range(_MAX_ROUNDS):
            groups = []
            for (der, ms, sg, bound, key), act in zip(specs, active):
                for m in np.unique(ms[act]):
                    groups.append((np.flatnonzero(act & (ms == m)), der, int(m), sg, bound, key))
            if not relaxed:
                x = self._solve(qp, groups, None, scale)
                if x is None and len(specs) > 1:
                    relaxed = True
            if relaxed:
                e = self._solve(qp, groups, "minimise_excess", scale, a_max=a_max, j_max=j_max)
                if e is not None:
                    excess = e[qp.n :]
                    x = self._solve(
                        qp, groups, "within_excess", scale, a_max=a_max, j_max=j_max, excess=excess
                    )
                else:
                    x = None
            if x is None:
                return None, "qp_failed"
            coeffs = qp.coefficients(x[: qp.n])
            keys = [k for k, lim in (("a", a_max), ("j", j_max)) if lim is not None]
            grew = False
            for (der, ms, sg, bound, key), act in zip(specs, active):
                allowed = bound
                tol = 1e-9 if key is None else 1e-9 * bound
                if relaxed and key is not None:
                    allowed = bound + excess[keys.index(key)] * (1 + 1e-6)
                for m in np.unique(ms[~act]):
                    rows = np.flatnonzero(~act & (ms == m))
                    b = sg * np.einsum(
                        "kij,kj->ki", _bernstein_rows(qp.h[rows], der, int(m)), coeffs[rows]
                    )
                    bad = rows[b.max(axis=1) > allowed + tol]
                    if bad.size:
                        act[bad] = True
                        grew = True
            if not grew:
                break
        return coeffs, "limits_relaxed" if relaxed else "optimal"

    def _solve(self, qp, groups, mode, scale, a_max=None, j_max=None, excess=None):
        """Assemble and solve; returns x (with the excess columns in relaxed modes) or None."""
        keys = [k for k, lim in (("a", a_max), ("j", j_max)) if lim is not None] if mode else []
        ncol = qp.n + len(keys)
        rr, cc, vv, rhs = [], [], [], []
        m = 0
        for pieces, der, nsub, sign, bound, key in groups:
            r, c, v, b = qp.rows(pieces, _bernstein_rows(qp.h[pieces], der, nsub) * sign, bound)
            nrow = b.size
            if key is not None and key in keys:  # |·| ≤ lim + e
                rr.append(np.arange(nrow) + m)
                cc.append(np.full(nrow, qp.n + keys.index(key)))
                vv.append(np.full(nrow, -1.0))
            rr.append(r + m)
            cc.append(c)
            vv.append(v)
            rhs.append(b)
            m += nrow
        for j, key in enumerate(keys):  # e ≥ 0, and e ≤ e* in the second stage
            lim = a_max if key == "a" else j_max
            rows = [(-1.0, 0.0)]
            if mode == "within_excess":
                rows.append((1.0, excess[j] * (1 + 1e-6) + 1e-9 * lim))
            for coef, bound in rows:
                rr.append(np.array([m]))
                cc.append(np.array([qp.n + j]))
                vv.append(np.array([coef]))
                rhs.append(np.array([bound]))
                m += 1
        if m == 0:  # no rows yet: the stationarity system P x = −q
            try:
                x = sps.linalg.spsolve(qp.P.tocsc(), -qp.q)
            except RuntimeError:
                return None
            return x if np.all(np.isfinite(x)) else None
        A = sps.coo_matrix(
            (np.concatenate(vv), (np.concatenate(rr), np.concatenate(cc))), shape=(m, ncol)
        ).tocsc()
        b = np.concatenate(rhs)
        # the cost in units of the paper's cost keeps the solver's tolerances meaningful
        P = sps.block_diag([qp.P * scale, sps.csc_matrix((len(keys), len(keys)))]).tocsc()
        q = np.concatenate([qp.q * scale, np.zeros(len(keys))])
        if mode == "minimise_excess":
            P = P * 1e-6
            q = q * 1e-6
            for j, key in enumerate(keys):
                q[qp.n + j] = 1.0 / (a_max if key == "a" else j_max)
        return _qp(P, q, A, b, self.solver)


def _figures(traj: Trajectory, a_max, j_max):
    """(min v, peak |a|, peak |j|, a excess, j excess, ∫ j²) exactly."""
    h = traj.durations_s
    vlo, _ = piece_range(traj.coeffs, h, 1)
    pa, pj = traj.peak_abs(2), traj.peak_abs(3)
    ea = np.nan if a_max is None else max(0.0, pa - a_max)
    ej = np.nan if j_max is None else max(0.0, pj - j_max)
    return float(vlo.min()), pa, pj, ea, ej, float(piece_jerk_cost(traj.coeffs, h).sum())


def _qp(P, q, A, b, solver: str):
    """min ½xᵀPx + qᵀx s.t. Ax ≤ b; the solution or None."""
    if solver == "clarabel":
        import clarabel

        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = settings.tol_gap_rel = 1e-10
        settings.tol_feas = 1e-10
        s = clarabel.DefaultSolver(
            sps.triu(P).tocsc(), q, A, b, [clarabel.NonnegativeConeT(A.shape[0])], settings
        )
        sol = s.solve()
        if sol.status not in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved):
            return None
        return np.array(sol.x)
    import osqp

    m = osqp.OSQP()
    m.setup(
        sps.triu(P).tocsc(),
        q,
        A,
        np.full(A.shape[0], -np.inf),
        b,
        verbose=False,
        eps_abs=1e-9,
        eps_rel=1e-9,
        max_iter=20000,
        polish=True,
    )
    r = m.solve()
    if r.info.status_val not in (1, 2):
        return None
    return np.asarray(r.x)
