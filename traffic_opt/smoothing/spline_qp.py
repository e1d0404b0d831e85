"""The spline smoother's fleet QP: unknown knot states, exact jerk cost, Bernstein rows.

The QP of several vehicles is block diagonal (they share no unknowns), built and solved on
the flat piece arrays of :class:`~traffic_opt.smoothing.paper.Pieces`. :func:`optimise` runs
the constraint generation (rows added where the last solution violates them), :class:`FleetQP`
holds the cost and assembles the rows, :func:`~.spline_budget.solve_qp` calls Clarabel (or
OSQP) within the call's budget. The design and the measurements behind it are in
``docs/spline.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from ..polynomials import bernstein_matrix, bernstein_values, power_scale
from . import fixfix
from .paper import Pieces
from .spline_budget import QPBudget, solve_qp

__all__ = ["FleetQP", "FleetSolution", "RowGroup", "optimise", "solve_qp"]

_LEVELS = (2, 4, 8, 16, 32)  # sub-intervals tried per piece for the v ≥ 0 certificate
_MAX_ROUNDS = 12  # constraint-generation rounds
_V_SLACK = 1e-12  # Bernstein coefficients of v may be this negative (rounding of a rest end)
_PENALTY = 1e4  # W: price of a relative excess over a limit, in units of the paper's ∫ j²
_RELAXED_RTOL = 1e-7  # an excess above this share of the limit means "limits_relaxed"
# Rows are added one Bernstein coefficient at a time (only the violated ones; whole pieces
# would triple the rows of the typical QP); for a vehicle over a limit, whole pieces plus
_NEIGHBOURS = 2  # this many neighbours on each side (see :func:`optimise`)
_EXCESS_RTOL = 1e-4  # a minimised excess is resolved to this share of the limit


def _bernstein_rows(scale: np.ndarray, der: int, m: int) -> np.ndarray:
    """``(k, m·(6−der), 6)``: the linear map of :func:`.bernstein_values`, piece by piece."""
    return bernstein_matrix(der, m)[None, :, :] * scale[:, None, :]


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
class RowGroup:
    """Bernstein rows ``sign · B_m(d^der s) ≤ bound (+ e)`` of some pieces, one ``m``.

    :func:`optimise` switches rows on (``act``) round by round; :meth:`FleetQP.solve`
    imposes the active ones.
    """

    der: int
    sign: float
    key: str | None  # None (v ≥ 0), "a" or "j"
    m: int
    pk: np.ndarray  # (k,) piece indices
    bound: np.ndarray  # (k,)
    act: np.ndarray  # (k, m·(6−der)) bool: rows present in the QP


class FleetQP:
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
        # A rest node (a stop-and-turn) is a knot with v = a = 0 fixed, as at the path end.
        seg_off = np.concatenate(([0], np.cumsum([v.n_segments for v in vehicles])))
        rest_seg = np.concatenate([seg_off[i] + vehicles[i].stop_boundaries for i in vidx])
        rest = start[seg_start & np.isin(seg, rest_seg)]
        val[rest, 1:] = 0.0
        free[rest, 1:] = False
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
        """:func:`.power_scale` of all pieces (cached: the powers are a hot spot)."""
        if der not in self._scale:
            self._scale[der] = power_scale(self.h, der)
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

    def solve(self, groups: list[RowGroup], solver: str,
              budget: QPBudget | None = None) -> np.ndarray | None:
        """The QP with the active rows of ``groups``; x with the excess columns, or None.

        Solved on the reduced unknowns (:meth:`reduce`) when possible, else (or when that
        solve fails) on all of them, within ``budget``.
        """
        (rr, cc, vv), b, pieces = self._rows(groups)
        m = b.size
        q = np.zeros(self.ncol)
        q[: self.n] = self.q
        for key, lim in (("a", self.a_max), ("j", self.j_max)):
            has = self.ecol[key] >= 0
            q[self.ecol[key][has]] = _PENALTY / lim[has]
        red = self.reduce(pieces)
        if red is not None:
            S, Pt, qt, back = red
            ns, ne = S.size, self.ncol - self.n
            col = np.empty(self.ncol, dtype=np.int64)  # column of every unknown in S, or e
            col[S] = np.arange(ns)
            col[self.n :] = ns + np.arange(ne)
            A = sps.csc_matrix((vv, (rr, col[cc])), shape=(m, ns + ne))
            z = solve_qp(Pt, np.concatenate((qt, q[self.n :])), A, b, solver, budget)
            if z is not None:
                return back(z[:ns], z[ns:])
        A = sps.csc_matrix((vv, (rr, cc)), shape=(m, self.ncol))
        return solve_qp(self._p_matrix(full=False), q, A, b, solver, budget)

    def _rows(self, groups: list[RowGroup]):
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
            # (rows on s itself: the local positions are relative to self.ref)
            b = g.bound[pa][kk] - np.einsum("rj,rj->r", R, self.lfix[pc]) - (
                g.sign * self.ref[pc] if g.der == 0 else 0.0)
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

    def reduce(self, pieces: np.ndarray):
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


@dataclass(frozen=True, eq=False)
class FleetSolution:
    """What :func:`optimise` found.

    Attributes
    ----------
    coeffs
        ``(P, 6)`` quintic coefficients of the vehicles' pieces, ``None`` if a solve failed.
    relaxed
        ``(V,)``: the vehicle's minimised excess over a limit is not zero (``None`` with
        ``coeffs``).
    rounds
        Number of solves (the first, unconstrained one included).
    timed_out
        Whether the rounds stopped at the budget (deadline or work limit).
    """

    coeffs: np.ndarray | None
    relaxed: np.ndarray | None
    rounds: int
    timed_out: bool


def optimise(pieces, vidx, vehicles, paper_cost, a_max, j_max, *, subdivisions,
             limit_subdivisions, solver, budget=None, knot_rows=None) -> FleetSolution:
    """Constraint generation on the fleet QP of the vehicles ``vidx``.

    Parameters
    ----------
    pieces
        The paper smoother's pieces of all vehicles (its knots are the QP's).
    vidx
        Problem indices of the vehicles to optimise together.
    vehicles, paper_cost, a_max, j_max
        All vehicles; per vehicle of ``vidx``: the paper's ``∫ j²`` and the limits
        (``nan`` where none).
    subdivisions, limit_subdivisions, solver
        As in :class:`~traffic_opt.smoothing.spline.SplineSmoother`.
    budget
        A :class:`~.spline_budget.QPBudget` (or ``None``): once it is spent the rounds stop
        with the last round's solution (a relaxation: :func:`.spline_choice.choose` checks
        it exactly).
    knot_rows
        ``None`` or ``[(sign, pk, S)]``: ``sign · s ≤ sign · S`` on the pieces ``pk`` (flat
        in ``pieces``), hard rows as ``v ≥ 0`` (:mod:`.zone_spline`'s position bounds).

    Returns
    -------
    FleetSolution
        ``coeffs`` is ``None`` if a solve failed.
    """
    qp = FleetQP(pieces, vidx, vehicles, paper_cost, a_max, j_max)
    P = qp.P
    # v ≥ 0: per piece the fewest sub-intervals whose Bernstein test certifies the
    # paper's piece, so that the paper's trajectory stays a feasible point
    m_v = np.full(P, subdivisions)
    for m in (lv for lv in _LEVELS if lv >= subdivisions):
        rows = np.flatnonzero(m_v == m)
        if rows.size == 0 or m == _LEVELS[-1]:
            break
        b = bernstein_values(qp.paper_coeffs[rows], qp.scale(1)[rows], 1, m)
        m_v[rows[b.min(axis=0) < -_V_SLACK]] = 2 * m
    groups = []
    for lv in np.unique(m_v):
        pk = np.flatnonzero(m_v == lv)
        groups.append(RowGroup(1, -1.0, None, int(lv), pk, np.full(pk.size, _V_SLACK),
                               np.zeros((pk.size, 5 * int(lv)), dtype=bool)))
    for der, lim, key in ((2, a_max, "a"), (3, j_max, "j")):
        pk = np.flatnonzero(np.isfinite(lim[qp.pveh]))
        if pk.size:
            m = limit_subdivisions
            for sg in (1.0, -1.0):
                groups.append(RowGroup(der, sg, key, m, pk, lim[qp.pveh[pk]],
                                       np.zeros((pk.size, m * (6 - der)), dtype=bool)))
    for sg, pk, pos in knot_rows or ():  # the pieces of vidx (qp.sel, sorted) get rows
        on = np.isin(pk, qp.sel)
        pk, pos = np.searchsorted(qp.sel, pk[on]), sg * np.asarray(pos, dtype=float)[on]
        groups.append(RowGroup(0, sg, None, 1, pk, pos, np.zeros((pk.size, 6), dtype=bool)))
    x = qp.stationary()
    rounds, timed_out = 1, False
    if x is None:
        return FleetSolution(None, None, rounds, timed_out)
    for _ in range(_MAX_ROUNDS):
        coeffs = qp.coefficients(x)
        exc = {key: qp.excess(x, key)[qp.pveh] for key in ("a", "j")}
        grew = False
        vals = {}  # the a / j groups of both signs share their Bernstein values
        for g in groups:
            if (g.der, g.m, id(g.pk)) not in vals:
                b = bernstein_values(coeffs[g.pk], qp.scale(g.der)[g.pk], g.der, g.m)
                vals[g.der, g.m, id(g.pk)] = b, b.max(axis=0), b.min(axis=0)
            b, bmax, bmin = vals[g.der, g.m, id(g.pk)]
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
        if budget is not None and budget.exhausted:
            timed_out = True
            break
        x_new = qp.solve(groups, solver, budget)
        rounds += 1
        if x_new is None:
            if budget is not None and budget.exhausted:
                timed_out = True
                break
            return FleetSolution(None, None, rounds, timed_out)
        x = x_new
    relaxed = np.zeros(qp.V, dtype=bool)
    for key, lim in (("a", a_max), ("j", j_max)):
        with np.errstate(invalid="ignore"):
            relaxed |= qp.excess(x, key) > _RELAXED_RTOL * np.nan_to_num(lim, nan=np.inf)
    return FleetSolution(qp.coefficients(x), relaxed, rounds, timed_out)
