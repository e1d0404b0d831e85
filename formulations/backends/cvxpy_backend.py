"""The LP/MILP through cvxpy, solved by HiGHS or Clarabel.

Slower than the direct path (cvxpy canonicalises the model on every call), but it is the
modelling layer researchers extend. ``build_time_s`` is cvxpy's compilation time.
"""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np

from traffic_opt.schedule import Status

from . import LinearProgram, LinearResult

_STATUS = {
    cp.OPTIMAL: Status.OPTIMAL,
    cp.OPTIMAL_INACCURATE: Status.OPTIMAL,
    cp.INFEASIBLE: Status.INFEASIBLE,
    cp.INFEASIBLE_INACCURATE: Status.INFEASIBLE,
    cp.USER_LIMIT: Status.TIME_LIMIT,
}


def _solve(program: LinearProgram, solver: str, time_limit_s, verbose) -> LinearResult:
    t0 = time.perf_counter()
    integer = program.integer is not None and bool(np.any(program.integer))
    if integer and solver != cp.HIGHS:
        return LinearResult(Status.ERROR, None, message=f"{solver} cannot solve integer programs")
    if integer:
        # cvxpy takes the integer columns as a tuple of index arrays (one per dimension).
        x = cp.Variable(program.n_variables, integer=(np.flatnonzero(program.integer),))
    else:
        x = cp.Variable(program.n_variables)
    cons = [x >= program.lo, x <= program.hi]
    ax = program.a @ x
    lo_fin = np.isfinite(program.row_lo)
    hi_fin = np.isfinite(program.row_hi)
    if program.n_constraints:
        if np.all(hi_fin):
            cons.append(ax <= program.row_hi)
        elif np.any(hi_fin):
            cons.append(program.a[hi_fin] @ x <= program.row_hi[hi_fin])
        if np.all(lo_fin):
            cons.append(ax >= program.row_lo)
        elif np.any(lo_fin):
            cons.append(program.a[lo_fin] @ x >= program.row_lo[lo_fin])
    prob = cp.Problem(cp.Minimize(program.c @ x), cons)
    opts = {}
    if time_limit_s is not None:
        opts["time_limit"] = float(time_limit_s)  # both HiGHS and Clarabel call it so
    if integer:  # HiGHS options by name (cvxpy passes them on); no MIP start through cvxpy
        for name in ("mip_rel_gap", "mip_abs_gap"):
            if getattr(program, name) is not None:
                opts[name] = float(getattr(program, name))
        if program.mip_max_solutions is not None:
            opts["mip_max_improving_sols"] = int(program.mip_max_solutions)
    t1 = time.perf_counter()
    try:
        prob.solve(solver=solver, verbose=verbose, **opts)
    except cp.SolverError as exc:
        return LinearResult(Status.ERROR, None, build_time_s=t1 - t0, message=str(exc))
    t2 = time.perf_counter()
    status = _STATUS.get(prob.status, Status.ERROR)
    val = None if x.value is None else np.asarray(x.value, dtype=float)
    if val is None and status == Status.OPTIMAL:
        status = Status.ERROR
    compile_s = float(getattr(prob, "compilation_time", 0.0) or 0.0)
    solver_s = prob.solver_stats.solve_time if prob.solver_stats else None
    solve_s = float(solver_s) if solver_s is not None else (t2 - t1) - compile_s
    gap = bound = float("nan")
    if integer and prob.solver_stats is not None and prob.solver_stats.extra_stats is not None:
        gap = float(getattr(prob.solver_stats.extra_stats, "mip_gap", np.nan))
        bound = float(getattr(prob.solver_stats.extra_stats, "mip_dual_bound", np.nan))
        if not np.isfinite(bound):
            bound = float("nan")
    return LinearResult(
        status=status,
        x=val,
        objective=float(prob.value) if val is not None else float("nan"),
        build_time_s=(t1 - t0) + compile_s,
        solve_time_s=solve_s,
        mip_gap=gap,
        message=str(prob.status),
        extra={"cvxpy_compile_s": compile_s, "cvxpy_overhead_s": (t2 - t1) - compile_s - solve_s},
        bound=bound,
    )


def solve_highs(program: LinearProgram, *, time_limit_s=None, verbose=False) -> LinearResult:
    return _solve(program, cp.HIGHS, time_limit_s, verbose)


def solve_clarabel(program: LinearProgram, *, time_limit_s=None, verbose=False) -> LinearResult:
    return _solve(program, cp.CLARABEL, time_limit_s, verbose)
