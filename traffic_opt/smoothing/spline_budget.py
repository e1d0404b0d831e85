"""What the spline smoother's QP rounds may spend in one call: wall-clock time, or work.

A wall-clock deadline (``SplineSmoother(time_limit_s=...)``) makes the result depend on the
machine's speed and load: the same schedule can be cut after three rounds on a busy machine
and get six on a quiet one. The *work limit* (``SplineSmoother(work_limit=...)``) is
deterministic instead: every QP solve is charged its interior-point (or ADMM) iterations
times the size of the QP (the nonzeros of ``P`` and ``A`` plus the unknowns and rows), which
is what one iteration's sparse factorisation and products cost to first order. The solver
gets as many iterations as the budget has left for a QP of that size, and the rounds stop
when it is spent. The same inputs then give the same rounds, iterations and trajectories on
any machine, however loaded; only the wall-clock time differs.
"""

from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["QPBudget", "solve_qp"]


class QPBudget:
    """A deadline (``time.perf_counter()`` seconds) and/or a work limit, spent by the solves.

    Parameters
    ----------
    deadline
        ``time.perf_counter()`` seconds after which no round starts and solves are cut
        (``None``: none).
    work
        Work units the solves may spend in all (iterations × QP size, see the module notes;
        ``None``: no limit).
    """

    def __init__(self, deadline: float | None = None, work: float | None = None):
        self.deadline = deadline
        self.left = None if work is None else float(work)
        self.spent_work = 0.0

    @property
    def exhausted(self) -> bool:
        """No further solve may start (the deadline has passed or the work is spent)."""
        if self.left is not None and self.left <= 0:
            return True
        return self.deadline is not None and time.perf_counter() >= self.deadline

    def iterations(self, size: int) -> int | None:
        """How many iterations a QP of ``size`` may take (``None``: no work limit)."""
        if self.left is None:
            return None
        return max(0, math.floor(self.left / max(size, 1)))

    def seconds(self) -> float | None:
        """Wall-clock seconds left (``None``: no deadline)."""
        return None if self.deadline is None else self.deadline - time.perf_counter()

    def charge(self, iterations: int, size: int, capped: bool = False) -> None:
        """Book a solve of ``iterations`` on a QP of ``size``; ``capped``: it stopped at the
        iterations the budget allowed, which spends the budget (what is left cannot finish
        a solve of that size)."""
        w = float(iterations) * max(size, 1)
        self.spent_work += w
        if self.left is not None:
            self.left = 0.0 if capped else self.left - w


def solve_qp(P, q, A, b, solver: str, budget: QPBudget | None = None):
    """min ½xᵀPx + qᵀx s.t. Ax ≤ b (``P`` upper triangle); the solution or None (also when
    the ``budget``, a :class:`~.spline_budget.QPBudget`, is spent; its iterations are
    charged to it)."""
    size = P.nnz + A.nnz + A.shape[0] + A.shape[1]  # one iteration's work, to first order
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
            if budget is not None:
                left, its = budget.seconds(), budget.iterations(size)
                if its == 0:
                    budget.charge(0, size, capped=True)
                if (left is not None and left <= 0) or its == 0:
                    break
                if left is not None:
                    settings.time_limit = left
                if its is not None:
                    settings.max_iter = min(settings.max_iter, its)
            sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
            if budget is not None:
                budget.charge(
                    sol.iterations,
                    size,
                    its is not None
                    and sol.status == clarabel.SolverStatus.MaxIterations
                    and its < clarabel.DefaultSettings().max_iter,
                )
            if sol.status == clarabel.SolverStatus.Solved:
                return np.array(sol.x)
            if sol.status == clarabel.SolverStatus.AlmostSolved:
                usable = np.array(sol.x)
        return usable
    import osqp

    left = None if budget is None else budget.seconds()
    its = None if budget is None else budget.iterations(size)
    if its == 0:
        budget.charge(0, size, capped=True)
    if (left is not None and left <= 0) or its == 0:
        return None
    limits = {} if left is None else {"time_limit": left}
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
        max_iter=20000 if its is None else min(20000, its),
        polishing=True,
        **limits,
    )
    r = m.solve(raise_error=False)
    if budget is not None:
        budget.charge(r.info.iter, size, its is not None and its < 20000 and r.info.iter >= its)
    if r.info.status_val not in (1, 2):
        return None
    return np.asarray(r.x)
