"""HiGHS through highspy, handing it the sparse matrices directly (no modelling layer).

This is the real-time path: no canonicalisation, one ``passModel`` and one ``run``.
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

from . import LinearProgram, LinearResult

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


def _set_basis(h: highspy.Highs, program: LinearProgram) -> None:
    """Hand HiGHS the program's starting basis (``basic_columns``, ``nonbasic_rows``); a
    basis HiGHS refuses is dropped (it then starts from its own)."""
    st = highspy.HighsBasisStatus
    col = (st.kLower, st.kBasic)
    row = (st.kBasic, st.kLower)
    basis = highspy.HighsBasis()
    basis.col_status = [col[b] for b in np.asarray(program.basic_columns, dtype=int).tolist()]
    basis.row_status = [row[b] for b in np.asarray(program.nonbasic_rows, dtype=int).tolist()]
    basis.valid = True
    if h.setBasis(basis) != highspy.HighsStatus.kOk:
        h.setBasis()  # back to HiGHS's own (logical) basis


def solve(program: LinearProgram, *, time_limit_s=None, verbose=False) -> LinearResult:
    t0 = time.perf_counter()
    a = program.a.tocsc()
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
    h.passModel(
        program.n_variables,
        program.n_constraints,
        a.nnz,
        int(highspy.MatrixFormat.kColwise),
        int(highspy.ObjSense.kMinimize),
        0.0,
        np.ascontiguousarray(program.c, dtype=float),
        np.ascontiguousarray(program.lo, dtype=float),
        np.ascontiguousarray(program.hi, dtype=float),
        np.where(np.isfinite(program.row_lo), program.row_lo, -inf),
        np.where(np.isfinite(program.row_hi), program.row_hi, inf),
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
        _set_basis(h, program)
    t1 = time.perf_counter()
    try:
        h.run()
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
    )
