"""``milp`` (beyond the paper): the globally optimal crossing order, by binaries and big-M.

Variables: the inverse speeds x = 1/v per segment (1/v_max ≤ x ≤ 1/v_min) and one binary
y_c per conflict c between vehicles a (first named) and b, y_c = 1 meaning a crosses first.
Minimise the mean travel time (1/N) Σ ℓ_k x_k subject to

    o_a(x) + clearance + margin ≤ e_b(x) + M_a,c (1 − y_c)      (a first)
    o_b(x) + clearance + margin ≤ e_a(x) + M_b,c  y_c           (b first)

where e, o are the zone entry/exit times (affine in x) and the margin is
:data:`~formulations.timing.SAFETY_MARGIN_S`. A vehicle that starts inside a zone must go
first: its y_c is fixed by its bounds.

**Big-M.** A row may be switched off only if M is at least the largest value its left side
minus its right side can take for *any* x in the box, or the relaxation would cut off
feasible schedules. Entry and exit times are sums of ℓ_k x_k with ℓ_k > 0, so that maximum
is attained at a corner of the box and is exact:

    M_a,c = max(0, r_a + Σ_{k ≤ l_a} ℓ_k / v_min,k − r_b − Σ_{k < f_b} ℓ_k / v_max,k
                  + clearance + margin)

(exit of a at its slowest, entry of b at its fastest). It is never larger than the global
horizon bound r_max + max_i Σ_k ℓ_ik / v_min,ik, and valid for every x within the bounds, so
no feasible order is excluded.

The solver works on the delay u = x − 1/v_max ≥ 0 (same model, shifted), so HiGHS's
relative MIP gap would measure the mean *delay*, not the travel time that free-flow driving
dominates. The gap is therefore set explicitly on the travel time (``mip_gap``, 1e-4 by
default: HiGHS's absolute gap is ``mip_gap`` times the free-flow mean travel time, a lower
bound of any schedule's, and its relative gap is off), the proven lower bound is reported
as ``Schedule.objective_bound`` (mean travel time, s) and ``Schedule.mip_gap`` is
``(objective − bound) / objective``; ``extra["mip_gap_delay"]`` is HiGHS's own figure. The
start order's LP optimum (``start="improve"``: ``lp``'s improved order, within a share of
the time limit; ``"heuristic"``: the precedence heuristic's) gives a valid cut-off row (the
optimum is never worse than a feasible order), is handed to HiGHS as its first incumbent (a
MIP start, with the ``direct`` backend) and is returned if the MILP finds nothing better in
time.

**Kinematic rows.** By default (``kinematic=True``), as in ``lp``, the linear drivability
rows of :func:`formulations.kinematic_rows.kinematic_constraints` are added for every vehicle that
carries ``a_max`` (they do not depend on the order), so that ``milp`` is the optimal order
for the same problem ``lp`` solves, and the yardstick of its heuristic's gap there. A problem
without limits gets none.

**Polish.** Integrality and feasibility tolerances let a row switched "on" by a y within
1e-6 of 1 slip by M·1e-6, so the order is read off the binaries and the LP for that order is
solved exactly; the result verifies. Status ``optimal`` when HiGHS proved optimality (to
``mip_gap``), ``time_limit`` with the verified incumbent and ``mip_gap`` when stopped
early, ``infeasible`` when no order admits a schedule.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.sparse as sp

from traffic_opt.errors import InfeasibleError, ProblemError
from traffic_opt.precedence import heuristic_order
from traffic_opt.problem import Problem
from traffic_opt.schedule import Schedule, Status

from . import backends
from .backends import LinearProgram
from .base import Formulation
from .candidates import order_lp_point, remaining, verified
from .kinematic_rows import kinematic_constraints
from .timing import SAFETY_MARGIN_S, bounds, conflict_times, forced_side, objective_vector

__all__ = ["MILP", "big_m", "milp_program"]


def big_m(problem: Problem, margin_s: float = SAFETY_MARGIN_S) -> np.ndarray:
    """Exact box maxima of the two disjunctive rows, shape ``(C, 2)`` (≥ 0); see the module."""
    if problem.n_conflicts == 0:
        return np.zeros((0, 2))
    ct = conflict_times(problem)
    lo, hi = bounds(problem)
    rel = ct.release
    extra = problem.clearance_time_s + margin_s
    m_a = ct.exit[0] @ hi + rel[:, 0] - ct.entry[1] @ lo - rel[:, 1] + extra
    m_b = ct.exit[1] @ hi + rel[:, 1] - ct.entry[0] @ lo - rel[:, 0] + extra
    return np.maximum(np.column_stack((m_a, m_b)), 0.0)


def milp_program(problem: Problem, cutoff_s: float | None = None,
                 kinematic: bool = False) -> LinearProgram:
    """The MILP over z = [u; y] with u = x − 1/v_max (delays) and y the order binaries.

    ``cutoff_s`` adds the row "mean travel time ≤ cutoff_s"; ``kinematic`` the kinematic
    rows (on u: A x ≤ b is A u ≤ b − A/v_max).
    """
    n, C = problem.n_segments, problem.n_conflicts
    lo, hi = bounds(problem)
    c = objective_vector(problem)
    ct = conflict_times(problem)
    rel = ct.release
    clr = problem.clearance_time_s + SAFETY_MARGIN_S
    m = big_m(problem)
    blocks, rhs = [], []
    if C:
        # a first: (o_a − e_b) x + M_a y ≤ r_b − r_a − clr + M_a
        a_rows = (ct.exit[0] - ct.entry[1]).tocsr()
        blocks.append(sp.hstack([a_rows, sp.diags(m[:, 0])]))
        rhs.append(rel[:, 1] - rel[:, 0] - clr + m[:, 0] - a_rows @ lo)
        # b first: (o_b − e_a) x − M_b y ≤ r_a − r_b − clr
        b_rows = (ct.exit[1] - ct.entry[0]).tocsr()
        blocks.append(sp.hstack([b_rows, sp.diags(-m[:, 1])]))
        rhs.append(rel[:, 0] - rel[:, 1] - clr - b_rows @ lo)
    if kinematic:
        ak, bk = kinematic_constraints(problem)
        if bk.size:
            blocks.append(sp.hstack([ak, sp.csr_matrix((bk.size, C))]))
            rhs.append(bk - ak @ lo)
    if cutoff_s is not None:
        blocks.append(sp.hstack([sp.csr_matrix(c), sp.csr_matrix((1, C))]))
        rhs.append(np.array([cutoff_s - c @ lo]))
    a = sp.vstack(blocks).tocsr() if blocks else sp.csr_matrix((0, n + C))
    row_hi = np.concatenate(rhs) if rhs else np.zeros(0)
    # Binaries in [0, 1]; an in-zone vehicle's conflict has its y fixed (it goes first).
    side = forced_side(problem)
    y_lo = np.where(side == 0, 1.0, 0.0)
    y_hi = np.where(side == 1, 0.0, 1.0)
    return LinearProgram(
        c=np.concatenate((c, np.zeros(C))),
        a=a,
        row_lo=np.full(row_hi.size, -np.inf),
        row_hi=row_hi,
        lo=np.concatenate((np.zeros(n), y_lo)),
        hi=np.concatenate((hi - lo, y_hi)),
        integer=np.concatenate((np.zeros(n, bool), np.ones(C, bool))),
    )


class MILP(Formulation):
    """Exact optimal crossing order (binaries + big-M), solved by HiGHS.

    Parameters
    ----------
    backend
        ``"highs"`` (default: cvxpy + HiGHS) or ``"direct"`` (highspy, no modelling layer:
        it takes the MIP start, and it spares the first call of a process cvxpy's import,
        about 0.4 s; the TMS's MILP of last resort uses it).
    lp_backend
        Backend of the start-order and polish LPs.
    cutoff
        Add the start order's LP optimum as an objective cut-off row.
    start
        ``"improve"`` (default): the incumbent to start from is ``lp``'s improved order
        (its budget at most a quarter of ``time_limit_s``); ``"heuristic"``: the
        precedence heuristic's order. An imposed ``order`` is used as it is.
    mip_gap
        Relative gap on the mean travel time at which the search stops (1e-4): the
        returned schedule is within this fraction of the proven bound.
    kinematic
        Add the kinematic rows of ``lp`` for vehicles that carry ``a_max`` (default, as in
        ``lp``); ``False`` gives the exact optimum of the paper's problem.
    max_solutions
        Stop the search after this many improving solutions (HiGHS's
        ``mip_max_improving_sols``; ``None``: no such limit). ``1`` asks for any feasible
        order, as fast as the search finds one: the TMS's last resort when no candidate order
        is feasible; the result then has status ``time_limit`` (not proven optimal) unless
        the first solution is proven optimal.
    time_limit_s
        Wall-clock budget of the MILP search; when it runs out the verified incumbent is
        returned with status ``time_limit`` and its ``mip_gap``. The heuristic-order and
        polish LPs (milliseconds) always run to completion.
    diagnose
        When no order admits a schedule, name the vehicles and zones, as ``lp`` does: the
        crossings of the heuristic order that cannot all be honoured (an irreducible
        infeasible set, one small LP per conflict). ``False`` only says that the MILP is
        infeasible.
    verbose
        Print HiGHS's log.
    """

    name = "milp"
    chooses_order = True

    def __init__(
        self,
        *,
        backend: str | None = None,
        lp_backend: str = "direct",
        cutoff: bool = True,
        kinematic: bool = True,
        start: str = "improve",
        mip_gap: float = 1e-4,
        max_solutions: int | None = None,
        time_limit_s: float | None = None,
        diagnose: bool = True,
        verbose: bool = False,
    ):
        super().__init__(backend=backend, time_limit_s=time_limit_s, verbose=verbose)
        self.lp_backend = lp_backend
        self.cutoff = cutoff
        self.kinematic = kinematic
        self.start = start
        self.mip_gap = mip_gap
        self.max_solutions = max_solutions
        self.diagnose = diagnose

    def _solve(self, problem: Problem, *, warm_start=None, order=None) -> Schedule:
        m = self.max_solutions  # checked here, as every option: __init__ only stores them
        if m is not None and not (isinstance(m, int) and not isinstance(m, bool) and m >= 1):
            raise ProblemError(f"must be None or an integer >= 1, got {m!r}", "max_solutions")
        backend = self.backend or "highs"
        t_start = time.perf_counter()
        deadline = None if self.time_limit_s is None else t_start + float(self.time_limit_s)
        extra: dict = {}

        # Heuristic order: its LP is the cut-off and the incumbent of last resort. It also
        # rejects two vehicles inside one zone or a cycle of forced orders (proven infeasible).
        t0 = time.perf_counter()
        h_order = heuristic_order(problem) if order is None else order
        t_heur = time.perf_counter() - t0
        t0 = time.perf_counter()
        kin = bool(self.kinematic)
        incumbent = self._start(problem, h_order, order is None, extra)
        t_lp = time.perf_counter() - t0

        t0 = time.perf_counter()
        cutoff = None
        if self.cutoff and incumbent is not None:
            # Relative slack so the incumbent's own point stays feasible through round-off.
            cutoff = incumbent.objective * (1 + 1e-7) + 1e-9
        prog = self._program(problem, cutoff, kin, incumbent)
        t_model = time.perf_counter() - t0
        res = backends.solve(prog, backend, time_limit_s=remaining(deadline),
                             verbose=self.verbose)
        n = problem.n_segments
        lo = bounds(problem)[0]
        common = dict(
            formulation=self.name,
            backend=backend,
            heuristic_time_s=t_heur,
            build_time_s=t_model + res.build_time_s,
            n_variables=prog.n_variables,
            n_constraints=prog.n_constraints,
        )
        extra.update(milp_status=res.message, mip_gap_delay=res.mip_gap,
                     milp_time_s=res.solve_time_s, heuristic_lp_time_s=t_lp)
        if res.status == Status.INFEASIBLE:
            if incumbent is not None:  # cannot be: the incumbent is feasible for the MILP
                common["solve_time_s"] = res.solve_time_s
                return _with(problem, incumbent, Status.TIME_LIMIT, float("nan"),
                             "HiGHS reported infeasibility although the heuristic order is "
                             "feasible; returning the heuristic schedule", extra, common)
            limited = any(v.a_max_mps2 is not None for v in problem.vehicles)
            rows = " and the kinematic rows (kinematic=False drops them)" if kin and limited \
                else ""
            head = (f"no crossing order admits a schedule within the speed bounds{rows} "
                    f"(the MILP is infeasible; solver: {res.message})")
            raise self._diagnosis(problem, h_order, head,
                                  "heuristic" if order is None else "given")

        # Polish: the LP of the order the binaries select.
        t0 = time.perf_counter()
        found = None
        if res.x is not None:
            y = res.x[n:]
            veh = problem.conflict_vehicles
            order_m = np.where(y > 0.5, veh[:, 0], veh[:, 1]) if veh.size else np.zeros(0, int)
            extra["milp_objective_s"] = float(objective_vector(problem) @ (res.x[:n] + lo))
            xp, _, msg = order_lp_point(problem, order_m, self.lp_backend, None, kin)
            found = verified(problem, "milp", xp, order_m)
            if found is None:
                extra["polish_message"] = f"the polish LP failed ({msg})"
        t_polish = time.perf_counter() - t0
        common["solve_time_s"] = res.solve_time_s + t_polish + t_lp
        extra["polish_time_s"] = t_polish

        best = found
        if incumbent is not None and (
            best is None or incumbent.objective < best.objective * (1 - 1e-9)
        ):
            best = incumbent
        if best is None:
            return Schedule(
                problem,
                Status.ERROR if res.status != Status.TIME_LIMIT else Status.TIME_LIMIT,
                message=f"the MILP returned no usable schedule (HiGHS: {res.message})",
                extra=extra,
                **common,
            )
        bound = float(res.bound + objective_vector(problem) @ lo)  # delay -> travel time
        if res.status == Status.OPTIMAL and not np.isfinite(bound):
            bound = best.objective * (1 - self.mip_gap)  # proven to the gap
        common["objective_bound"] = min(bound, best.objective) if np.isfinite(bound) else bound
        gap = (_travel_gap(res.mip_gap, best.objective, problem) if not np.isfinite(bound)
               else max(best.objective - bound, 0.0) / best.objective)
        extra["mip_bound_s"] = bound
        if res.status == Status.OPTIMAL and best is found:
            return _with(problem, best, Status.OPTIMAL, gap,
                         f"HiGHS: {res.message}", extra, common)
        if res.status == Status.OPTIMAL:
            # Proven optimal, yet the heuristic is strictly better after polish: only
            # round-off within the MIP gap can cause this; keep the better, verified point.
            return _with(problem, best, Status.OPTIMAL, gap,
                         "HiGHS optimal; the heuristic order's LP was marginally better",
                         extra, common)
        status = Status.TIME_LIMIT if res.status == Status.TIME_LIMIT else Status.FALLBACK
        return _with(problem, best, status, gap,
                     f"stopped early (HiGHS: {res.message}); incumbent: the {best.label} order",
                     extra, common)


    def _start(self, problem: Problem, h_order, free: bool, extra: dict):
        """The verified incumbent to start from: ``lp``'s improved order (``start=
        "improve"``, when the order is not imposed), else the LP of ``h_order``."""
        kin = bool(self.kinematic)
        if free and self.start == "improve" and problem.n_conflicts:
            from .lp import DEFAULT_BUDGET_S, LP

            budget = DEFAULT_BUDGET_S
            if self.time_limit_s is not None:
                budget = min(budget, 0.25 * float(self.time_limit_s))
            s = LP(backend=self.lp_backend, kinematic=kin, diagnose=False,
                   budget_s=budget).solve(problem)
            if s.ok:
                cand = verified(problem, "improved", 1.0 / s.speed_mps, s.order_first)
                if cand is not None:
                    extra["start_objective_s"] = cand.objective
                    return cand
        elif self.start not in ("improve", "heuristic"):
            raise ProblemError(f"expected 'improve' or 'heuristic', got {self.start!r}",
                               "start")
        x_h, _, _ = order_lp_point(problem, h_order, self.lp_backend, None, kin)
        cand = verified(problem, "heuristic", x_h, h_order)
        if cand is not None:
            extra["heuristic_objective_s"] = cand.objective
            extra["start_objective_s"] = cand.objective
        return cand

    def _program(self, problem: Problem, cutoff, kin: bool, incumbent) -> LinearProgram:
        """:func:`milp_program` with the gap of ``mip_gap`` and the incumbent as MIP start."""
        prog = milp_program(problem, cutoff, kin)
        lo = bounds(problem)[0]
        free = float(objective_vector(problem) @ lo)
        start = None
        if incumbent is not None:
            veh = problem.conflict_vehicles
            y = (incumbent.order_first == veh[:, 0]).astype(float) if veh.size else np.zeros(0)
            start = np.concatenate((np.maximum(incumbent.x - lo, 0.0), y))
        return dataclasses.replace(prog, mip_rel_gap=0.0,
                                   mip_abs_gap=float(self.mip_gap) * free, start=start,
                                   mip_max_solutions=self.max_solutions)

    def _diagnosis(self, problem: Problem, order, head: str, which: str) -> InfeasibleError:
        """The MILP's infeasibility in terms of vehicles and zones: ``head``, then the
        ``which`` (heuristic or given) order's irreducible infeasible set of crossings (when
        ``diagnose`` and the zones alone, without the kinematic rows, are infeasible for
        that order)."""
        if not (self.diagnose and problem.n_conflicts):
            return InfeasibleError(head)
        from .diagnosis import conflict_iis, infeasibility_error

        iis = conflict_iis(problem, order, self.lp_backend)
        if not iis:  # the zones are feasible for this order: the kinematic rows are not
            return InfeasibleError(head)
        why = infeasibility_error(problem, order, iis)
        return InfeasibleError(f"{head}; for the {which} order: {why}",
                               vehicles=why.vehicles, conflicts=why.conflicts)


def _travel_gap(delay_gap: float, objective: float, problem: Problem) -> float:
    """HiGHS's gap on the mean delay, re-expressed relative to the mean travel time."""
    if not np.isfinite(delay_gap):
        return float("nan")
    free = float(objective_vector(problem) @ bounds(problem)[0])
    delay = objective - free
    return float(delay_gap * delay / objective) if objective > 0 else float("nan")


def _with(problem, cand, status, gap, message, extra, common) -> Schedule:
    extra["returned"] = cand.label
    return Schedule(
        problem,
        status,
        speed_mps=1.0 / cand.x,
        order_first=cand.order_first,
        objective=cand.objective,
        mip_gap=gap if status != Status.OPTIMAL or np.isfinite(gap) else 0.0,
        message=message,
        extra=extra,
        **common,
    )
