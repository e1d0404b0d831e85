"""``lp``: the paper's linear program for a fixed crossing order.

Variables x = 1/v per segment; minimise the mean travel time (1/N) Σ ℓ_k x_k subject to
1/v_max ≤ x ≤ 1/v_min and, per conflict, "the first vehicle leaves the zone (plus the
clearance time) before the second enters". Unless an order is imposed, the order is the
precedence-graph heuristic's improved within a budget (``ordering="improve"``, the default,
issue 22: the heuristic alone was 12–57 % above the optimum on 20–30-AGV warehouses): the
search of :mod:`formulations.order_search` runs on a relaxation of this LP, starting from
the heuristic's order, first-come-first-served per encounter and a warm start's order, and
the LP of the best order it finds is returned if it verifies and is provably no worse than
the start's. ``ordering="heuristic"`` is the paper's LP exactly.

For every vehicle that carries an acceleration limit the default adds the linear kinematic
rows of :func:`formulations.kinematic_rows.kinematic_constraints` (``kinematic=True``), so that the
schedule can be smoothed within the limit; without limits, or with ``kinematic=False``, the
program is exactly the paper's.

With ``lexicographic=True`` a second LP follows: keep the mean travel time within
(1 + epsilon)·T* of the first stage's optimum T* and minimise the total variation
Σ |x_k − x_{k+1}| of the inverse speeds along every path (auxiliary variables d_k ≥ ±(x_k −
x_{k+1})), which spreads a wait over many segments instead of one.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.sparse as sp

from traffic_opt.errors import ProblemError
from traffic_opt.precedence import fcfs_order, heuristic_order, zone_sequences
from traffic_opt.problem import Problem
from traffic_opt.schedule import Schedule, Status
from traffic_opt.verification import verify

from . import backends
from .backends import LinearProgram, rows_near
from .backends.highs_direct import LAZY_NEIGHBOURS
from .base import Formulation
from .checkpoints import checkpoint_rows, use_checkpoints
from .kinematic_rows import MIN_JERK_ACCEL_SHARE, kinematic_constraints
from .order_search import Relaxation, search
from .timing import bounds, objective_vector, order_constraints

__all__ = ["DEFAULT_BUDGET_S", "DIAGNOSE_MAX_CONFLICTS", "LAZY_HINT_MIN_ROWS", "LP", "ORDERINGS",
           "lp_time_estimate_s", "order_lp"]

ORDERINGS = ("improve", "heuristic")  # the values of ``LP(ordering=...)``
DEFAULT_BUDGET_S = 0.2  # ``LP(budget_s=...)``: the order improvement's wall-clock budget
# The infeasibility diagnosis (one LP per pairwise conflict, on dense rows) runs up to this
# many conflicts: at 200 jam AGVs (2 million pairs) its rows alone exceeded the memory.
DIAGNOSE_MAX_CONFLICTS = 20_000
# ``order_lp(lazy_hint=...)`` applies from this many kinematic rows: it saves a re-solve of
# the LP, 8 s of 17 at 300 jam AGVs (762,000 rows) but 0.1 s at 100 (91,000), where it
# only changes which of the equally fast optima HiGHS returns (the spline smoother then
# kept one vehicle 3.7 % over a_max).
LAZY_HINT_MIN_ROWS = 250_000


def lp_time_estimate_s(problem: Problem, kinematic_rows: bool) -> float:
    """A rough, conservative estimate of the direct-HiGHS LP's wall time (build and solve),
    for the share of ``budget_s`` to leave it: about 25 µs per segment with kinematic rows
    and 4 µs without (measured on 20–30-AGV warehouses and grids, 2-core machine), at least
    5 ms."""
    return max((25e-6 if kinematic_rows else 4e-6) * problem.n_segments, 5e-3)


def order_lp(
    problem: Problem,
    order_first: np.ndarray,
    *,
    kinematic: bool = False,
    a_max_mps2: float | None = None,
    ratio_share=MIN_JERK_ACCEL_SHARE,
    rigid_share=None,
    ends_share=MIN_JERK_ACCEL_SHARE,
    reference: np.ndarray | None = None,
    fixed: np.ndarray | None = None,
    reference_weight: float = 0.0,
    all_pairs: bool = False,
    checkpoints: bool | None = None,
    lazy_hint: np.ndarray | None = None,
) -> LinearProgram:
    """The stage-1 LP for a fixed order (shared with the polish step of ``qp``/``nlp``).

    The order rows are those between *consecutive* occupancies of every zone whose order is
    a sequence (:func:`traffic_opt.precedence.zone_sequences`: a zone of k occupancies needs
    at most k − 1 rows, the other pairs follow by transitivity), and all pairs of any other
    zone; ``all_pairs=True`` writes one row per pairwise conflict (the same feasible set and
    optimum, for the exactness tests).

    ``checkpoints`` writes the order rows through checkpoint times
    (:mod:`formulations.checkpoints`: free variables appended after ``x``, the entry times
    every few segments, with their equality rows and a starting basis): the same optimum
    with a fraction of the nonzeros. ``None`` (default) applies
    :func:`formulations.checkpoints.use_checkpoints` (more than 250,000 nonzeros in the
    dense rows); ``False`` the dense rows, whose every variable is a segment's ``x``.
    The checkpoint form marks the kinematic rows lazy (``LinearProgram.lazy_rows``: the
    ``direct`` backend adds them where a solution violates them); ``lazy_hint``, a flat
    ``x`` near the optimum (the order search's relaxation), makes the rows it violates,
    and their neighbours, part of the program from the start (one re-solve fewer), from
    :data:`LAZY_HINT_MIN_ROWS` kinematic rows on.

    With ``kinematic`` the rows of :func:`formulations.kinematic_rows.kinematic_constraints` are
    added (vehicles without their own ``a_max`` use ``a_max_mps2``; the ratio rows allow
    ``ratio_share`` of a_max).

    ``reference`` (flat, NaN where there is none) is a plan the receding-horizon TMS keeps
    feasible and preferred (the previous plan's continuation, see ``TMS(continuation=True)``):

    * every kinematic row that lies wholly on reference segments and that the reference
      violates is relaxed to the reference's value (the reference is already being driven);
    * the segments of the boolean mask ``fixed`` are fixed at the reference (clipped to the
      bounds, which the caller is expected to have widened to contain it);
    * with ``reference_weight > 0`` the objective gets ``weight · Σ c_k |x_k − x̂_k|`` over
      the reference segments, through auxiliary variables ``d ≥ ±(x − x̂)`` appended after
      ``x``: the program then has more variables than segments (``x`` is the first
      ``problem.n_segments``). A small weight only breaks the LP's ties (a wait can be
      spread over the segments before a zone in many equally fast ways) towards the plan
      being executed, so that the schedule does not jump from tick to tick.
    """
    pairs = None if all_pairs else zone_sequences(problem, order_first).links
    n = problem.n_segments
    if checkpoints is None:
        checkpoints = use_checkpoints(problem, order_first, pairs)
    cp = checkpoint_rows(problem, order_first, pairs) if checkpoints else None
    a, b = (cp.a, cp.b) if cp else order_constraints(problem, order_first, pairs=pairs)
    width = a.shape[1]  # x, then the checkpoint times
    lo, hi = bounds(problem)
    c = objective_vector(problem)
    if kinematic:
        ak, bk = kinematic_constraints(problem, a_max_mps2, ratio_share=ratio_share,
                                       rigid_share=rigid_share, ends_share=ends_share)
    else:
        ak, bk = sp.csr_matrix((0, n)), np.zeros(0)
    xr = None if reference is None else np.asarray(reference, dtype=float)
    if xr is not None and xr.shape != (n,):
        raise ValueError(f"reference must have shape ({n},), got {xr.shape}")
    has = None if xr is None else np.isfinite(xr)
    xh = None if xr is None else np.where(has, xr, 0.0)
    if xr is not None and bk.size:
        on_ref = np.asarray(ak[:, ~has].getnnz(axis=1) == 0).ravel()
        value = ak @ xh
        relax = on_ref & (value > bk)
        bk = np.where(relax, value, bk)
    if xr is not None and fixed is not None:
        fix = np.asarray(fixed, dtype=bool) & has
        x_fix = np.clip(xh, lo, hi)
        lo, hi = np.where(fix, x_fix, lo), np.where(fix, x_fix, hi)
    if width > n:
        ak = sp.hstack([ak, sp.csr_matrix((ak.shape[0], width - n))])
    # Large programs (those of the checkpoint form) leave the kinematic rows to be added
    # where a solution violates them: 6 % of them at 300 jam AGVs (backends/highs_direct).
    lazy_k = np.full(bk.size, bool(cp))
    if cp and lazy_hint is not None and bk.size >= LAZY_HINT_MIN_ROWS:
        hint = np.asarray(lazy_hint, dtype=float)
        if hint.shape == (n,) and np.all(np.isfinite(hint)):
            ak_x = sp.csr_matrix(ak[:, :n])
            bad = ak_x @ hint > bk + 1e-9
            lazy_k &= ~rows_near(ak_x, bad, LAZY_NEIGHBOURS)
    lazy = np.concatenate((np.zeros(b.size, dtype=bool), lazy_k))
    a, b = sp.vstack([a, ak]).tocsr(), np.concatenate((b, bk))
    row_lo = np.full(b.size, -np.inf)
    basic = nonbasic = None
    if cp:  # the checkpoint times: free, defined by equality rows, basic at the start
        a = sp.vstack([a, cp.chain]).tocsr()
        row_lo, b = np.concatenate((row_lo, cp.chain_rhs)), np.concatenate((b, cp.chain_rhs))
        p = cp.n_checkpoints
        c = np.concatenate((c, np.zeros(p)))
        lo, hi = np.concatenate((lo, np.full(p, -np.inf))), np.concatenate((hi, np.full(p, np.inf)))
        basic = np.arange(width) >= n
        nonbasic = np.arange(b.size) >= b.size - p
        lazy = np.concatenate((lazy, np.zeros(p, dtype=bool)))
    if xr is not None and reference_weight > 0 and has.any():
        idx = np.flatnonzero(has)
        m = idx.size
        pick = sp.csr_matrix((np.ones(m), (np.arange(m), idx)), shape=(m, width))
        a, b = _abs_rows(a, b, pick, xh[idx])  # d ≥ |x − x̂|
        row_lo = np.concatenate((row_lo, np.full(2 * m, -np.inf)))
        c = np.concatenate((c, reference_weight * c[idx]))
        lo, hi = np.concatenate((lo, np.zeros(m))), np.concatenate((hi, np.full(m, np.inf)))
        lazy = np.concatenate((lazy, np.zeros(2 * m, dtype=bool)))
        if cp:
            basic = np.concatenate((basic, np.zeros(m, dtype=bool)))
            nonbasic = np.concatenate((nonbasic, np.zeros(2 * m, dtype=bool)))
    return LinearProgram(c=c, a=a, row_lo=row_lo, row_hi=b, lo=lo, hi=hi,
                         basic_columns=basic, nonbasic_rows=nonbasic,
                         lazy_rows=lazy if lazy.any() else None)


def _abs_rows(a: sp.csr_matrix, b: np.ndarray, m_mat: sp.csr_matrix, target: np.ndarray):
    """``A x ≤ b`` extended by new variables d (one per row of ``m_mat``, appended after the
    columns of ``a``) with ``d ≥ |M x − t|``: rows ``M x − d ≤ t`` and ``−M x − d ≤ −t``."""
    m = m_mat.shape[0]
    eye = sp.identity(m, format="csr")
    a = sp.vstack([sp.hstack([a, sp.csr_matrix((a.shape[0], m))]),
                   sp.hstack([m_mat, -eye]), sp.hstack([-m_mat, -eye])]).tocsr()
    return a, np.concatenate((b, target, -target))


def _variation_lp(problem: Problem, stage1: LinearProgram, bound: float) -> LinearProgram:
    """Stage 2: min Σ d  s.t. stage-1 constraints, c x ≤ bound, d ≥ ±(x_k − x_{k+1}).

    Stage 1's columns (``x`` and any checkpoint times) and rows come first, as they are."""
    width = stage1.n_variables
    same = np.flatnonzero(problem.segment_vehicle[1:] == problem.segment_vehicle[:-1])
    m = same.size
    diff = sp.csr_matrix(
        (np.concatenate((np.ones(m), -np.ones(m))),
         (np.concatenate((np.arange(m), np.arange(m))), np.concatenate((same, same + 1)))),
        shape=(m, width),
    )
    budget = sp.vstack([stage1.a, sp.csr_matrix(stage1.c)]).tocsr()  # …, c x ≤ bound
    a, b = _abs_rows(budget, np.concatenate((stage1.row_hi, [bound])), diff, np.zeros(m))
    basic = nonbasic = None
    if stage1.basic_columns is not None:  # stage 1's starting basis stays dual feasible
        basic = np.concatenate((stage1.basic_columns, np.zeros(m, dtype=bool)))
        nonbasic = np.concatenate((stage1.nonbasic_rows, np.zeros(2 * m + 1, dtype=bool)))
    return LinearProgram(
        c=np.concatenate((np.zeros(width), np.ones(m))),
        a=a,
        row_lo=np.concatenate((stage1.row_lo, np.full(2 * m + 1, -np.inf))),
        row_hi=b,
        lo=np.concatenate((stage1.lo, np.zeros(m))),
        hi=np.concatenate((stage1.hi, np.full(m, np.inf))),
        basic_columns=basic,
        nonbasic_rows=nonbasic,
    )


class LP(Formulation):
    """The linear program for a fixed crossing order (paper §II).

    Parameters
    ----------
    backend
        ``"direct"`` (default: the sparse matrices handed to HiGHS through highspy, for the
        real-time loop), ``"highs"`` (cvxpy + HiGHS) or ``"clarabel"`` (cvxpy + Clarabel).
    lexicographic
        Add the stage-2 LP that minimises the total variation of the inverse speeds.
    epsilon
        Relative slack on the mean travel time allowed in stage 2.
    kinematic
        Add linear drivability rows for every vehicle with an acceleration limit
        (``Vehicle.a_max_mps2``, ``a_max`` in problem.json, 1.0 m/s² by default in the
        geometric scenarios): consecutive speeds within a ratio derived from a_max, no deep
        one-segment dips, acceleration from the start state and braking to rest at the path
        ends (see :func:`formulations.kinematic_rows.kinematic_constraints`). On by default
        (issue 6: the one-stage LP's plans need 10–70 m/s² where a forklift has 1). A problem whose
        vehicles carry no limit gets no rows, i.e. exactly the paper's LP; ``False`` gives
        the paper's LP on every problem (3.6–10 % shorter mean travel time on the warehouse
        scenarios, about 4× faster, and not drivable).
    a_max_mps2
        Acceleration limit for vehicles that carry none (only with ``kinematic``): with it,
        every vehicle gets rows.
    ratio_share, rigid_share, ends_share
        Shares of a_max (only with ``kinematic``; each one for all vehicles or a sequence
        of one per vehicle): of the ratio rows between consecutive speeds, of the ratio
        rows at the rigid boundaries (two kept boundaries in a row, see
        :func:`formulations.kinematic_rows.rigid_boundaries`; ``None``: ``ratio_share``)
        and of the start and stop rows. The defaults, the min-jerk share 0.69, are what
        the ``spline`` smoother needs, which keeps every segment time. The ``zone_spline``
        smoother keeps only the zone-boundary times and can take the whole a_max where a
        vehicle has room: :func:`traffic_opt.drivable.drivable_plan` starts there and
        lowers the shares vehicle by vehicle (``python -m benchmarks.drivability
        --zones``). The order search's relaxation (``ordering="improve"``) keeps the
        default start and stop rows whatever ``ends_share`` says.
    diagnose
        For an infeasible order, find the zones that make it so (an IIS by deletion, in
        ``schedule.diagnosis``; seconds on large problems, and skipped, as the message
        says, above :data:`DIAGNOSE_MAX_CONFLICTS` pairwise conflicts, where the deletion
        filter's one LP per conflict would take hours). ``False`` returns the
        ``infeasible`` schedule at once, for callers that try several orders (the TMS).
    ordering
        ``"improve"`` (default): the crossing order of the precedence heuristic (or of a
        ``warm_start``) improved within the budget by :func:`formulations.order_search.search`;
        ``"heuristic"``: the heuristic's order, the paper's LP exactly. An imposed ``order``
        is always solved as it is.
    budget_s
        Wall-clock budget of the improvement (0.2 s; ``None``: none). The search stops when
        what is left is the estimated time of the LP (:func:`lp_time_estimate_s`, at most
        half the budget), then the LP of the order found is solved (and, when that LP is
        not provably no worse than the start's, the start's too). ``0`` gives the
        heuristic's schedule.
    max_evaluations
        A deterministic budget (``None``: none): relaxation evaluations of the search
        (0.2–1 ms each on 20–30 AGVs). With ``budget_s=None`` the result depends on the
        problem alone, not on the machine.
    time_limit_s, verbose
        See :class:`~formulations.base.Formulation`.

    Notes
    -----
    ``solve(problem, reference=...)`` takes a :class:`~formulations.Reference`, passed to
    :func:`order_lp` (the kinematic rows it violates are relaxed to it, its ``fixed``
    segments held, ``weight`` the tie-break towards it); with ``lexicographic`` its rows and
    fixed segments bound stage 2 too, whose total variation replaces the tie-break there.

    ``solve(problem, warm_start=schedule)`` with ``ordering="improve"``: a verified schedule
    *of this problem* (the same object) whose order starts the search, and which is returned
    unless a better verified one is found (the TMS passes the previous tick's order this
    way, see :attr:`improves_order`). The search's figures are in ``schedule.extra`` (keys
    ``order_*``); its time counts in ``heuristic_time_s``.
    """

    name = "lp"
    chooses_order = False
    accepts_reference = True

    def __init__(
        self,
        *,
        backend: str | None = None,
        lexicographic: bool = False,
        epsilon: float = 0.01,
        kinematic: bool = True,
        a_max_mps2: float | None = None,
        ratio_share=MIN_JERK_ACCEL_SHARE,
        rigid_share=None,
        ends_share=MIN_JERK_ACCEL_SHARE,
        diagnose: bool = True,
        ordering: str = "improve",
        budget_s: float | None = DEFAULT_BUDGET_S,
        max_evaluations: int | None = None,
        time_limit_s: float | None = None,
        verbose: bool = False,
    ):
        super().__init__(backend=backend, time_limit_s=time_limit_s, verbose=verbose)
        self.lexicographic = lexicographic
        self.epsilon = epsilon
        self.kinematic = kinematic
        self.a_max_mps2 = a_max_mps2
        self.ratio_share = ratio_share
        self.rigid_share = rigid_share
        self.ends_share = ends_share
        self.diagnose = diagnose
        self.ordering = ordering
        self.budget_s = budget_s
        self.max_evaluations = max_evaluations

    @property
    def minimises_travel_time(self) -> bool:
        """Stage 2 of ``lexicographic`` trades up to ``epsilon`` of the optimum for smoothness."""
        return not self.lexicographic

    @property
    def improves_order(self) -> bool:
        """A solve without an imposed order improves the heuristic's, or a warm start's
        (``ordering`` is ``"improve"`` and neither budget is 0)."""
        return (self.ordering == "improve" and self.budget_s != 0
                and self.max_evaluations != 0)

    def _check_ordering(self) -> None:
        if self.ordering not in ORDERINGS:
            raise ProblemError(f"expected one of {ORDERINGS}, got {self.ordering!r}",
                               "ordering")
        b = self.budget_s
        if b is not None and not (isinstance(b, (int, float)) and math.isfinite(b) and b >= 0):
            raise ProblemError(f"must be None or finite and >= 0, got {b!r}", "budget_s")
        m = self.max_evaluations
        if m is not None and not (isinstance(m, int) and m >= 0):
            raise ProblemError(f"must be None or an integer >= 0, got {m!r}",
                               "max_evaluations")

    def _solve(self, problem, *, warm_start=None, order=None, reference=None) -> Schedule:
        self._check_ordering()
        if order is None and self.improves_order and problem.n_conflicts:
            return self.improve(problem, warm_start, reference)
        order, t_heur = self._timed_heuristic(problem, order)
        return self.solve_order(problem, order, reference, t_heur)

    def improve(self, problem: Problem, warm_start: Schedule | None = None,
                reference=None) -> Schedule:
        """What :meth:`solve` does without an imposed order when :attr:`improves_order`:
        the order search from the heuristic's order, FCFS and the warm start's, then the LP
        of the best order found, kept if it verifies and is no worse than the warm start
        (or the heuristic order's LP)."""
        return _improve(self, problem, warm_start, reference)

    def solve_order(self, problem: Problem, order: np.ndarray, reference=None,
                    order_time_s: float = 0.0, diagnose: bool | None = None,
                    lazy_hint: np.ndarray | None = None) -> Schedule:
        """The LP (and stage 2) for the crossing order ``order`` as it is; the building
        block of :meth:`solve` (``order_time_s`` goes to ``heuristic_time_s``;
        ``diagnose`` overrides the parameter; ``lazy_hint`` goes to :func:`order_lp`)."""
        backend = self.backend or "direct"
        t_heur = order_time_s
        diagnose = self.diagnose if diagnose is None else diagnose
        ref = {} if reference is None else {"reference": reference.x, "fixed": reference.fixed}
        t0 = time.perf_counter()
        prog = order_lp(problem, order, kinematic=self.kinematic, a_max_mps2=self.a_max_mps2,
                        ratio_share=self.ratio_share, rigid_share=self.rigid_share,
                        ends_share=self.ends_share, **ref,
                        reference_weight=0.0 if reference is None else reference.weight,
                        lazy_hint=lazy_hint)
        t_model = time.perf_counter() - t0  # part of the build time, as in milp
        res = backends.solve(prog, backend, time_limit_s=self.time_limit_s, verbose=self.verbose)
        n = problem.n_segments  # a reference weight appends auxiliary variables after x
        common = dict(
            formulation=self.name,
            backend=backend,
            heuristic_time_s=t_heur,
            order_first=order,
            n_variables=prog.n_variables,
            n_constraints=prog.n_constraints,
        )
        if res.status != Status.OPTIMAL or res.x is None:
            extra, diagnosis = {}, None
            message = _explain(res.status, res.message)
            too_big = problem.n_conflicts > DIAGNOSE_MAX_CONFLICTS
            if res.status == Status.INFEASIBLE and diagnose and too_big:
                message += (f"; not diagnosed: {problem.n_conflicts} pairwise conflicts "
                            f"(the diagnosis runs up to {DIAGNOSE_MAX_CONFLICTS})")
            elif res.status == Status.INFEASIBLE and problem.n_conflicts and diagnose:
                from .diagnosis import conflict_iis, infeasibility_error

                iis = conflict_iis(problem, order)
                if iis:
                    diagnosis = infeasibility_error(problem, order, iis)
            return Schedule(
                problem,
                res.status,
                build_time_s=t_model + res.build_time_s,
                solve_time_s=res.solve_time_s,
                message=message,
                extra=extra,
                diagnosis=diagnosis,
                **common,
            )
        lo, hi, c = prog.lo[:n], prog.hi[:n], prog.c[:n]
        x = np.clip(res.x[:n], lo, hi)
        build, solve = t_model + res.build_time_s, res.solve_time_s
        extra = {}
        if self.lexicographic:
            t_star = float(c @ x)
            stage1 = prog
            if reference is not None and reference.weight > 0:
                # stage 2 keeps the reference's rows, not its tie-break
                stage1 = order_lp(problem, order, kinematic=self.kinematic,
                                  a_max_mps2=self.a_max_mps2,
                                  ratio_share=self.ratio_share,
                                  rigid_share=self.rigid_share,
                                  ends_share=self.ends_share, **ref)
            # The solver may exceed the budget row by its tolerance (~1e-7 relative): ask for
            # 1e-6 relative less, and keep stage 1 if the answer still overshoots.
            stage2 = _variation_lp(
                problem, stage1, max(t_star, (1.0 + self.epsilon - 1e-6) * t_star)
            )
            res2 = backends.solve(
                stage2, backend, time_limit_s=self.time_limit_s, verbose=self.verbose
            )
            build += res2.build_time_s
            solve += res2.solve_time_s
            extra = {"stage1_objective_s": t_star}
            x2 = None
            if res2.status == Status.OPTIMAL and res2.x is not None:
                x2 = np.clip(res2.x[:n], lo, hi)
            budget = (1.0 + self.epsilon) * t_star
            if x2 is not None and float(c @ x2) <= budget:
                x = x2
                extra["total_variation_spm"] = float(res2.objective)
                common["n_variables"] = stage2.n_variables
                common["n_constraints"] = stage2.n_constraints
            elif x2 is not None:
                # Within the solver's tolerance but above the budget: keep stage 1, whose
                # travel time is T* exactly, so the (1 + epsilon)·T* promise holds.
                extra["stage2_message"] = "stage 2 exceeded the travel-time budget; kept stage 1"
            else:
                extra["stage2_message"] = _explain(res2.status, res2.message)
        return Schedule(
            problem,
            Status.OPTIMAL,
            speed_mps=1.0 / x,
            objective=float(c @ x),
            build_time_s=build,
            solve_time_s=solve,
            message=res.message,
            extra=extra,
            **common,
        )


def _explain(status: Status, solver_message: str) -> str:
    if status == Status.INFEASIBLE:
        return (
            "no schedule keeps this crossing order within the speed bounds "
            f"(the LP is infeasible; solver: {solver_message})"
        )
    if status == Status.TIME_LIMIT:
        return f"the LP stopped at its time limit (solver: {solver_message})"
    return f"the LP solver failed (solver: {solver_message})"


def _travel(s: Schedule) -> float:
    """Stage 1's mean travel time of an ``lp`` schedule (stage 2 may add up to epsilon)."""
    return float(s.extra.get("stage1_objective_s", s.objective))


def _improve(model, problem: Problem, warm_start: Schedule | None, reference) -> Schedule:
    """``lp``'s solve with ``ordering="improve"``: search, then the LP of the result.

    ``model`` is the ``lp`` instance (see :meth:`LP.improve`). The baseline is the warm
    start (a verified schedule of this very problem) if given, else the heuristic order's
    LP; the search's
    schedule replaces it only if it verifies and its mean travel time is no worse: against
    the heuristic, when it is at most the relaxation's value of the heuristic order (a lower
    bound of that LP) no second LP is needed.
    """
    t0 = time.perf_counter()
    budget = model.budget_s
    deadline = None
    if budget is not None:
        rows = model.kinematic and (model.a_max_mps2 is not None or any(
            v.a_max_mps2 is not None for v in problem.vehicles))
        reserve = min(lp_time_estimate_s(problem, rows), 0.5 * float(budget))
        deadline = t0 + float(budget) - reserve
    h = heuristic_order(problem)  # raises InfeasibleError if two vehicles share a zone
    base = None
    starts: dict = {}
    if (warm_start is not None and warm_start.ok and warm_start.problem is problem
            and warm_start.order_first is not None):
        base = warm_start
        starts["warm_start"] = np.asarray(warm_start.order_first)
    starts["heuristic"] = h
    starts["fcfs"] = fcfs_order(problem)
    ref = {} if reference is None else {"reference": reference.x, "fixed": reference.fixed}
    relax = Relaxation(problem, kinematic=model.kinematic, a_max_mps2=model.a_max_mps2, **ref)
    found = search(problem, relax, starts, deadline=deadline,
                   max_evaluations=model.max_evaluations)
    t_order = time.perf_counter() - t0
    label = "warm_start" if base is not None else "heuristic"
    figures = {"order_start": found.start, "order_evaluations": found.evaluations,
               "order_moves": found.moves, "order_stopped": found.stopped,
               "order_search_s": found.time_s, "order_relaxation_s": found.objective_s,
               "order_start_bounds_s": dict(found.start_bounds)}

    def done(s: Schedule, returned: str, lps: list) -> Schedule:
        changes = (int(np.sum(s.order_first != starts[label]))
                   if s.order_first is not None else 0)
        timing = {"heuristic_time_s": t_order}
        if lps:
            timing.update(build_time_s=sum(x.build_time_s for x in lps),
                          solve_time_s=sum(x.solve_time_s for x in lps))
        return s.with_(extra={**s.extra, **figures, "order_returned": returned,
                              "order_changes": changes}, **timing)

    same = found.order_first is None or np.array_equal(found.order_first, starts[label])
    if same:
        if base is not None:
            return done(base, "warm_start", [])
        return done(model.solve_order(problem, h, reference, t_order), "heuristic", [])
    cand = model.solve_order(problem, found.order_first, reference, t_order, diagnose=False,
                             lazy_hint=found.x)
    good = cand.status == Status.OPTIMAL and cand.ok and verify(problem, cand).ok
    if good and base is not None:
        better = _travel(cand) <= _travel(base) * (1 + 1e-9)
        return done(cand, "search", [cand]) if better else done(base, "warm_start", [cand])
    bound = found.start_bounds.get("heuristic", np.nan)
    if good and np.isfinite(bound) and _travel(cand) <= bound + 1e-9 * max(1.0, abs(bound)):
        return done(cand, "search", [cand])
    if good and "heuristic" in found.start_bounds and np.isnan(bound):
        # The heuristic order is infeasible for the relaxation, hence for its LP (every
        # relaxation row is a row of the LP): nothing to compare with (jam, 300 AGVs: the
        # second LP was half of the solve time).
        return done(cand, "search", [cand])
    heur = model.solve_order(problem, h, reference, t_order)
    if good and (not heur.ok or _travel(cand) < _travel(heur)):
        return done(cand, "search", [cand, heur])
    return done(heur, "heuristic", [cand, heur])
