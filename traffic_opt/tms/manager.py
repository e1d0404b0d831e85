"""The receding-horizon traffic manager (:class:`TMS`): one tick = zones, rebuild, plan.

See :mod:`traffic_opt.tms` for what a tick does; the pieces live in :mod:`.zones`,
:mod:`.horizon` (the rebuild and the continuation), :mod:`.ordering` (the crossing-order
cascade) and :mod:`.state` (states, the active plan, tick records).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Sequence

import numpy as np

import formulations

from .. import api
from ..errors import InfeasibleError, ProblemError, SolverError
from ..geometry.conflicts import lane_proximity
from ..geometry.roadmap import Roadmap
from ..plans import Plan
from ..problem import Problem
from ..schedule import Status
from .horizon import Horizon, HorizonBuilder
from .ordering import ORDER_RULES, BackgroundSearch, OrderCascade, executed_order, switch_pays
from .state import ActivePlan, TickRecord, VehicleState
from .zones import place_table, table_of_rows

__all__ = ["PIPELINES", "SPLINE_WORK_PER_PERIOD_S", "TMS"]

#: The drivable pipeline's spline budget per second of the period: the ``work_limit``
#: (:class:`~traffic_opt.smoothing.spline.SplineSmoother`) of one smoothing call is this
#: times ``period_s``. A work limit, not a wall-clock one, so that the same seed gives the
#: same mission on a loaded machine (issue 21). Measured on a 2-core AMD EPYC
#: (2026-12-18, the 3-AGV pallet mission under disturbances): about 70 ns of CPU time per
#: unit on the largest QPs, so 4e6 units are about 0.28 s; the largest call of that mission
#: needed 4.9e6 units (99 % of the calls under 2.2e6).
SPLINE_WORK_PER_PERIOD_S = 4e6

#: The values of ``TMS(pipeline=...)``: what each sets when it is not given explicitly.
PIPELINES = {
    # the paper's pair: lp without kinematic rows, the paper's smoother
    "paper": {"formulation": "lp", "smoother": "paper", "kinematic": False,
              "continuation": False, "order_budget_share": 0.15, "order_hold_s": 0.0,
              "deterministic": False, "gate_clearance": False},
    # plans within a_max/j_max: lp with kinematic rows, the spline, the continuation, no
    # order improvement (measured: it costs ticks within the limits, see TMS.drivable);
    # deterministic: no wall-clock budget decides a plan (the spline's is a work limit, the
    # MILP of last resort is waited for, see TMS.plan)
    "drivable": {"formulation": "lp", "smoother": "spline", "kinematic": True,
                 "continuation": True, "order_budget_share": 0.0, "order_hold_s": 0.0,
                 "deterministic": True, "gate_clearance": True},
}


class TMS:
    """Receding-horizon traffic manager: call :meth:`tick` once per period.

    Parameters
    ----------
    roadmap
        The map the itineraries run on (a Warehouse is accepted).
    pipeline
        ``"paper"`` (default): the paper's pair, ``lp`` without its kinematic rows and the
        ``paper`` smoother, no continuation, the order improvement on (``order_budget_s``
        ``"auto"`` is 15 % of the period). ``"drivable"``: ``lp`` with its kinematic rows,
        the ``spline`` smoother with a deterministic ``work_limit``
        (:data:`SPLINE_WORK_PER_PERIOD_S` times the period: no wall-clock budget, so the
        result does not depend on the machine's speed),
        ``continuation=True`` (a plan over a vehicle's limits is carried on only on its
        fixed segments), the gate clearance between zone occupancies
        (``clearance_time_s``), the MILP of last resort within the tick and the order
        improvement off (see :meth:`drivable` for what was measured); a tick with no
        drivable crossing order plans without the rows (see :meth:`plan`).
        ``formulation``, ``smoother``, ``formulation_options``, ``smoother_options``,
        ``continuation``, ``order_budget_s`` and ``clearance_time_s`` override the
        pipeline's choice one by one. The ``paper`` smoother, by name, gets
        ``cap_boundaries=True`` unless ``smoother_options`` sets it: under the paper's
        reading a vehicle at rest before a slow lane followed by a faster one would plan to
        stand still at every tick (see :class:`~traffic_opt.smoothing.paper.PaperSmoother`).
        The default stays ``"paper"``: the drivable pipeline misses issue 21's targets
        (measured: 96 % of vehicle-ticks within the limits at 3 AGVs, 89 % at 6, not 99 %).
    formulation, smoother
        Step-1 formulation and Step-2 smoother (names or instances), with their options;
        ``None``: the pipeline's (``lp``; ``paper`` or ``spline``). By name, a formulation
        with a ``kinematic`` parameter (``lp``, ``milp``) gets the pipeline's choice
        (rows in ``"drivable"`` only) unless ``formulation_options`` sets ``kinematic``
        (the rows need ``continuation``).
    period_s
        The re-planning period (the paper: 1 s). The TMS does not keep time itself; the
        caller calls :meth:`tick` every ``period_s`` (see :meth:`due`).
    footprint_radius_m, margin_m, resolution_m, follow_tile_m
        Zone detection (as in :class:`~traffic_opt.geometry.Scenario`).
    a_max_mps2, j_max_mps3
        Drivability limits written to the vehicles (reported by the verifier).
    a_plan_mps2
        Acceleration of the dynamic speed cap from the current speed.
    max_wait_s
        The first (partial) segment's ``v_min`` is lowered to ``length / max_wait_s``: a
        vehicle stopped just before a zone must be able to keep waiting there.
    order_rule
        ``"fcfs"`` (default): every zone is crossed first-come-first-served by free-flow
        entry time (a vehicle inside goes first), imposed on fixed-order formulations, with
        the formulation's own order as the fallback when that is infeasible. ``"heuristic"``:
        the formulation's own order, e.g. the paper's vehicle-level precedence graph for
        ``lp``, which over long multi-leg itineraries lets one early encounter decide every
        later one between the same two vehicles.
    plane_check
        Give the problems their geometry block, so that the verifier also checks footprint
        distances in the plane (in continuous time; the dearest part of a tick at 30 AGVs).
        The zone checks, which are what makes a plan safe, always run.
    coordinate
        ``False`` drops every conflict zone (and the plane check): each vehicle is planned
        alone. Only for tests and demonstrations of the safety monitor.
    continuation, continuation_weight, commit_s
        Keep the previous plan's *continuation* (its remaining segment entry times) feasible
        and preferred, for every vehicle that is on its plan (position and speed as
        planned; a delayed vehicle is planned afresh). ``None``: the pipeline's (on in
        ``"drivable"`` only). Meant for
        ``formulation_options={"kinematic": True}`` with the ``spline`` smoother, whose
        plans then stay within ``a_max``/``j_max`` tick after tick. Per such vehicle: the
        speed bounds (dynamic cap included) are widened to contain the continuation's
        speeds; the ``lp`` kinematic rows it violates are relaxed to it (it is being
        driven, and was verified); the current, partial segment, and every segment the
        continuation enters before ``t + commit_s``, keep the continuation's time (a short
        remainder cannot absorb any change of its time within the jerk limit); and the
        objective gets ``continuation_weight`` times the L1 distance to the continuation
        (a tie-break: the LP's many equally fast ways to spread a wait otherwise make the
        schedule jump from tick to tick). Only formulations with ``accepts_reference``
        (``lp``) use the reference; the continuation is then always feasible for the held
        crossing order, up to the solvers' tolerances.
    order_budget_s
        Wall-clock budget per tick of the crossing-order improvement of a formulation with
        ``improves_order`` (``lp``: its ``budget_s``, capped to this): ``"auto"`` (default)
        is the pipeline's, 15 % of the period in ``"paper"``, 0 in ``"drivable"``;
        ``None`` leaves the formulation's own budget (e.g. a deterministic
        ``max_evaluations``, not cut short by the period); ``0`` turns the
        improvement off (the cascade's first feasible order, as before issue 22). A budget
        is also cut to what is left of the period (see :meth:`plan`).
    order_hold_s
        Hysteresis of the order improvement: the improved order replaces the carried-over
        one only if it saves at least this much total travel time per vehicle whose
        crossing order it reverses on a zone of the executed plan
        (:func:`~traffic_opt.tms.ordering.switch_pays`). ``"auto"`` is the pipeline's, 0
        (off) in both: on the physically driven 30-AGV jam 0.5–1.5 s cut the order flips by
        30–85 % but not the mission time (``python -m benchmarks.order_loop``, figures in
        benchmarks/README.md).
    clearance_time_s
        Least time between one vehicle leaving a zone and the next entering it, in every
        tick's problem. ``"auto"`` (default): 0 in ``"paper"`` (the paper's), and in
        ``"drivable"`` the *gate clearance* (:func:`~traffic_opt.tms.horizon.gate_clearance_s`,
        1.0 s at 1.5 m/s, 1 m/s², 2 m/s³), dropped in a tick where no order is feasible
        with it: a second vehicle's plan then never drives into a closed gate, which would
        make the physical vehicle brake, fall off its plan and be planned afresh, often over
        its limits (benchmarks/README.md, issue 21). A number is used as it is. The VDA 5050
        master plans with 2 s, its allowance for the zone release (docs/vda5050.md).
    brake_mps2
        Deceleration of the *commit rule*: a vehicle whose jerk-limited stop (at this and
        ``j_max_mps3``, from its speed and acceleration) cannot end before a zone's entry
        goes first there, as if inside (:class:`~traffic_opt.tms.horizon.HorizonBuilder`).
        ``None`` (default): ``a_max_mps2``, the braking the simulation's vehicles keep in
        reserve for their zone gates (:mod:`traffic_opt.sim.simulation`); give the vehicles'
        gate braking if it is harder. With neither (``a_max_mps2=None``) the rule is off.

    Notes
    -----
    The TMS uses a formulation only through its public interface: one that does not choose
    its own order (``chooses_order`` false, ``lp``) solves every candidate order of the
    :class:`~traffic_opt.tms.ordering.OrderCascade` itself, without its infeasibility
    diagnosis (``diagnose=False``) and with the continuation as its ``reference``; one that
    does (``qp``, ``nlp``, ``milp``) is started from the first candidate that passes the
    cascade's LP test, and gets a last free run. A formulation with ``improves_order``
    (``lp`` by default) then improves the first feasible candidate's order within
    ``order_budget_s``, the previous tick's order (held on the zones it knew) being tried
    first: the improvement carries over from tick to tick instead of restarting. A
    formulation given by name that has a ``kinematic`` parameter (``lp``, ``milp``) runs
    without the rows unless ``formulation_options`` sets it; an instance runs as it is.
    """

    #: Share of the period a tick keeps for Step 2 and the verifier when it gives the order
    #: improvement and the MILP of last resort what is left of the period.
    STEP2_RESERVE = 0.25

    def __init__(self, roadmap, *, pipeline: str = "paper", formulation=None, smoother=None,
                 formulation_options: dict | None = None, smoother_options: dict | None = None,
                 period_s: float = 1.0, footprint_radius_m: float = 0.6, margin_m: float = 0.1,
                 resolution_m: float = 0.1, follow_tile_m: float | None = 4.0,
                 a_max_mps2: float | None = 1.0, j_max_mps3: float | None = 2.0,
                 a_plan_mps2: float = 0.5, order_rule: str = "fcfs", max_wait_s: float = 600.0,
                 plane_check: bool = True, coordinate: bool = True,
                 continuation: bool | None = None, continuation_weight: float = 1e-3,
                 commit_s: float = 0.0, order_budget_s: float | str | None = "auto",
                 order_hold_s: float | str = "auto", clearance_time_s: float | str = "auto",
                 brake_mps2: float | None = None):
        rm = getattr(roadmap, "roadmap", roadmap)
        if not isinstance(rm, Roadmap):
            raise ProblemError(f"expected a Roadmap, got {type(roadmap).__name__}", "roadmap")
        if not (math.isfinite(period_s) and period_s > 0):
            raise ProblemError(f"must be finite and > 0, got {period_s}", "period_s")
        if pipeline not in PIPELINES:
            raise ProblemError(f"expected one of {tuple(PIPELINES)}, got {pipeline!r}",
                               "pipeline")
        chosen = PIPELINES[pipeline]
        self.pipeline = pipeline
        self.roadmap = rm
        self.formulation = chosen["formulation"] if formulation is None else formulation
        self.smoother = chosen["smoother"] if smoother is None else smoother
        self.formulation_options = dict(formulation_options or {})
        self.smoother_options = dict(smoother_options or {})
        self.period_s = float(period_s)
        if pipeline == "drivable" and self.smoother == "spline" \
                and "time_limit_s" not in self.smoother_options:
            # from a disturbed state whose limits cannot be met the spline's QP otherwise
            # took up to 14 s in one tick; a work limit keeps the loop deterministic
            self.smoother_options.setdefault("work_limit",
                                             SPLINE_WORK_PER_PERIOD_S * self.period_s)
        if self.smoother == "paper":
            # the paper's reading stalls a receding horizon before a slow lane followed by a
            # faster one (see PaperSmoother, cap_boundaries)
            self.smoother_options.setdefault("cap_boundaries", True)
        if continuation is None:
            continuation = chosen["continuation"]
        self.footprint_radius_m = float(footprint_radius_m)
        self.follow_tile_m = follow_tile_m
        self.proximity = lane_proximity(rm, 2 * footprint_radius_m + margin_m, resolution_m)
        self.a_max_mps2, self.j_max_mps3 = a_max_mps2, j_max_mps3
        self.a_plan_mps2 = float(a_plan_mps2)
        self.max_wait_s = float(max_wait_s)
        self.coordinate = bool(coordinate)
        self.plane_check = bool(plane_check)
        if order_rule not in ORDER_RULES:
            raise ProblemError(f"expected 'fcfs' or 'heuristic', got {order_rule!r}",
                               "order_rule")
        self.order_rule = order_rule
        if not (math.isfinite(continuation_weight) and continuation_weight >= 0):
            raise ProblemError(f"must be finite and >= 0, got {continuation_weight}",
                               "continuation_weight")
        if not (math.isfinite(commit_s) and commit_s >= 0):
            raise ProblemError(f"must be finite and >= 0, got {commit_s}", "commit_s")
        self.continuation = bool(continuation)
        self.continuation_weight = float(continuation_weight)
        self.commit_s = float(commit_s)
        if order_budget_s == "auto":
            order_budget_s = chosen["order_budget_share"] * self.period_s
        elif order_budget_s is not None and not (
                isinstance(order_budget_s, (int, float)) and math.isfinite(order_budget_s)
                and order_budget_s >= 0):
            raise ProblemError(f"must be 'auto', None or finite and >= 0, got "
                               f"{order_budget_s!r}", "order_budget_s")
        self.order_budget_s = order_budget_s
        if order_hold_s == "auto":
            order_hold_s = chosen["order_hold_s"]
        elif not (isinstance(order_hold_s, (int, float)) and math.isfinite(order_hold_s)
                  and order_hold_s >= 0):
            raise ProblemError(f"must be 'auto' or finite and >= 0, got {order_hold_s!r}",
                               "order_hold_s")
        self.order_hold_s = float(order_hold_s)
        self.gate_clearance = clearance_time_s == "auto" and chosen["gate_clearance"]
        if clearance_time_s == "auto":
            clearance_time_s = 0.0
        elif not (isinstance(clearance_time_s, (int, float)) and math.isfinite(clearance_time_s)
                  and clearance_time_s >= 0):
            raise ProblemError(f"must be 'auto' or finite and >= 0, got {clearance_time_s!r}",
                               "clearance_time_s")
        self.clearance_time_s = float(clearance_time_s)
        if brake_mps2 is not None and not (
                isinstance(brake_mps2, (int, float)) and not isinstance(brake_mps2, bool)
                and math.isfinite(brake_mps2) and brake_mps2 > 0):
            raise ProblemError(f"must be None or finite and > 0, got {brake_mps2!r}",
                               "brake_mps2")
        self.brake_mps2 = None if brake_mps2 is None else float(brake_mps2)
        self.active: ActivePlan | None = None
        self.records: list[TickRecord] = []
        self._zone_key: tuple = ()
        self._zones = np.zeros((0, 6), dtype=int)
        self._last_tick_s = -math.inf
        self._search = BackgroundSearch()

    # ---- public ----------------------------------------------------------------------------

    @classmethod
    def drivable(cls, roadmap, *, smoother_options: dict | None = None, **options) -> TMS:
        """``TMS(roadmap, pipeline="drivable", ...)``, kept for existing callers.

        The TMS whose plans stay within ``a_max``/``j_max`` tick after tick: ``lp`` with
        the kinematic rows, the ``spline`` smoother and ``continuation=True``. The spline
        gets a deterministic budget per smoothing call (``work_limit``,
        :data:`SPLINE_WORK_PER_PERIOD_S` times the period, unless ``smoother_options`` sets
        it or a ``time_limit_s``): from a disturbed state whose limits cannot be met its QP
        otherwise took up to 14 s in one tick.
        The crossing-order improvement is off here unless ``order_budget_s`` is given: on
        the 30-AGV jam it cut the mission from 100.8 to 99.9 s but left only 94 of 100 ticks
        within the limits, against 101 of 101 without it (``benchmarks.tms``, 2026-12-17).
        Other parameters as for :class:`TMS`, except ``pipeline`` and what it fixes."""
        for name in ("pipeline", "formulation", "smoother", "formulation_options", "continuation"):
            if name in options:
                raise ProblemError("TMS.drivable fixes it; use TMS(pipeline='drivable', "
                                   f"{name}=...) to override it", name)
        return cls(roadmap, pipeline="drivable", smoother_options=smoother_options, **options)

    def due(self, t_s: float) -> bool:
        """True when a period has passed since the last tick."""
        return t_s >= self._last_tick_s + self.period_s - 1e-9

    @property
    def tick_times_s(self) -> np.ndarray:
        """Wall-clock time of every recorded tick."""
        return np.array([r.total_s for r in self.records])

    @property
    def ordering(self) -> OrderCascade:
        """The crossing-order cascade of a tick (``order_rule``; the MILP, to its first
        solution, within ten periods, in the background past the tick's deadline, see
        :meth:`plan`; in a deterministic pipeline within half a period, in the tick: with
        ten, one 6-AGV drivable tick took 9.3 s)."""
        if PIPELINES[self.pipeline]["deterministic"]:
            return OrderCascade(self.order_rule, milp_time_limit_s=0.5 * self.period_s)
        return OrderCascade(self.order_rule, milp_time_limit_s=max(10 * self.period_s, 0.5))

    @property
    def builder(self) -> HorizonBuilder:
        """How a tick rebuilds its problem from the states (this TMS's parameters)."""
        return HorizonBuilder(
            a_plan_mps2=self.a_plan_mps2, a_max_mps2=self.a_max_mps2,
            j_max_mps3=self.j_max_mps3, max_wait_s=self.max_wait_s,
            footprint_radius_m=self.footprint_radius_m,
            plane_check=self.coordinate and self.plane_check, continuation=self.continuation,
            continuation_weight=self.continuation_weight, commit_s=self.commit_s,
            clearance_time_s=self.clearance_time_s, brake_mps2=self.brake_mps2,
            gate_clearance=self.gate_clearance)

    def horizon(self, t_s: float, states: Sequence[VehicleState]) -> Horizon:
        """The problem a tick at ``t_s`` plans for ``states`` (moving vehicles), rebuilt
        against the active plan; nothing is planned or changed (zones are cached)."""
        return self.builder.build(t_s, states, self._zones_for(states), self.active)

    def tick(self, t_s: float, states: Sequence[VehicleState]) -> TickRecord:
        """Re-plan from the current states; on success :attr:`active` is the new plan.

        Vehicles at the end of their itinerary are left out. On failure (infeasible, solver
        error, or a plan that fails verification) the previous plan stays active and the
        failure is recorded; nothing is raised.
        """
        t_start = time.perf_counter()
        self._last_tick_s = t_s
        states = [st for st in states if not st.itinerary.arrived(st.s_m)]
        if not states:
            self.active = None
            rec = TickRecord(t_s, True, 0, 0, 0.0, 0.0, 0.0, 0.0,
                             time.perf_counter() - t_start, "idle")
            self.records.append(rec)
            return rec
        t0 = time.perf_counter()
        zones = self._zones_for(states)
        t1 = time.perf_counter()
        try:
            horizon = self.builder.build(t_s, states, zones, self.active)
        except (ProblemError, InfeasibleError) as exc:
            return self._fail(t_s, states, t_start, t1 - t0, time.perf_counter() - t1, 0.0, exc)
        problem = horizon.problem
        t2 = time.perf_counter()
        try:
            result = self.plan(horizon, budget_s=self.period_s - (t2 - t_start))
        except (InfeasibleError, SolverError, ProblemError) as exc:
            return self._fail(t_s, states, t_start, t1 - t0, t2 - t1,
                              time.perf_counter() - t2, exc, problem)
        t3 = time.perf_counter()
        self.active = ActivePlan.of(result, t_s, states, horizon.keys, horizon.s_now_m)
        sched = result.schedule
        step1 = sched.heuristic_time_s + sched.build_time_s + sched.solve_time_s
        cut = "; the smoother stopped at its time limit" if result.smoother_timed_out else ""
        rec = TickRecord(t_s, True, problem.n_vehicles, problem.n_conflicts, t1 - t0, t2 - t1,
                         (t3 - t2) - result.smooth_time_s, result.smooth_time_s,
                         time.perf_counter() - t_start, result.status,
                         f"step 1 solver {1e3 * step1:.2f} ms{cut}",
                         len({w.vehicle for w in result.report.limit_violations}))
        self.records.append(rec)
        return rec

    def plan(self, horizon: Horizon, *, budget_s: float | None = None) -> Plan:
        """Plan a rebuilt problem (see :meth:`horizon`): the crossing orders of
        :attr:`ordering` in turn, Step 1, Step 2 and the verifier.

        Parameters
        ----------
        horizon
            The tick's problem.
        budget_s
            Wall-clock time this call may take (:meth:`tick` passes what is left of the
            period). The order improvement gets what is left of it once
            :attr:`STEP2_RESERVE` of the period is kept for Step 2 and the verifier, and the
            MILP of last resort is waited for until then (it goes on in the background);
            the first feasible candidate order is always solved and smoothed. ``None``: the
            improvement's own budget, and the MILP in this call. The ``"drivable"``
            pipeline uses no part of it (no improvement, the MILP in this call): its plan
            does not depend on the machine's speed.

        In ``"drivable"``, when no order is feasible (the MILP included), the tick plans again
        without the gate clearance (``extra`` key ``"gate_clearance_dropped"``), then also
        without the kinematic rows (``"kinematic_rows_dropped"``, a plan over the limits)
        instead of failing (9 of 374 ticks of a 3-AGV pallet mission did without the rows).

        Raises
        ------
        InfeasibleError, SolverError, ProblemError
            No verified plan (:meth:`tick` then keeps the previous one).
        """
        problem, keys, reference = horizon.problem, horizon.keys, horizon.reference
        deadline = None
        if budget_s is not None:
            deadline = time.perf_counter() + budget_s - self.STEP2_RESERVE * self.period_s

        def attempt(model=None, p=problem, flag=None):
            try:
                out = self._plan_once(p, keys, reference, deadline, model)
            except SolverError:
                if not any(v.a0_mps2 for v in p.vehicles):
                    raise
                # A disturbance can leave (v, a) that the smoother cannot leave with v ≥ 0
                # (e.g. braking hard at low speed): retry from a = 0 (the speed stays
                # continuous).
                calm = Problem(tuple(dataclasses.replace(v, a0_mps2=0.0) for v in p.vehicles),
                               p.conflicts, p.clearance_time_s, p.geometry)
                out = self._plan_once(calm, keys, reference, deadline, model)
                out = out.with_(extra={**out.extra, "a0_reset": True})
            return out if flag is None else out.with_(extra={**out.extra, flag: True})

        try:
            return attempt()
        except InfeasibleError:
            model = self._formulation()
            rows = model.get_params().get("kinematic", False)
            if self.pipeline != "drivable" or not (rows or self.gate_clearance):
                raise
        # without the gate clearance (a vehicle may then brake at its gate), then without rows
        bare = Problem(problem.vehicles, problem.conflicts, self.clearance_time_s,
                       problem.geometry)
        if bare.clearance_time_s < problem.clearance_time_s:
            try:
                return attempt(p=bare, flag="gate_clearance_dropped")
            except InfeasibleError:
                if not rows:
                    raise
        return attempt(copy.copy(model).set_params(kinematic=False), bare,
                       "kinematic_rows_dropped")

    # ---- internals -------------------------------------------------------------------------

    def _fail(self, t_s, states, t_start, zones_s, build_s, solve_s, exc, problem=None):
        n_c = problem.n_conflicts if problem is not None else 0
        rec = TickRecord(t_s, False, len(states), n_c, zones_s, build_s, solve_s, 0.0,
                         time.perf_counter() - t_start, "failed",
                         f"{type(exc).__name__}: {exc}; keeping the previous plan")
        self.records.append(rec)
        return rec

    def _zones_for(self, states):
        key = tuple((st.id, st.itinerary.key) for st in states)
        if key != self._zone_key:
            its, ids = [st.itinerary for st in states], [st.id for st in states]
            # zones per place, k occupancies each (the rebuild maps them onto every tick)
            self._zones = (place_table(its, self.roadmap, self.proximity, ids,
                                       follow_tile_m=self.follow_tile_m)
                           if self.coordinate else table_of_rows(np.zeros((0, 6)), its, ids))
            self._zone_key = key
        return self._zones

    def _plan_once(self, problem: Problem, keys: Sequence, reference,
                   deadline: float | None, model: formulations.Formulation | None = None
                   ) -> Plan:
        model = self._formulation() if model is None else model
        smoothing = {"smoother_options": self.smoother_options}
        fixed = not model.chooses_order
        ref = reference if model.accepts_reference else None
        # A fixed-order formulation solves every candidate itself: one solve is the
        # feasibility test and Step 1, without the infeasibility diagnosis an infeasible
        # order would cost (seconds on large problems).
        fast = model
        if fixed and "diagnose" in model.get_params():
            fast = copy.copy(model).set_params(diagnose=False)
        cascade = self.ordering
        improver = (self._improver(fast, self._left(deadline))
                    if fixed and problem.n_conflicts else None)
        # Without conflicts there is only the empty order, tried here when a fixed-order
        # formulation has a reference (the free run below has none).
        if problem.n_conflicts:
            previous = self.active.order if self.active is not None else None
            found = self._search.take_order()  # a background MILP's, see below
            if found is not None:
                previous = {**(previous or {}), **found}
            executed = (executed_order(problem, keys, self.active.order)
                        if improver is not None and self.active is not None
                        else np.full(problem.n_conflicts, -1))
            orders = cascade.candidates(problem, keys, previous,
                                        held_first=improver is not None or found is not None)
        else:
            orders = [np.empty(0, dtype=int)] if fixed and ref is not None else []
        for order in orders:
            if fixed:
                schedule = fast.solve(problem, order=order, reference=ref)
                if schedule.status != Status.OPTIMAL:
                    continue
                tries = [schedule]
                if improver is not None:  # from this order (the held one first), in budget
                    better = improver.solve(problem, warm_start=schedule, reference=ref)
                    if better.status == Status.OPTIMAL and better.ok:
                        same = np.array_equal(better.order_first, schedule.order_first)
                        if same:
                            tries = [better]
                        elif switch_pays(schedule, better, executed, self.order_hold_s):
                            tries = [better, schedule]
                for s in tries:
                    try:
                        return api.smooth(s, self.smoother, **self.smoother_options)
                    except SolverError:
                        pass
                continue
            if cascade.feasible(problem, order):
                try:
                    return api.plan(problem, model, self.smoother, order=order, fallback=False,
                                    **smoothing)
                except (InfeasibleError, SolverError):
                    continue
        if problem.n_conflicts:
            # No candidate gives a feasible order (e.g. a precedence cycle after a new
            # assignment): let the exact MILP look for one within part of the period.
            kinematic = bool(model.get_params().get("kinematic", False))
            exact, why = self._exact(cascade, problem, keys, kinematic, deadline)
            if exact is not None:
                try:
                    return api.smooth(exact, self.smoother, **self.smoother_options)
                except SolverError:
                    why = "its schedule could not be smoothed"
            if fixed:
                # It would only retry the heuristic's order, with its infeasibility diagnosis
                # (for lp an IIS by deletion, seconds): fail fast, the previous plan stays.
                raise InfeasibleError(
                    "neither FCFS nor the precedence heuristic gives a feasible crossing "
                    f"order, and the MILP was asked for one: {why}",
                    vehicles=problem.vehicle_ids)
        return api.plan(problem, model, self.smoother, **smoothing)

    def _exact(self, cascade: OrderCascade, problem: Problem, keys: Sequence,
               kinematic: bool, deadline: float | None):
        """The MILP of last resort: in this call without a deadline or in a deterministic
        pipeline (``"drivable"``; within half a period); else, in the
        background (:class:`~traffic_opt.tms.ordering.BackgroundSearch`), waited for only
        until the deadline. A search still running from an earlier tick is waited for
        instead of starting another; its order goes to the next tick."""
        if deadline is None or PIPELINES[self.pipeline]["deterministic"]:
            # in this call (within half a period, see ordering): whether a background
            # search finishes before the deadline depends on the machine's speed
            return cascade.exact(problem, kinematic=kinematic)
        if not self._search.pending:
            self._search.start(cascade, problem, keys, kinematic=kinematic)
        if not self._search.wait(self._left(deadline)):
            return None, ("it goes on searching in the background, and the next tick tries "
                          "its order")
        out = self._search.take_result(problem)
        if out is None:
            return None, "an earlier tick's search has just finished; the next tick tries its order"
        return out

    @staticmethod
    def _left(deadline: float | None) -> float | None:
        return None if deadline is None else max(0.0, deadline - time.perf_counter())

    def _improver(self, model: formulations.Formulation, left_s: float | None = None):
        """The formulation that improves a feasible candidate's order within
        ``order_budget_s`` (and ``left_s``, what is left of the tick), or ``None`` (no
        ``improves_order``, or a budget of 0)."""
        if not getattr(model, "improves_order", False) or self.order_budget_s == 0:
            return None
        if self.order_budget_s is None or "budget_s" not in model.get_params():
            return model  # its own budget, e.g. a deterministic max_evaluations
        budget = self.order_budget_s if left_s is None else min(self.order_budget_s, left_s)
        own = model.get_params()["budget_s"]
        return copy.copy(model).set_params(budget_s=budget if own is None else min(own, budget))

    def _formulation(self) -> formulations.Formulation:
        """The formulation with its options, built anew for every tick (bad options fail
        the tick). By name, one with a ``kinematic`` parameter (``lp``, ``milp``) gets the
        pipeline's choice unless asked for: none in ``"paper"``, the rows in ``"drivable"``
        (without the continuation they fail in the loop: on the 30-AGV jam almost every
        tick ended ``limits_exceeded``, with a 248 ms median; see :meth:`drivable`)."""
        f, options = self.formulation, self.formulation_options
        if isinstance(f, str):
            model = formulations.create(f, options)
            if "kinematic" not in options and "kinematic" in model.get_params():
                model.set_params(kinematic=PIPELINES[self.pipeline]["kinematic"])
            return model
        if isinstance(f, formulations.Formulation):
            return copy.copy(f).set_params(**options) if options else f
        raise ProblemError("formulation must be a registered name or a Formulation instance, "
                           f"got {type(f).__name__}")
