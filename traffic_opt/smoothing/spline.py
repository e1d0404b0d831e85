"""The ``spline`` smoother (beyond the paper): boundary states chosen jointly by a QP.

The paper fixes every boundary state in advance (next segment's speed, zero acceleration)
and smooths each segment alone. Here the velocities and accelerations at all interior knots
of a vehicle are unknowns, and a convex QP minimises the vehicle's total ``∫ j² dt`` with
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
* With ``a_max`` / ``j_max`` on the vehicle, ``|a| ≤ a_max + e_a`` and ``|j| ≤ j_max + e_j``
  are imposed the same way (Bernstein coefficients of ``a`` and ``j``), with one excess
  variable ``e ≥ 0`` per vehicle and limit, priced in the objective (an *exact penalty*):
  ``min Σ_i J_i / J_i^paper + W Σ_i (e_a,i / a_max,i + e_j,i / j_max,i)`` with
  ``W = 1e4``. Whenever the limits can be met by the Bernstein rows and ``W`` exceeds the
  limit's Lagrange multiplier (the relative ∫ j² a 1 % tighter limit costs, times 100 — in
  practice ≪ 1e4), the solution has ``e = 0`` and is then exactly the constrained optimum
  (it is feasible for it and no worse than any feasible point). Where the limits cannot be
  met, ``e`` is the smallest excess up to the trade-off ``dJ/de = W`` (below 1e-4 of the
  paper cost per unit of relative excess), the status is ``"limits_relaxed"``, and the
  exact excess is reported in :attr:`SplineSmoother.last_info`. This replaces an earlier
  per-vehicle "hard QP, then on infeasibility minimise the excess, then the jerk within it"
  sequence (up to three interior-point solves per vehicle and round, each infeasibility
  detected only after a full solve).

One QP for the fleet, rows generated lazily
-------------------------------------------
* Different vehicles share no unknowns, and the objective is a sum of per-vehicle terms
  (each scaled by the vehicle's paper cost, which keeps the solver's tolerances meaningful
  for every vehicle alike). So the fleet's QP is block diagonal and its optimum is, vehicle
  by vehicle, the optimum of that vehicle's QP: one sparse solve replaces one per vehicle.
  The pieces of all vehicles are flat arrays; assembly (cost, rows, checks) is vectorised
  over pieces, never a Python loop per piece or per vehicle.
* Most rows are slack at the optimum, so they are generated lazily: the first round has no
  rows — the stationarity system ``P x = −q``, banded (half-bandwidth 5, the unknowns are
  ordered knot by knot) and solved by a banded Cholesky in O(n) — then the pieces whose
  Bernstein coefficients the solution violates get their rows (with their neighbours,
  where the violation usually moves next), and the QP with all rows so far is solved by
  one Clarabel call, repeat (≤ 12 rounds, usually 2–3). Each round is a relaxation of the
  full QP and the last one is feasible for it, hence optimal for it.
* If the fleet QP fails, each vehicle is retried alone, so one hard vehicle cannot take the
  others down.
* Solver: Clarabel (interior point, accurate enough for the 1e-9 checks); OSQP is
  available (``solver="osqp"``) but its ADMM accuracy often fails the exact ``v ≥ 0``
  check, in which case the paper result is used for that vehicle. (HiGHS' active-set QP
  was tried too: slower on these QPs, and failing on the large relaxed ones.)

Making the rounds cheap
-----------------------
A round's QP has thousands of unknowns but rows on a few dozen pieces. What the time went
to, and what is done about it (the optimum is the same; 30 AGVs, a_max = 1, j_max = 2:
65–80 ms → 16–20 ms per call after a kinematic LP, 6–7 s → ~2 s after the one-stage LP):

* **Reduced QP** (:meth:`_FleetQP._reduce`). The unknowns that no row touches are, for
  given values of the touched ones, the unconstrained minimiser of the cost, and they are
  eliminated exactly (a Schur complement; one banded solve with seven right-hand sides,
  see there). Clarabel then solves a QP in a few hundred unknowns — ~15× faster, and
  better conditioned (on the benchmark fleets every vehicle's cost came out lower, by up
  to 5e-6 relative). If the elimination fails, the QP on all unknowns is solved as before.
* **Clarabel without iterative refinement** (and a smaller static regularisation), repeated
  with the defaults when that does not end "Solved". The termination test uses residuals
  computed from the iterates, so the result is held to the same 1e-10 tolerances;
  refinement only steadies the search directions, and costs about half of the time.
* **One row per value**: the last Bernstein coefficient of a sub-interval and the first of
  the next are both the value at their common end; where both are violated one row is kept
  (a quarter fewer rows when whole pieces are added).
* **Cheap set-up and checks**: the cost matrix is summed straight into banded storage (few
  patterns of free local unknowns), the jerk Hessian by batched matrix products, the
  violation checks on transposed Bernstein values (reductions along the long axis, and
  products in chunks that keep OpenBLAS single-threaded: threads stall on a busy machine)
  and row by row only for the pieces whose extreme coefficient is over.
* **Exact figures where they can matter** (:func:`_extreme`): the root-finding range is
  computed only for the pieces whose Bernstein hull reaches a value the vehicle attains —
  the same numbers as over all pieces; and the paper's figures only for the vehicles
  whose spline is not plainly better (v ≥ 0, within the limits, not costlier).

The first round's rows cannot be guessed usefully in advance: seeding whole pieces (or
neighbours) around the ``v ≥ 0`` violations saves a round on some fleets and costs as much
on others, and most extra rounds come from new jerk peaks elsewhere.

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

import dataclasses
import functools
import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sps
import scipy.sparse.linalg as spla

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
        QP solution failed the exact ``v ≥ 0`` check); ``"time_limit"`` (the rounds stopped
        at ``time_limit_s`` before this vehicle's QP was settled: its trajectory, spline or
        paper, is the better one by the exact checks, and its figures are exact).
    jerk_cost, paper_jerk_cost
        Exact ``∫ j²`` of the returned trajectory and of the paper's.
    min_speed_mps, peak_abs_a_mps2, peak_abs_j_mps3
        Exact figures of the returned trajectory.
    a_excess_mps2, j_excess_mps3
        How far the returned trajectory is over the vehicle's limits (0 when within, ``nan``
        when the vehicle has no such limit).
    solve_time_s
        Wall-clock time of the QP solves that served this vehicle (the whole fleet's, since
        one QP serves all vehicles; a vehicle retried alone adds its own).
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
_PENALTY = 1e4  # W: price of a relative excess over a limit, in units of the paper's ∫ j²
_RELAXED_RTOL = 1e-7  # an excess above this share of the limit means "limits_relaxed"
# Rows are added one Bernstein coefficient at a time (only the violated ones; whole pieces
# would triple the rows of the typical QP). For a vehicle already over a limit, whole pieces
# plus this many neighbours on each side are added instead (see ``_optimise``).
_NEIGHBOURS = 2
_EXCESS_RTOL = 1e-4  # a minimised excess is resolved to this share of the limit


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


def _power_scale(h: np.ndarray, der: int) -> np.ndarray:
    """``(k, 6)``: ``h^(i − der)``: local t-coefficients → u-coefficients, then d/dt = h⁻¹ d/du."""
    return np.asarray(h, dtype=float)[:, None] ** (np.arange(6) - der)


def _bernstein_values(coeffs: np.ndarray, scale: np.ndarray, der: int, m: int) -> np.ndarray:
    """``(m·(6−der), k)``: Bernstein coefficients of ``d^der s/dt^der`` of every piece.

    ``scale`` is :func:`_power_scale` of the pieces. Every value of the derivative on the
    piece is a convex combination of its column, so ``values ≥ 0`` (or ``≤ lim``) is a
    sufficient, exact condition — no sampling. One column per piece: the reductions over
    a piece's coefficients then run along the long axis (~10× faster than along a short
    row of ``m·(6−der)``).
    """
    B = _bernstein_const(der, m)
    cs = (coeffs * scale).T
    out = np.empty((B.shape[0], cs.shape[1]))
    # In chunks below OpenBLAS's threading threshold (m·n·k ≤ 2¹⁸): on a busy machine a
    # threaded product this small waits for a second core (0.8 ms instead of 0.08 ms).
    step = max(1, (1 << 18) // (6 * B.shape[0]))
    for a in range(0, cs.shape[1], step):
        np.matmul(B, cs[:, a : a + step], out=out[:, a : a + step])
    return out


def _bernstein_rows(scale: np.ndarray, der: int, m: int) -> np.ndarray:
    """``(k, m·(6−der), 6)``: the linear map of :func:`_bernstein_values`, piece by piece."""
    return _bernstein_const(der, m)[None, :, :] * scale[:, None, :]


def _jerk_hessian(h: np.ndarray, M: np.ndarray) -> np.ndarray:
    """:func:`.fixfix.jerk_hessian` from the coefficient maps ``M`` already at hand.

    ``Mᵀ G M`` as two batched matrix products: the same matrices to rounding, ~15× faster
    than the three-operand ``einsum`` (a hot spot of the set-up).
    """
    b = np.array([6.0, 24.0, 60.0])
    e = np.add.outer(np.arange(3), np.arange(3))
    G = (b[:, None] * b[None, :]) * h[:, None, None] ** (e + 1) / (e + 1)
    Mj = M[:, 3:, :]
    return np.matmul(Mj.transpose(0, 2, 1), np.matmul(G, Mj))


def _sum_at(index: np.ndarray, values: np.ndarray, size: int) -> np.ndarray:
    """``out[index] += values`` with repeats, as floats (``bincount`` of nothing is int)."""
    return np.bincount(index, weights=values, minlength=size).astype(float, copy=False)


@dataclass
class _Group:
    """Bernstein rows ``sign · B_m(d^der s) ≤ bound (+ e)`` of some pieces, one ``m``."""

    der: int
    sign: float
    key: str | None  # None (v ≥ 0), "a" or "j"
    m: int
    pk: np.ndarray  # (k,) piece indices
    bound: np.ndarray  # (k,)
    act: np.ndarray  # (k, m·(6−der)) bool: rows present in the QP


class _FleetQP:
    """The block-diagonal QP of several vehicles: unknown knot states, cost, rows.

    Variables are ordered knot by knot, vehicle after vehicle, then one excess column per
    vehicle and limit. Everything is built on the flat piece arrays.
    """

    def __init__(self, pieces: Pieces, vidx: np.ndarray, vehicles, paper_cost, a_max, j_max):
        offs = pieces.offsets
        counts = offs[vidx + 1] - offs[vidx]
        V, P = vidx.size, int(counts.sum())
        self.V, self.P = V, P
        self.poff = np.concatenate(([0], np.cumsum(counts)))
        self.pveh = np.repeat(np.arange(V), counts)
        sel = np.arange(P) + np.repeat(offs[vidx] - self.poff[:-1], counts)
        self.sel = sel
        coeffs = pieces.coeffs[sel]
        seg = pieces.segment[sel]
        t0 = pieces.knots_s[sel]
        t1 = np.empty(P)
        t1[:-1] = t0[1:]
        last_piece = self.poff[1:] - 1
        t1[last_piece] = pieces.t_end_s[vidx]
        self.t0 = t0
        self.t_end = pieces.t_end_s[vidx]
        self.h = t1 - t0
        self.M = fixfix.coefficient_map(self.h)
        self._scale = {}
        H = _jerk_hessian(self.h, self.M)

        start = np.arange(P) + self.pveh  # global knot index of every piece's start
        first, last = start[self.poff[:-1]], last_piece + np.arange(V) + 1
        val = np.zeros((P + V, 3))
        val[start, 0], val[start, 1], val[start, 2] = coeffs[:, 0], coeffs[:, 1], 2 * coeffs[:, 2]
        val[first, 1] = [vehicles[i].v0_mps for i in vidx]
        val[first, 2] = [vehicles[i].a0_mps2 for i in vidx]
        val[last, 0] = [vehicles[i].path_length_m for i in vidx]
        val[last, 1:] = 0.0
        free = np.ones((P + V, 3), dtype=bool)
        free[first] = free[last] = False
        seg_start = np.r_[True, seg[1:] != seg[:-1]]
        free[start, 0] &= ~seg_start
        idx = np.full((P + V) * 3, -1)
        n = int(free.sum())
        idx[free.ravel()] = np.arange(n)
        self.n = n
        self.start = start
        self.kidx = idx.reshape(P + V, 3)  # variable of (knot, s/v/a), −1 if fixed
        flat = np.flatnonzero(free.ravel())
        self.vknot, self.vdof = flat // 3, flat % 3  # knot and s/v/a of every variable
        self.kveh = np.repeat(np.arange(V), counts + 1)  # vehicle of every knot
        node = (3 * start)[:, None] + np.arange(6)
        self.lidx = idx[node]  # (P, 6) variable index of each local dof, −1 if fixed
        # Positions relative to the start of each piece's segment: a quintic depends only on
        # s1 − s0, and on absolute arc lengths (10–100 m down a path) the 1/h³ terms of a
        # sub-millisecond piece turn 1e-14 m of rounding into acceleration jumps of up to
        # ~1e-5 m/s² (continuity violations). A free s (a three-phase knot) is shared by two
        # pieces of one segment, so it has one reference and stays a single unknown.
        self.ref = coeffs[np.maximum.accumulate(np.where(seg_start, np.arange(P), 0)), 0]
        self.lval = val.ravel()[node]
        self.lval[:, 0] -= self.ref
        self.lval[:, 3] -= self.ref
        self.lfix = np.where(self.lidx < 0, self.lval, 0.0)
        self.paper_coeffs = coeffs

        # cost Σ_i w_i dᵀHd with d = E x + f, w_i = 1 / paper cost: P = 2 E'HE, q = 2 E'H f
        w = 1.0 / np.maximum(paper_cost, 1e-12)
        Hw = H * w[self.pveh][:, None, None]
        fr = self.lidx >= 0
        # P is banded (a piece's unknowns are ≤ 6 consecutive ones): its upper triangle is
        # summed straight into LAPACK's banded storage ab[bw + r − c, c] (one bincount),
        # then listed once as a symmetric COO without repeats. The pieces fall into a few
        # patterns of free local dofs, each with fixed pairs (i ≤ j) of free dofs: cheaper
        # than masks over all 36 pairs of every piece.
        bw = 5  # local dofs are ordered like the unknowns: i < j gives r < c ≤ r + 5
        code = fr @ (1 << np.arange(6))
        flat, wts = [], []
        for pat in np.unique(code):
            pk = np.flatnonzero(code == pat)
            loc = np.flatnonzero((pat >> np.arange(6)) & 1)
            i, j = (loc[t] for t in np.triu_indices(loc.size))
            li = self.lidx[pk]
            r, c = li[:, i], li[:, j]
            flat.append(((bw + r - c) * n + c).ravel())
            wts.append(2 * Hw[pk[:, None], i, j].ravel())
        ab = _sum_at(np.concatenate(flat), np.concatenate(wts), (bw + 1) * n)
        self._ab = ab.reshape(bw + 1, n)
        d, cu = np.nonzero(self._ab)
        ru, vu = cu - (bw - d), self._ab[d, cu]
        off = ru != cu
        self._pr = np.concatenate((ru, cu[off]))  # full, symmetric, no repeats
        self._pc = np.concatenate((cu, ru[off]))
        self._pv = np.concatenate((vu, vu[off]))
        hf = np.einsum("kij,kj->ki", Hw, self.lfix)
        k, i = np.nonzero(fr)
        self.q = _sum_at(self.lidx[k, i], 2 * hf[k, i], n)

        # excess columns: one per vehicle and limit
        self.a_max, self.j_max = a_max, j_max
        ncol = n
        self.ecol = {}
        for key, lim in (("a", a_max), ("j", j_max)):
            has = np.isfinite(lim)
            col = np.full(V, -1)
            col[has] = ncol + np.arange(int(has.sum()))
            ncol += int(has.sum())
            self.ecol[key] = col
        self.ncol = ncol

    # ---- pieces ----------------------------------------------------------------------------

    def scale(self, der: int) -> np.ndarray:
        """:func:`_power_scale` of all pieces (cached: the powers are a hot spot)."""
        if der not in self._scale:
            self._scale[der] = _power_scale(self.h, der)
        return self._scale[der]

    def local_dofs(self, x: np.ndarray | None) -> np.ndarray:
        if x is None or self.n == 0:  # (no unknowns at all: one fixed piece per vehicle)
            return self.lval
        return np.where(self.lidx >= 0, x[np.clip(self.lidx, 0, None)], self.lval)

    def coefficients(self, x: np.ndarray | None) -> np.ndarray:
        """Quintic coefficients of every piece for unknowns ``x`` (``None``: the paper's)."""
        d = self.local_dofs(x)
        c = np.einsum("kij,kj->ki", self.M, d)
        c[:, 0] = d[:, 0] + self.ref
        return c

    def excess(self, x: np.ndarray | None, key: str) -> np.ndarray:
        """``(V,)`` excess variable of every vehicle (0 where it has none, or for ``x=None``)."""
        col = self.ecol[key]
        out = np.zeros(self.V)
        if x is not None and x.size == self.ncol:
            has = col >= 0
            out[has] = np.maximum(x[col[has]], 0.0)
        return out

    # ---- solves ----------------------------------------------------------------------------

    def stationary(self) -> np.ndarray | None:
        """The unconstrained optimum: ``P x = −q`` (banded Cholesky, half-bandwidth ≤ 5)."""
        try:
            x = sla.solveh_banded(self._ab, -self.q, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            try:
                x = spla.spsolve(self._p_matrix(full=True), -self.q)
            except RuntimeError:
                return None
        return x if np.all(np.isfinite(x)) else None

    def _p_matrix(self, full: bool) -> sps.csc_matrix:
        r, c, v = self._pr, self._pc, self._pv
        if not full:
            up = r <= c
            r, c, v = r[up], c[up], v[up]
        size = self.n if full else self.ncol
        return sps.csc_matrix((v, (r, c)), shape=(size, size))

    def solve(self, groups: list[_Group], solver: str,
              deadline: float | None = None) -> np.ndarray | None:
        """The QP with the active rows of ``groups``; x with the excess columns, or None.

        Solved on the reduced unknowns (:meth:`_reduce`) when possible, else (or when that
        solve fails) on all of them, by ``deadline`` (``time.perf_counter()`` seconds).
        """
        (rr, cc, vv), b, pieces = self._rows(groups)
        m = b.size
        q = np.zeros(self.ncol)
        q[: self.n] = self.q
        for key, lim in (("a", self.a_max), ("j", self.j_max)):
            has = self.ecol[key] >= 0
            q[self.ecol[key][has]] = _PENALTY / lim[has]
        red = self._reduce(pieces)
        if red is not None:
            S, Pt, qt, back = red
            ns, ne = S.size, self.ncol - self.n
            col = np.empty(self.ncol, dtype=np.int64)  # column of every unknown in S, or e
            col[S] = np.arange(ns)
            col[self.n :] = ns + np.arange(ne)
            A = sps.csc_matrix((vv, (rr, col[cc])), shape=(m, ns + ne))
            z = _qp(Pt, np.concatenate((qt, q[self.n :])), A, b, solver, deadline)
            if z is not None:
                return back(z[:ns], z[ns:])
        A = sps.csc_matrix((vv, (rr, cc)), shape=(m, self.ncol))
        return _qp(self._p_matrix(full=False), q, A, b, solver, deadline)

    def _rows(self, groups: list[_Group]):
        """``A x ≤ b`` of the active rows (and ``e ≥ 0``) as ``((rows, cols, values), b)``,
        and the pieces that have rows."""
        rr, cc, vv, rhs, used = [], [], [], [], []
        m = 0
        for g in groups:
            pa = np.flatnonzero(g.act.any(axis=1))
            if pa.size == 0:
                continue
            act = g.act[pa]
            # the last Bernstein coefficient of a sub-interval and the first of the next are
            # the same value (of the derivative at their common end): keep one row of two
            w = 6 - g.der
            act[:, w::w] &= ~act[:, w - 1 : -1 : w]
            kk, ri = np.nonzero(act)
            pieces = g.pk[pa]
            used.append(pieces)
            R = np.matmul(g.sign * _bernstein_rows(self.scale(g.der)[pieces], g.der, g.m),
                          self.M[pieces])
            R = R[kk, ri]  # (rows, 6) on the local dofs
            pc = pieces[kk]
            b = g.bound[pa][kk] - np.einsum("rj,rj->r", R, self.lfix[pc])
            li = self.lidx[pc]
            r, j = np.nonzero(li >= 0)
            rr.append(m + r)
            cc.append(li[r, j])
            vv.append(R[r, j])
            nr = kk.size
            if g.key is not None:  # ≤ lim + e
                rr.append(m + np.arange(nr))
                cc.append(self.ecol[g.key][self.pveh[pc]])
                vv.append(np.full(nr, -1.0))
            rhs.append(b)
            m += nr
        ne = self.ncol - self.n
        rr.append(m + np.arange(ne))  # e ≥ 0
        cc.append(self.n + np.arange(ne))
        vv.append(np.full(ne, -1.0))
        rhs.append(np.zeros(ne))
        pieces = np.unique(np.concatenate(used)) if used else np.empty(0, dtype=int)
        coo = np.concatenate(rr), np.concatenate(cc), np.concatenate(vv)
        return coo, np.concatenate(rhs), pieces

    def _reduce(self, pieces: np.ndarray):
        """Eliminate the unknowns that no row touches: ``(S, P̃, q̃, back)`` or None.

        The rows involve only the knots of ``pieces`` (the set ``S`` of unknowns); every
        other unknown (``N``) is, for given ``x_S``, the minimiser of the cost:
        ``x_N = −P_NN⁻¹ (q_N + P_NS x_S)``. Substituting it leaves the QP in ``x_S`` with
        ``P̃ = P_SS − P_SN P_NN⁻¹ P_NS`` and ``q̃ = q_S − P_SN P_NN⁻¹ q_N`` — the same optimum,
        exactly, with a few hundred unknowns instead of thousands (and a better conditioned
        KKT system). ``P_NN`` is banded and block diagonal: its blocks are the runs of knots
        between two consecutive knots of ``S`` of a vehicle, and each run touches only
        those two. So the columns of ``P_NS`` whose knots alternate along the vehicles can
        share a right-hand side: six (s/v/a × parity of the knot in ``S``) and ``q_N`` in
        one banded solve give ``X = P_NN⁻¹ P_NS`` with at most 6 entries a row, and
        ``P_SN X`` couples only neighbouring knots of ``S`` (``P̃`` is banded too).
        ``back(x_S, e)`` returns the full solution.
        """
        K = self.kveh.size
        sk = np.zeros(K, dtype=bool)
        sk[self.start[pieces]] = True
        sk[self.start[pieces] + 1] = True
        sv = sk[self.vknot]
        S, N = np.flatnonzero(sv), np.flatnonzero(~sv)
        ns, nn = S.size, N.size
        if ns == 0 or nn == 0:
            return None
        pos = np.empty(self.n, dtype=np.int64)
        pos[S], pos[N] = np.arange(ns), np.arange(nn)
        r, c, v = self._pr, self._pc, self._pv
        sr, sc = sv[r], sv[c]
        # P_NN as a banded upper triangle (removing unknowns never widens the band)
        keep = ~sr & ~sc & (r <= c)
        br, bc = pos[r[keep]], pos[c[keep]]
        bw = int((bc - br).max(initial=0))
        ab = np.zeros((bw + 1, nn))
        ab[bw + br - bc, bc] = v[keep]
        # P_NS, its columns summed by class (s/v/a × parity of the knot in S)
        ns_ = ~sr & sc
        nr_, nc_, nv_ = pos[r[ns_]], pos[c[ns_]], v[ns_]
        par = (np.cumsum(sk) - 1) % 2
        cls = 2 * self.vdof[S] + par[self.vknot[S]]
        rhs = _sum_at(7 * nr_ + cls[nc_], nv_, 7 * nn).reshape(nn, 7)
        rhs[:, 6] = self.q[N]
        try:
            Y = sla.solveh_banded(ab, rhs, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return None
        if not np.all(np.isfinite(Y)):
            return None
        # X = P_NN⁻¹ P_NS as (nn, 6) columns and values: an unknown of N depends on the
        # unknowns of the knots of S that bound its run (the previous and the next knot of
        # S of its vehicle)
        ar = np.arange(K)
        prev = np.maximum.accumulate(np.where(sk, ar, -1))
        nxt = np.minimum.accumulate(np.where(sk, ar, K)[::-1])[::-1]
        kn = self.vknot[N]
        xcol, xval = [], []
        for sep in (prev[kn], nxt[kn]):
            sp = np.clip(sep, 0, K - 1)
            ok = (sep == sp) & (self.kveh[sp] == self.kveh[kn])
            gv = np.where(ok[:, None], self.kidx[sp], -1)  # (nn, 3): unknowns s, v, a
            xcol.append(np.where(gv >= 0, pos[np.maximum(gv, 0)], -1))
            yc = 2 * np.arange(3) + par[sp][:, None]  # their columns of Y
            xval.append(np.where(gv >= 0, np.take_along_axis(Y, yc, axis=1), 0.0))
        xcol, xval = np.hstack(xcol), np.hstack(xval)
        # P̃ (upper triangle) = P_SS − P_SN X: every entry (k, i) of P_NS meets the ≤ 6
        # entries of row k of X
        ss = sr & sc & (r <= c)
        pr_, pc_, pv_ = pos[r[ss]], pos[c[ss]], v[ss]
        xr = np.repeat(nc_, 6)
        xc = xcol[nr_].ravel()
        xv = -(nv_[:, None] * xval[nr_]).ravel()
        up = (xc >= 0) & (xr <= xc)
        ne = self.ncol - self.n  # the excess columns follow, with no quadratic cost
        Pt = sps.csc_matrix(
            (np.concatenate((pv_, xv[up])), (np.concatenate((pr_, xr[up])),
                                              np.concatenate((pc_, xc[up])))),
            shape=(ns + ne, ns + ne),
        )
        yq = Y[:, 6]
        qt = self.q[S] - _sum_at(nc_, nv_ * yq[nr_], ns)
        has = xcol >= 0
        xc0 = np.where(has, xcol, 0)

        def back(xs, e):
            x = np.empty(self.ncol)
            x[S] = xs
            x[N] = -yq - np.where(has, xval * xs[xc0], 0.0).sum(axis=1)
            x[self.n :] = e
            return x

        return S, Pt, qt, back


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
    time_limit_s
        Wall-clock budget of the QP rounds (``None``: none). When it runs out, the rounds
        stop and every vehicle gets the better of its last round's trajectory and the
        paper's, by the same exact checks as always (``v ≥ 0`` first, then the limits, then
        ``∫ j²``), with the status ``"time_limit"``: as safe as without a budget, only
        possibly less smooth. If neither trajectory of a vehicle passes ``v ≥ 0`` (the rows
        that would have fixed it were not reached; typical from a disturbed state),
        :func:`traffic_opt.smooth` raises ``SolverError`` as it does for any unsafe plan. The
        budget is checked between rounds and handed to the solver, which checks it only
        after its first factorisation: a call can overrun it by about one factorisation and
        one iteration. Meant for the receding-horizon loop, where a schedule whose limits
        cannot be met can otherwise keep the QP busy for seconds (measured: 14 s in one tick
        of the disturbed 30-AGV jam).

    Attributes
    ----------
    last_info
        ``tuple[SplineInfo, ...]`` of the last :meth:`trajectories` call, one per vehicle.
    last_rounds
        Number of solves of the last call (the first, unconstrained one included).
    last_timed_out
        Whether the last call stopped at ``time_limit_s``.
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
        time_limit_s: float | None = None,
    ):
        self.subdivisions = subdivisions
        self.limits = limits
        self.limit_subdivisions = limit_subdivisions
        self.solver = solver
        self.time_limit_s = time_limit_s

    # ---- public ----------------------------------------------------------------------------

    def trajectories(self, schedule) -> tuple[Trajectory, ...]:
        if self.solver not in ("clarabel", "osqp"):
            raise ValueError(f"unknown solver {self.solver!r}; use 'clarabel' or 'osqp'")
        if self.time_limit_s is not None and not (
                isinstance(self.time_limit_s, (int, float)) and self.time_limit_s > 0):
            raise ValueError(f"time_limit_s must be None or > 0, got {self.time_limit_s!r}")
        pieces, _ = paper_pieces(schedule)
        p = schedule.problem
        vehicles = p.vehicles
        V = len(vehicles)
        nan = np.nan

        def lim(attr):
            if not self.limits:
                return np.full(V, nan)
            return np.array([nan if getattr(v, attr) is None else getattr(v, attr)
                             for v in vehicles], dtype=float)

        a_max, j_max = lim("a_max_mps2"), lim("j_max_mps3")
        h_all = np.diff(np.append(pieces.knots_s, 0.0))
        h_all[pieces.offsets[1:] - 1] = pieces.t_end_s - pieces.knots_s[pieces.offsets[1:] - 1]
        paper_cost = np.add.reduceat(piece_jerk_cost(pieces.coeffs, h_all), pieces.offsets[:-1])

        t_start = time.perf_counter()
        deadline = None if self.time_limit_s is None else t_start + float(self.time_limit_s)
        self.last_timed_out = False
        vidx = np.arange(V)
        res = self._optimise(pieces, vidx, vehicles, paper_cost, a_max, j_max, deadline)
        elapsed = np.full(V, time.perf_counter() - t_start)
        if res is None:  # retry every vehicle alone
            coeffs = np.zeros_like(pieces.coeffs)
            ok = np.zeros(V, dtype=bool)
            relaxed = np.zeros(V, dtype=bool)
            for i in range(V):
                t_i = time.perf_counter()
                if deadline is not None and t_i >= deadline:
                    self.last_timed_out = True
                    break  # the others keep the paper's trajectory
                r1 = self._optimise(
                    pieces, np.array([i]), vehicles, paper_cost[[i]], a_max[[i]], j_max[[i]],
                    deadline,
                )
                elapsed[i] += time.perf_counter() - t_i
                if r1 is not None:
                    a, b = pieces.offsets[i], pieces.offsets[i + 1]
                    coeffs[a:b], ok[i], relaxed[i] = r1[0], True, r1[1][0]
        else:
            coeffs, relaxed = res
            ok = np.ones(V, dtype=bool)
        self.last_info, out = _choose(
            pieces, h_all, coeffs, ok, relaxed, vehicles, paper_cost, a_max, j_max, elapsed
        )
        if self.last_timed_out:  # the excess flags of cut rounds are not final
            self.last_info = tuple(
                dataclasses.replace(info, status="time_limit")
                if info.status in ("optimal", "limits_relaxed", "qp_failed") else info
                for info in self.last_info)
        return out

    # ---- the fleet QP ----------------------------------------------------------------------

    def _optimise(self, pieces, vidx, vehicles, paper_cost, a_max, j_max, deadline=None):
        """Constraint generation; ``(coeffs (P, 6), relaxed (V,))`` or None if a solve failed.

        At ``deadline`` (``time.perf_counter()`` seconds) the rounds stop with the last
        round's solution (a relaxation: :func:`_choose` checks it exactly)."""
        qp = _FleetQP(pieces, vidx, vehicles, paper_cost, a_max, j_max)
        P = qp.P
        # v ≥ 0: per piece the fewest sub-intervals whose Bernstein test certifies the
        # paper's piece, so that the paper's trajectory stays a feasible point
        m_v = np.full(P, self.subdivisions)
        for m in (lv for lv in _LEVELS if lv >= self.subdivisions):
            rows = np.flatnonzero(m_v == m)
            if rows.size == 0 or m == _LEVELS[-1]:
                break
            b = _bernstein_values(qp.paper_coeffs[rows], qp.scale(1)[rows], 1, m)
            m_v[rows[b.min(axis=0) < -_V_SLACK]] = 2 * m
        groups = []
        for lv in np.unique(m_v):
            pk = np.flatnonzero(m_v == lv)
            groups.append(_Group(1, -1.0, None, int(lv), pk, np.full(pk.size, _V_SLACK),
                                 np.zeros((pk.size, 5 * int(lv)), dtype=bool)))
        for der, lim, key in ((2, a_max, "a"), (3, j_max, "j")):
            pk = np.flatnonzero(np.isfinite(lim[qp.pveh]))
            if pk.size:
                m = self.limit_subdivisions
                for sg in (1.0, -1.0):
                    groups.append(_Group(der, sg, key, m, pk, lim[qp.pveh[pk]],
                                         np.zeros((pk.size, m * (6 - der)), dtype=bool)))
        x = qp.stationary()
        self.last_rounds = 1
        if x is None:
            return None
        for _ in range(_MAX_ROUNDS):
            coeffs = qp.coefficients(x)
            exc = {key: qp.excess(x, key)[qp.pveh] for key in ("a", "j")}
            grew = False
            vals = {}  # the a / j groups of both signs share their Bernstein values
            for g in groups:
                if (g.der, g.m) not in vals:
                    b = _bernstein_values(coeffs[g.pk], qp.scale(g.der)[g.pk], g.der, g.m)
                    vals[g.der, g.m] = b, b.max(axis=0), b.min(axis=0)
                b, bmax, bmin = vals[g.der, g.m]
                if g.key is None:
                    allowed, tol = g.bound, 1e-9
                else:
                    allowed = g.bound + exc[g.key][g.pk] * (1 + 1e-6)
                    # an excess is minimised to 1e-4 of the limit, not to the solver's
                    # precision (else the rows chase the excess for many rounds)
                    tol = np.where(exc[g.key][g.pk] > 0, _EXCESS_RTOL, 1e-9) * g.bound
                thr = allowed + tol
                # only the pieces whose largest coefficient is over are looked at row by row
                cand = np.flatnonzero((bmax if g.sign > 0 else -bmin) > thr)
                if cand.size == 0:
                    continue
                viol = (g.sign * b[:, cand].T > thr[cand, None]) & ~g.act[cand]
                bad = viol.any(axis=1)
                if not bad.any():
                    continue
                grew = True
                cand, viol = cand[bad], viol[bad]
                g.act[cand] |= viol
                if g.key is not None:
                    # a vehicle over its limit: its peak pieces all sit at lim + e, so add
                    # whole pieces and their neighbours at once (far fewer rounds)
                    wide = np.zeros(g.pk.size, dtype=bool)
                    wide[cand] = exc[g.key][g.pk[cand]] > 0
                    grown = wide.copy()
                    pv = qp.pveh[g.pk]
                    for d in range(1, _NEIGHBOURS + 1):  # same vehicle only
                        same = (pv[:-d] == pv[d:]) & (g.pk[d:] - g.pk[:-d] == d)
                        grown[:-d] |= wide[d:] & same
                        grown[d:] |= wide[:-d] & same
                    g.act[grown] = True
            if not grew:
                break
            if deadline is not None and time.perf_counter() >= deadline:
                self.last_timed_out = True
                break
            x_new = qp.solve(groups, self.solver, deadline)
            self.last_rounds += 1
            if x_new is None:
                if deadline is not None and time.perf_counter() >= deadline:
                    self.last_timed_out = True
                    break
                return None
            x = x_new
        relaxed = np.zeros(qp.V, dtype=bool)
        for key, lim in (("a", a_max), ("j", j_max)):
            with np.errstate(invalid="ignore"):
                relaxed |= qp.excess(x, key) > _RELAXED_RTOL * np.nan_to_num(lim, nan=np.inf)
        return qp.coefficients(x), relaxed


def _reduce(fn, values: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    return fn.reduceat(values, offsets[:-1])


def _extreme(coeffs, h, der: int, offsets, absolute: bool) -> np.ndarray:
    """Per vehicle, exactly: min of ``d^der s`` (``absolute=False``) or max of its modulus.

    The same values as :func:`piece_range` over every piece, but the exact (root-finding)
    range is computed only for the pieces that can hold the extreme: a piece whose
    Bernstein hull (4 sub-intervals) lies strictly beyond a value the vehicle attains (at
    a sub-interval end: the first and last Bernstein coefficients of a sub-interval are
    values) cannot, with a margin of 1e-8 relative, far above rounding. Usually a few
    percent of the pieces remain.
    """
    P = coeffs.shape[0]
    if P == 0:
        return np.zeros(offsets.size - 1)
    pv = np.repeat(np.arange(offsets.size - 1), np.diff(offsets))
    b = _bernstein_values(coeffs, _power_scale(h, der), der, 4)
    w = 6 - der  # coefficients per sub-interval
    ends = b[np.r_[0 : b.shape[0] : w, b.shape[0] - 1]]  # values at u = 0, ¼, ½, ¾, 1
    with np.errstate(invalid="ignore"):
        big = np.abs(b).max(axis=0)
        if absolute:
            thr = _reduce(np.maximum, np.abs(ends).max(axis=0), offsets)[pv]
            skip = big < thr - 1e-8 * (1.0 + big)
        else:
            thr = _reduce(np.minimum, ends.min(axis=0), offsets)[pv]
            skip = b.min(axis=0) > thr + 1e-8 * (1.0 + big)
    keep = np.flatnonzero(~skip)  # nan: kept, and it propagates as before
    lo, hi = piece_range(coeffs[keep], h[keep], der)
    val = np.maximum(np.abs(lo), np.abs(hi)) if absolute else lo
    fill = -np.inf if absolute else np.inf
    full = np.full(P, fill)
    full[keep] = val
    return _reduce(np.maximum if absolute else np.minimum, full, offsets)


def _figures(coeffs: np.ndarray, h: np.ndarray, offsets: np.ndarray, a_max, j_max):
    """Per vehicle, exactly: (min v, peak |a|, peak |j|, a excess, j excess, ∫ j²)."""
    vmin = _extreme(coeffs, h, 1, offsets, absolute=False)
    pa = _extreme(coeffs, h, 2, offsets, absolute=True)
    pj = _extreme(coeffs, h, 3, offsets, absolute=True)
    cost = _reduce(np.add, piece_jerk_cost(coeffs, h), offsets)
    with np.errstate(invalid="ignore"):
        ea = np.where(np.isnan(a_max), np.nan, np.maximum(0.0, pa - a_max))
        ej = np.where(np.isnan(j_max), np.nan, np.maximum(0.0, pj - j_max))
    return vmin, pa, pj, ea, ej, cost


def _score(fig, a_max, j_max):
    """Sort keys per vehicle: (v < 0, not within limits, relative excess, ∫ j²)."""
    vmin, _, _, ea, ej, cost = fig
    excess = np.nan_to_num(ea / a_max) + np.nan_to_num(ej / j_max)
    within = excess <= _LIMIT_RTOL
    return vmin < -V_TOL_MPS, ~within, np.where(within, 0.0, excess), cost


def _choose(pieces, h, coeffs, ok, relaxed, vehicles, paper_cost, a_max, j_max, elapsed):
    """Per vehicle: v ≥ 0 first, then within the limits, then the smaller excess, then ∫ j²."""
    offs = pieces.offsets
    fs = _figures(coeffs, h, offs, a_max, j_max)
    ks = _score(fs, a_max, j_max)
    # A spline with v ≥ 0, within the limits and at most the paper's cost wins whatever the
    # paper's figures are (its key is (False, False, 0, cost)); the paper's figures are
    # needed only for the other vehicles (they are then compared, or returned).
    clean = ok & ~ks[0] & ~ks[1] & (ks[3] <= paper_cost)
    need = np.flatnonzero(~clean)
    V = len(vehicles)
    fp = [np.full(V, np.nan) for _ in range(5)] + [np.asarray(paper_cost, dtype=float)]
    kp = [np.zeros(V, dtype=bool), np.zeros(V, dtype=bool), np.zeros(V), fp[5]]
    if need.size:
        counts = offs[need + 1] - offs[need]
        sub_offs = np.concatenate(([0], np.cumsum(counts)))
        sel = np.arange(sub_offs[-1]) + np.repeat(offs[need] - sub_offs[:-1], counts)
        f = _figures(pieces.coeffs[sel], h[sel], sub_offs, a_max[need], j_max[need])
        for full, part in zip(fp, f):
            full[need] = part
        for full, part in zip(kp, _score(f, a_max[need], j_max[need])):
            full[need] = part
    info, out = [], []
    for i, veh in enumerate(vehicles):
        status = "limits_relaxed" if relaxed[i] else "optimal"
        key_s = tuple(float(k[i]) for k in ks)
        key_p = tuple(float(k[i]) for k in kp)
        use_spline = bool(ok[i]) and key_s <= key_p
        if not ok[i]:
            status = "qp_failed"
        elif key_s[0]:
            status = "negative_speed"
        elif not use_spline:
            status = "paper_better"
        fig = fs if use_spline else fp
        src = offs[i], offs[i + 1]
        c = coeffs[src[0] : src[1]] if use_spline else pieces.coeffs[src[0] : src[1]]
        knots = pieces.vehicle_knots(i)
        finite = np.all(np.isfinite(c))
        out.append(Trajectory._trusted(knots, c) if finite else Trajectory(knots, c))
        info.append(
            SplineInfo(
                vehicle=veh.id,
                source="spline" if use_spline else "paper",
                status=status,
                jerk_cost=float(fig[5][i]),
                paper_jerk_cost=float(fp[5][i]),
                min_speed_mps=float(fig[0][i]),
                peak_abs_a_mps2=float(fig[1][i]),
                peak_abs_j_mps3=float(fig[2][i]),
                a_excess_mps2=float(fig[3][i]),
                j_excess_mps3=float(fig[4][i]),
                solve_time_s=float(elapsed[i]),
            )
        )
    return tuple(info), tuple(out)


def _qp(P, q, A, b, solver: str, deadline: float | None = None):
    """min ½xᵀPx + qᵀx s.t. Ax ≤ b (``P`` upper triangle); the solution or None (also when
    the ``deadline``, in ``time.perf_counter()`` seconds, has passed)."""
    if solver == "clarabel":
        import clarabel

        cones = [clarabel.NonnegativeConeT(A.shape[0])]
        # First without iterative refinement of the KKT solves, which takes about half the
        # time; the result is held to the same tolerances (Clarabel's termination test uses
        # residuals computed from the iterates, not from the linear solves). The static
        # regularisation is then lowered (1e-8 → 1e-10), else the unrefined directions
        # stall short of 1e-10 on the large relaxed QPs. A solve that does not reach
        # "Solved" that way is repeated with Clarabel's defaults (refinement on).
        usable = None  # an "AlmostSolved" fast pass, kept in case the refined one runs out
        for fast in (True, False):
            settings = clarabel.DefaultSettings()
            settings.verbose = False
            settings.tol_gap_abs = settings.tol_gap_rel = 1e-10
            settings.tol_feas = 1e-10
            if fast:
                settings.iterative_refinement_enable = False
                settings.static_regularization_constant = 1e-10
            if deadline is not None:
                left = deadline - time.perf_counter()
                if left <= 0:
                    break
                settings.time_limit = left
            sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
            if sol.status == clarabel.SolverStatus.Solved:
                return np.array(sol.x)
            if sol.status == clarabel.SolverStatus.AlmostSolved:
                usable = np.array(sol.x)
        return usable
    import osqp

    left = None if deadline is None else deadline - time.perf_counter()
    if left is not None and left <= 0:
        return None
    m = osqp.OSQP()
    m.setup(
        P,
        q,
        A,
        np.full(A.shape[0], -np.inf),
        b,
        verbose=False,
        eps_abs=1e-9,
        eps_rel=1e-9,
        max_iter=20000,
        polishing=True,
        **({} if left is None else {"time_limit": left}),
    )
    r = m.solve(raise_error=False)
    if r.info.status_val not in (1, 2):
        return None
    return np.asarray(r.x)
