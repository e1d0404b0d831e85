"""HiGHS through highspy, handing it the sparse matrices directly (no modelling layer).

This is the real-time path: no canonicalisation, one ``passModel`` and one ``run``.

**Lazy rows** (``LinearProgram.lazy_rows``, the fixed-order LP's kinematic rows above the
checkpoint size, issue 17): the program is passed without them and solved; the lazy rows
the solution violates, with those starting within :data:`LAZY_NEIGHBOURS` columns of one
(a wait spreads over the segments around it), are added and the LP re-solved from its
basis (added rows are basic: the basis stays dual feasible, so the dual simplex goes on
from there), until none is violated. The last solution satisfies every row and is optimal
for a subset of them, hence for all. Jam, 300 AGVs: 43,000 of 759,000 kinematic rows
were needed, in two solves taking 17 s against 30 s for all rows (2-core machine, shared).
Rounds use the Devex pricing of the dual simplex: its iterations are cheaper than dual
steepest edge's on these programs (1.1 ms against 5.7 ms on a million rows), which the
rounds' restarts make count more.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time

import highspy
import numpy as np

from traffic_opt.schedule import Status

from . import LinearProgram, LinearResult, rows_near

_STATUS = {
    highspy.HighsModelStatus.kOptimal: Status.OPTIMAL,
    highspy.HighsModelStatus.kInfeasible: Status.INFEASIBLE,
    highspy.HighsModelStatus.kTimeLimit: Status.TIME_LIMIT,
    highspy.HighsModelStatus.kIterationLimit: Status.TIME_LIMIT,
    highspy.HighsModelStatus.kInterrupt: Status.TIME_LIMIT,
    # stopped at LinearProgram.mip_max_solutions: an incumbent, not proven optimal
    highspy.HighsModelStatus.kSolutionLimit: Status.TIME_LIMIT,
    # out of memory is a failed solve with HiGHS's message, not a traceback (issue 17)
    highspy.HighsModelStatus.kMemoryLimit: Status.ERROR,
}


_local = threading.local()

LAZY_NEIGHBOURS = 10  # columns either side of a violated lazy row whose lazy rows join it
LAZY_TOL = 1e-9  # a lazy row violated by less is satisfied (HiGHS's own tolerance: 1e-7)
LAZY_MAX_ROUNDS = 50  # then every remaining lazy row is added (one last solve)


@contextlib.contextmanager
def _quiet_stdout():
    """Silence fd 1 (HiGHS prints its banner from C++ when an instance is created)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _instance() -> highspy.Highs:
    """One reusable HiGHS instance per thread: creating one costs time and prints a banner."""
    h = getattr(_local, "highs", None)
    if h is None:
        try:
            with _quiet_stdout():
                h = highspy.Highs()
        except OSError:  # no usable fd 1 (rare embedded setups): accept the banner
            h = highspy.Highs()
        _local.highs = h
    else:
        h.clearModel()
        h.clearSolver()
    return h


def _set_basis(h: highspy.Highs, program: LinearProgram, rows=None) -> None:
    """Hand HiGHS the program's starting basis (``basic_columns``, ``nonbasic_rows``, of the
    rows of the mask ``rows`` when given: those passed); a basis HiGHS refuses is dropped
    (it then starts from its own)."""
    st = highspy.HighsBasisStatus
    col = (st.kLower, st.kBasic)
    row = (st.kBasic, st.kLower)
    basis = highspy.HighsBasis()
    nonbasic = np.asarray(program.nonbasic_rows, dtype=int)
    if rows is not None:
        nonbasic = nonbasic[rows]
    basis.col_status = [col[b] for b in np.asarray(program.basic_columns, dtype=int).tolist()]
    basis.row_status = [row[b] for b in nonbasic.tolist()]
    basis.valid = True
    if h.setBasis(basis) != highspy.HighsStatus.kOk:
        h.setBasis()  # back to HiGHS's own (logical) basis


def _run_lazy(h: highspy.Highs, program: LinearProgram, lazy: np.ndarray, time_limit_s,
              t_start: float) -> dict:
    """Solve, then add the violated lazy rows (and their neighbours) until none is (see the
    module); returns the figures for ``LinearResult.extra``."""
    idx = np.flatnonzero(lazy)
    al = program.a[idx].tocsr()
    lo_l, hi_l = program.row_lo[idx], program.row_hi[idx]
    added = np.zeros(idx.size, dtype=bool)
    inf = highspy.kHighsInf
    w = LAZY_NEIGHBOURS
    rounds = 0
    while True:
        h.run()
        rounds += 1
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal or added.all():
            break
        x = np.asarray(h.getSolution().col_value)
        act = al @ x
        bad = ((act > hi_l + LAZY_TOL) | (act < lo_l - LAZY_TOL)) & ~added
        if not bad.any():
            break
        if rounds >= LAZY_MAX_ROUNDS:
            bad = ~added
        else:  # the lazy rows starting within w columns of a violated one
            bad = rows_near(al, bad, w) & ~added
        new = np.flatnonzero(bad)
        sub = al[new]
        h.addRows(new.size, np.where(np.isfinite(lo_l[new]), lo_l[new], -inf),
                  np.where(np.isfinite(hi_l[new]), hi_l[new], inf), sub.nnz,
                  sub.indptr[:-1].astype(np.int32), sub.indices.astype(np.int32),
                  sub.data.astype(float))
        added[new] = True
        if time_limit_s is not None:
            left = float(time_limit_s) - (time.perf_counter() - t_start)
            h.setOptionValue("time_limit", max(left, 1e-3))
    return {"lazy_rounds": rounds, "lazy_rows_added": int(added.sum()),
            "lazy_rows": int(idx.size)}


