"""The ``spline`` smoother (beyond the paper): boundary states chosen jointly by a QP.

The paper fixes every boundary state in advance (next segment's speed, zero acceleration)
and smooths each segment alone. Here the velocities and accelerations at the knots of the
paper's pieces are unknowns, and one convex QP for the fleet minimises every vehicle's
``∫ j² dt`` (relative to the paper's) with the **same knot times**: every segment entry time
``τ_k`` is kept exactly, and ``s(τ_k)`` is the arc length at the segment start. ``v ≥ 0``
and the vehicles' ``a_max`` / ``j_max`` are imposed by Bernstein coefficients (sufficient,
exact, no sampling), the limits with a priced excess, and the rows are generated lazily.
Every vehicle then gets the better of the QP's trajectory and the paper's, by exact
figures, so the result is never worse than ``paper``.

The modules: this one (:class:`SplineSmoother`), :mod:`.spline_qp` (the fleet QP, its rows
and the constraint generation) and :mod:`.spline_choice` (exact figures, spline or paper).
The formulation, the performance work and the argument why it never does worse than
``paper`` are in ``docs/spline.md``.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..polynomials import piece_jerk_cost
from .base import Smoother, SmootherResult
from .paper import paper_pieces
from .spline_budget import QPBudget
from .spline_choice import SplineInfo, choose
from .spline_qp import optimise

__all__ = ["SplineInfo", "SplineSmoother", "fleet_coefficients"]


def fleet_coefficients(pieces, vidx, vehicles, paper_cost, a_max, j_max, options, budget):
    """The fleet QP of the vehicles ``vidx`` on the knots of ``pieces``, retried vehicle by
    vehicle if it fails.

    ``pieces`` are the paper's pieces (or a relabelling of their segments, see
    :mod:`.zone_spline`); ``paper_cost``, ``a_max`` and ``j_max`` are per vehicle of
    ``vidx``; ``options`` the keyword arguments of :func:`.spline_qp.optimise` (without
    ``budget``); ``budget`` is a :class:`~.spline_budget.QPBudget` or ``None``. Returns
    ``(coeffs, ok, relaxed, elapsed, rounds, timed_out)``: the
    coefficients of the pieces of ``vidx`` (concatenated in that order; zeros where a
    vehicle's QP failed), then per vehicle of ``vidx`` whether its QP was solved, whether its
    limits were relaxed, the time and the number of solves that served it, and whether the
    rounds stopped at the budget.
    """
    V = vidx.size
    offs = pieces.offsets
    t_start = time.perf_counter()
    res = optimise(pieces, vidx, vehicles, paper_cost, a_max, j_max, budget=budget,
                   **options)
    timed_out = res.timed_out
    elapsed = np.full(V, time.perf_counter() - t_start)
    rounds = np.full(V, res.rounds)
    if res.coeffs is not None:
        return res.coeffs, np.ones(V, dtype=bool), res.relaxed, elapsed, rounds, timed_out
    counts = offs[vidx + 1] - offs[vidx]
    sub = np.concatenate(([0], np.cumsum(counts)))
    coeffs = np.zeros((int(sub[-1]), pieces.coeffs.shape[1]))
    ok = np.zeros(V, dtype=bool)
    relaxed = np.zeros(V, dtype=bool)
    for n, i in enumerate(vidx):  # retry every vehicle alone
        t_i = time.perf_counter()
        if budget is not None and budget.exhausted:
            timed_out = True
            break  # the others keep the paper's trajectory
        r1 = optimise(pieces, np.array([i]), vehicles, paper_cost[[n]], a_max[[n]],
                      j_max[[n]], budget=budget, **options)
        elapsed[n] += time.perf_counter() - t_i
        rounds[n] += r1.rounds
        timed_out = timed_out or r1.timed_out
        if r1.coeffs is not None:
            coeffs[sub[n] : sub[n + 1]], ok[n], relaxed[n] = r1.coeffs, True, r1.relaxed[0]
    return coeffs, ok, relaxed, elapsed, rounds, timed_out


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
        one iteration. A schedule whose limits cannot be met can otherwise keep the QP busy
        for seconds (measured: 14 s in one tick of the disturbed 30-AGV jam), but the result
        then depends on the machine's speed: prefer ``work_limit`` in a loop.
    work_limit
        Deterministic budget of the QP rounds (``None``: none), in work units: every solve
        is charged its solver iterations times the QP's size (nonzeros of ``P`` and ``A``
        plus unknowns and rows, :mod:`~traffic_opt.smoothing.spline_budget`), and gets only
        the iterations that are left. When it is spent the rounds stop as at
        ``time_limit_s`` (status ``"work_limit"``, ``timed_out`` true, the same safe
        choice per vehicle). The same schedule gives the same trajectories on any machine,
        however loaded. Measured on a 2-core AMD EPYC: about 70 ns of CPU time per unit on
        large QPs, so 4e6 units are about 0.28 s (the drivable TMS's budget,
        :data:`~traffic_opt.tms.manager.SPLINE_WORK_PER_PERIOD_S`).

    Notes
    -----
    :meth:`smooth` returns a :class:`~traffic_opt.smoothing.SmootherResult` whose ``info``
    is a ``tuple[SplineInfo, ...]``, one per vehicle (with the number of QP solves that
    served it), and whose ``timed_out`` says whether the rounds stopped at
    ``time_limit_s`` or ``work_limit``. The instance keeps no state between calls.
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
        work_limit: float | None = None,
    ):
        self.subdivisions = subdivisions
        self.limits = limits
        self.limit_subdivisions = limit_subdivisions
        self.solver = solver
        self.time_limit_s = time_limit_s
        self.work_limit = work_limit

    # ---- public ----------------------------------------------------------------------------

    def check_options(self) -> None:
        """Raise ``ValueError`` for an unknown solver or a bad ``time_limit_s``."""
        if self.solver not in ("clarabel", "osqp"):
            raise ValueError(f"unknown solver {self.solver!r}; use 'clarabel' or 'osqp'")
        if self.time_limit_s is not None and not (
                isinstance(self.time_limit_s, (int, float)) and self.time_limit_s > 0):
            raise ValueError(f"time_limit_s must be None or > 0, got {self.time_limit_s!r}")
        w = self.work_limit
        if w is not None and not (isinstance(w, (int, float)) and not isinstance(w, bool)
                                  and math.isfinite(w) and w > 0):
            raise ValueError(f"work_limit must be None or finite and > 0, got {w!r}")

    def fleet_inputs(self, schedule):
        """``(pieces, a_max, j_max, h, paper_cost, options)`` of the fleet QP: the paper's
        pieces, the limits per vehicle (``nan`` where none, or all without ``limits``),
        every piece's duration, the paper's ``∫ j²`` per vehicle and the keyword arguments
        of :func:`.spline_qp.optimise`."""
        pieces, _ = paper_pieces(schedule)
        vehicles = schedule.problem.vehicles
        V = len(vehicles)

        def lim(attr):
            if not self.limits:
                return np.full(V, np.nan)
            return np.array([np.nan if getattr(v, attr) is None else getattr(v, attr)
                             for v in vehicles], dtype=float)

        h_all = np.diff(np.append(pieces.knots_s, 0.0))
        h_all[pieces.offsets[1:] - 1] = pieces.t_end_s - pieces.knots_s[pieces.offsets[1:] - 1]
        paper_cost = np.add.reduceat(piece_jerk_cost(pieces.coeffs, h_all), pieces.offsets[:-1])
        options = {"subdivisions": self.subdivisions,
                   "limit_subdivisions": self.limit_subdivisions, "solver": self.solver}
        return pieces, lim("a_max_mps2"), lim("j_max_mps3"), h_all, paper_cost, options

    def smooth(self, schedule) -> SmootherResult:
        """The trajectories, one :class:`SplineInfo` per vehicle, and the time-out flag."""
        self.check_options()
        pieces, a_max, j_max, h_all, paper_cost, options = self.fleet_inputs(schedule)
        vehicles = schedule.problem.vehicles
        V = len(vehicles)
        t_start = time.perf_counter()
        deadline = None if self.time_limit_s is None else t_start + float(self.time_limit_s)
        budget = QPBudget(deadline, self.work_limit)
        coeffs, ok, relaxed, elapsed, rounds, timed_out = fleet_coefficients(
            pieces, np.arange(V), vehicles, paper_cost, a_max, j_max, options, budget)
        info, out = choose(
            pieces, h_all, coeffs, ok, relaxed, vehicles, paper_cost, a_max, j_max, elapsed,
            rounds,
        )
        if timed_out:  # the excess flags of cut rounds are not final
            # the work limit is what stopped them if it is spent (it is checked first)
            cut = "work_limit" if budget.left is not None and budget.left <= 0 else \
                "time_limit"
            info = tuple(
                dataclasses.replace(x, status=cut)
                if x.status in ("optimal", "limits_relaxed", "qp_failed") else x
                for x in info)
        return SmootherResult(out, info, timed_out, self.continuous)
