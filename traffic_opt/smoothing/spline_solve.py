"""The spline smoother's QP solve: Clarabel (interior point) or OSQP, within a deadline.

Split from :mod:`.spline_qp` (which re-exports :func:`solve_qp` and calls it through its
own name, so that tests can replace it there). The choice of settings is explained in
``docs/spline.md``.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["solve_qp"]


def solve_qp(P, q, A, b, solver: str, deadline: float | None = None):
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