def solve(program: LinearProgram, *, time_limit_s=None, verbose=False) -> LinearResult:
    t0 = time.perf_counter()
    lazy = None
    if program.lazy_rows is not None and program.integer is None:
        lazy = np.asarray(program.lazy_rows, dtype=bool)
        if not lazy.any():
            lazy = None
    a_rows = program.a if lazy is None else program.a[~lazy]
    row_lo = program.row_lo if lazy is None else program.row_lo[~lazy]
    row_hi = program.row_hi if lazy is None else program.row_hi[~lazy]
    a = a_rows.tocsc()
    inf = highspy.kHighsInf
    integer = program.integer is not None and bool(np.any(program.integer))
    integrality = (
        np.asarray(program.integer, dtype=np.int32)  # 1 = HighsVarType.kInteger
        if integer
        else np.zeros(program.n_variables, dtype=np.int32)
    )
    h = _instance()
    h.resetOptions()
    h.setOptionValue("output_flag", bool(verbose))
    limit = highspy.kHighsInf if time_limit_s is None else float(time_limit_s)
    h.setOptionValue("time_limit", limit)
    # Presolve costs more than it saves on these LPs (dense prefix-sum rows): measured with
    # the same optima, off is 7x faster on 30 crossing vehicles (6.2 → 0.9 ms) and 6x on the
    # 30-AGV jam (169 → 28 ms). MILPs keep it: their search needs the reductions.
    h.setOptionValue("presolve", "on" if integer else "off")
    if integer:
        if program.mip_rel_gap is not None:
            h.setOptionValue("mip_rel_gap", float(program.mip_rel_gap))
        if program.mip_abs_gap is not None:
            h.setOptionValue("mip_abs_gap", float(program.mip_abs_gap))
        if program.mip_max_solutions is not None:
            h.setOptionValue("mip_max_improving_sols", int(program.mip_max_solutions))
    # The array overload of passModel: numpy buffers go straight in (assigning the fields of
    # a HighsLp copies element by element, 4x slower on the 30-AGV jam).
    if lazy is not None:
        h.setOptionValue("simplex_dual_edge_weight_strategy", 1)  # Devex (see the module)
    h.passModel(
        program.n_variables,
        a.shape[0],
        a.nnz,
        int(highspy.MatrixFormat.kColwise),
        int(highspy.ObjSense.kMinimize),
        0.0,
        np.ascontiguousarray(program.c, dtype=float),
        np.ascontiguousarray(program.lo, dtype=float),
        np.ascontiguousarray(program.hi, dtype=float),
        np.where(np.isfinite(row_lo), row_lo, -inf),
        np.where(np.isfinite(row_hi), row_hi, inf),
        a.indptr.astype(np.int32),
        a.indices.astype(np.int32),
        a.data.astype(float),
        integrality,
    )
    if integer and program.start is not None:
        # A MIP start: HiGHS checks it (rounding the integers) and keeps it as its first
        # incumbent if it is feasible.
        start = np.ascontiguousarray(program.start, dtype=float)
        h.setSolution(int(start.size), np.arange(start.size, dtype=np.int32), start)
    if not integer and program.basic_columns is not None:
        _set_basis(h, program, None if lazy is None else ~lazy)
    t1 = time.perf_counter()
    extra = {}
    try:
        if lazy is None:
            h.run()
        else:
            extra = _run_lazy(h, program, lazy, time_limit_s, t1)
    except MemoryError:  # a bad_alloc inside HiGHS: a status, like its own memory limit
        return LinearResult(status=Status.ERROR, x=None, build_time_s=t1 - t0,
                            solve_time_s=time.perf_counter() - t1,
                            message="HiGHS ran out of memory")
    t2 = time.perf_counter()
    model_status = h.getModelStatus()
    status = _STATUS.get(model_status, Status.ERROR)
    info = h.getInfo()
    x = None
    gap = bound = float("nan")
    if integer:
        gap = float(info.mip_gap)
        bound = float(info.mip_dual_bound)
        if not np.isfinite(bound):
            bound = float("nan")
    if info.primal_solution_status == 2:  # kSolutionStatusFeasible
        x = np.array(h.getSolution().col_value)
    if status in (Status.OPTIMAL, Status.TIME_LIMIT) and x is None:
        status = Status.ERROR if status == Status.OPTIMAL else Status.TIME_LIMIT
    return LinearResult(
        status=status,
        x=x,
        objective=float(info.objective_function_value) if x is not None else float("nan"),
        build_time_s=t1 - t0,
        solve_time_s=t2 - t1,
        mip_gap=gap,
        message=h.modelStatusToString(model_status),
        bound=bound,
        extra=extra,
    )
