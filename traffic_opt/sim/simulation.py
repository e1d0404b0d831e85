"""Closed-loop simulation: tasks, assignment, the TMS each period, execution, disturbances.

Execution between ticks
-----------------------
Every vehicle of the active plan has a *plan clock* ``τ_i(t)``; it is at ``s_i(τ_i)`` of its
plan (``s`` from the trajectory), with speed ``ρ_i v_i(τ_i)`` where ``ρ_i = dτ_i/dt ∈ [0, 1]``.
Undisturbed, ``τ_i = t``: the vehicle executes the plan exactly. A disturbance lowers the
vehicle's free rate (:mod:`~traffic_opt.sim.disturbances`): it falls *behind* its plan, never
ahead. At every tick the clocks are reset, ``τ_i = t``, on the new plan built from the real
states.

Safety between ticks (the local controller)
-------------------------------------------
A vehicle that is behind its plan may still be in a zone when the next vehicle's plan enters
it. So each vehicle also keeps the *zone sequencing* of the active plan: a zone (a place,
k occupancies) is crossed in a sequence, and for every two *consecutive* occupancies of
different vehicles (a first, b second), exit time ``X_a`` and entry time ``E_b ≥ X_a``, the
clocks keep ``τ_b ≤ τ_a + (E_b − X_a)`` while ``τ_a < X_a`` (a has not left). Then b cannot
reach ``E_b`` before a has reached ``X_a``, and by induction along the sequence (b enters
after a has left, and leaves after it entered) no later vehicle enters before a has left:
zone occupancy stays exclusive in real time, whatever the delays, and outside zones paths
never come within the clearance (zones are conservative), so no collision is possible. The
constraint binds only once a's delay exceeds the plan's slack ``E_b − X_a``, and b then
inherits a's delay: it holds before the zone (the paper's "autonomous decision abilities for
unexpected situations"). To keep b's speed continuous it approaches the limit smoothly,
``ρ_b ≤ max(0, ρ_a + k m)`` with the margin ``m = τ_a + E_b − X_a − τ_b`` (gain ``k``,
:attr:`SimConfig.coupling_gain_1ps`), and the hard limit is applied on top. Constraints form
a graph with non-negative weights, so both limits are computed exactly by a few relaxation
sweeps (Bellman–Ford).

Physical vehicles (the default)
-------------------------------
Each vehicle is a :class:`~traffic_opt.sim.vehicle.PhysicalVehicle` with the TMS's ``a_max``
and ``j_max`` (or :attr:`SimConfig.vehicle`): it stays on its plan's ``s(τ)`` curve with
``ρ ∈ [0, 1]`` and chooses ``ρ`` so that the driven ``|a| ≤ a_max`` and ``|j| ≤ j_max``,
slowing its clock before a braking demand it cannot meet. A plan that asks for more makes it
*lag* (``t − τ > 0``); the next tick plans from its physical ``s``, ``v`` and ``a``. The clocks
above are its target: a disturbance or a hold gives a target clock, which the vehicle keeps
when it can (a disturbance is an emergency: it may brake at up to ``a_brake``); its gates
(below) it keeps always. A plan within the limits is driven exactly, as by the ideal
vehicles of ``SimConfig(ideal=True)``, which sit at ``s_i(τ_i)`` whatever the plan asks.

With ideal vehicles the holds alone keep occupancy exclusive: every rule above is written in
plan time, a vehicle is at ``s_b(τ_b)`` of its plan, ``b`` is in the zone only once ``τ_b ≥
E_b``, and a kept hold means ``τ_b ≤ τ_a + E_b − X_a`` while ``τ_a < X_a``. But a physical
vehicle keeps a hold's clock only as far as it can brake, so a hold that starts to bind while
``b`` is fast (``a`` stopped by a disturbance, or lagging behind a plan it cannot drive) could
be overrun. Physical vehicles therefore also keep *gates*.

Gates and the commit rule: exclusive occupancy whatever the lag
---------------------------------------------------------------
For every row (``a`` first, ``b`` second: consecutive in a zone's sequence) of the active
plan's zone sequencing, ``b``'s *gate* is the point :data:`~traffic_opt.tms.GATE_MARGIN_M`
(1 mm) before its entry ``s0_b + s_b(E_b)``. It is *closed* while ``a``'s plan clock has not
passed ``X_a`` and opens for good when it has (clocks never go back; ``a``, on its curve, is
then at or past its exit). Each step every physical vehicle gets its closed gates
(:meth:`~traffic_opt.sim.vehicle.PhysicalVehicle.set_gates`), waits without an end of their
own in its safe set: it keeps a jerk-limited stop at the gate braking ``a_g``
(:attr:`SimConfig.gate_brake_mps2`, default ``a_max``) that ends before every closed gate
ahead. At a tick the TMS's *commit rule* (:class:`~traffic_opt.tms.horizon.HorizonBuilder`)
makes a vehicle that cannot stop before a zone's gate (the same
:func:`~traffic_opt.kinematics.stopping_distance`, at the TMS's ``brake_mps2``, default
``a_max``, from the physical ``v``, ``a``) count as inside: it heads the zone's sequence.

*Invariant.* While a plan is active, for every row (``a``, ``b``) whose gate is closed, ``b``
can stop before its gate: ``s_b + d(v_b, a_b; a_g, j_max) ≤ gate_b``. Then ``b`` is before
its zone until ``a`` has left, and ``a``, first, is past the zone before ``b`` enters: the two
are never in the zone together, whatever either lags; along a sequence this chains (the
third's gate opens once the second, which entered after the first had left, has left).
Outside zones paths keep the clearance (zones are conservative), so no collision is possible.

*Base (a tick that installs a plan).* A row with ``b`` second (not the head of its zone's
sequence) has ``b`` neither inside nor committed (else the rule had made it first), so
``d(v_b, a_b; brake) ≤ gate_b − s_b`` (the TMS tests with 1e-9 m to spare, the vehicle allows
1e-9 m) and ``d`` at ``a_g ≥ brake`` is no longer: ``b`` is gate-safe. The exception is two or
more vehicles of one zone inside or committed, ordered by the previous plan's sequence (else
the one closer to leaving goes first). For a zone the previous plan already had, that cannot
arise from a state where the invariant held: all but its head were gate-safe (not
committed), and an occupancy that has been left is dropped. It can arise for a zone new to
this plan between moving vehicles (one that gets a new itinerary while moving, e.g. a
returning one given a task), and then the second may be unable to keep its gate: it brakes
as hard as it may, and only the monitor tells. Vehicles join a plan at rest (stop 0).

*Between ticks (a step).* Closed gates only open during a plan, and opening one removes a
constraint. A gate-safe vehicle stays gate-safe over a step: it drives the plan itself only
when the plan's state at the end of the step is gate-safe, another candidate motion only
when its end state is (both are monotone in ``s``, so the step never passes the gate), and
otherwise takes the stop at ``max(a_lim, a_g)`` whose tail is the same stop, ending at the
same point or earlier (the step's final snap moves a vehicle at rest at most onto a gate).

*Disturbances.* They lower a vehicle's target clock and allow braking at ``a_brake ≥ a_g``;
neither loosens a gate, and a disturbed first vehicle only keeps its gates closed longer.
*A failed tick* keeps the previous plan with its clocks, vehicles and gates: the step
argument goes on unchanged (the new assignments of that tick are undone).

*Assumptions.* The vehicles' ``a_max``/``j_max`` are the TMS's (:attr:`SimConfig.vehicle`
defaults to them) or better, and ``a_g ≥`` the TMS's ``brake_mps2``. A vehicle whose limits
are worse than the TMS assumes may be judged able to stop when it is not: it then brakes as
hard as it may and can overrun its gate (the monitor reports any collision). The guarantee
is at the simulation's steps (``dt``) and the stop's samples, within the tolerances above.

The gate braking: ``a_max`` (the default) against ``a_brake`` = 2.5 m/s²: with ``j_max`` = 2
m/s³ the jerk limit caps a stop from 1.5 m/s at 1.73 m/s² anyway, 1.30 m instead of 1.50 m,
so ``a_brake`` buys about 0.13 s per approach at the price of emergency stops in ordinary
traffic (``benchmarks/README.md`` has the mission times of both). The holds above stay: they
make ``b`` slow down smoothly, in time, when they can; the gates are what safety rests on.
The safety monitor (:mod:`~traffic_opt.sim.monitor`) checks all of this independently, from
the vehicles' positions alone.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ProblemError
from ..tms import TMS, Itinerary, VehicleState
from .checks import check_braking, check_config, check_gate_spacing, check_period
from .clocks import advance_clocks, gates_of, place_of
from .disturbances import Disturbances
from .monitor import SafetyMonitor
from .outputs import csv_number
from .results import POSITION_COLUMNS, SimResult, TaskRecord
from .tasks import IdleVehicle, MissionLayout, NearestIdleAssigner, Task, task_itinerary
from .vehicle import PhysicalVehicle, VehicleLimits
from .zonelog import tick_zones

__all__ = ["POSITION_COLUMNS", "SimConfig", "SimResult", "Simulation", "TaskRecord"]


@dataclass(frozen=True)
class SimConfig:
    """Simulation parameters.

    Parameters
    ----------
    dt_s
        Simulation step (integration of the plan clocks, monitor checks).
    t_max_s
        Stop (mission incomplete) after this long.
    coupling_gain_1ps
        Gain ``k`` of the smooth approach to a hold (see the module notes).
    record_every_s
        Sampling of the position log (``None``: no log).
    deadlock_ticks, abort_after_deadlock_s
        Monitor window, and how long a deadlock may last before the run is stopped.
    hold
        The local controllers keep the plan's zone sequencing (``False`` only to show what
        happens without them).
    trace
        Log ``(t, vehicle, s)`` at every step in :attr:`SimResult.trace`.
    ideal
        Execute every plan exactly (the vehicle sits at ``s(τ)`` whatever the plan asks):
        the simulation of the paper. Default: physical vehicles (see the module notes).
    vehicle
        The vehicles' :class:`~traffic_opt.sim.vehicle.VehicleLimits` (default: the TMS's
        ``a_max``/``j_max``, or 1 m/s² and 2 m/s³ when it has none, and ``a_brake`` 2.5 m/s²).
    gate_brake_mps2
        The deceleration the physical vehicles keep in reserve for their zone gates (see the
        module notes), in ``[a_max, a_brake]``; ``None`` (default): ``a_max``. Give the TMS
        no weaker ``brake_mps2`` (its default, ``a_max``, is never weaker).
    """

    dt_s: float = 0.1
    t_max_s: float = 3600.0
    coupling_gain_1ps: float = 1.0
    record_every_s: float | None = 0.5
    deadlock_ticks: int = 30
    abort_after_deadlock_s: float = 60.0
    hold: bool = True
    trace: bool = False
    ideal: bool = False
    vehicle: VehicleLimits | None = None
    gate_brake_mps2: float | None = None

    def __post_init__(self):
        check_config(self)
        if self.vehicle is not None and not isinstance(self.vehicle, VehicleLimits):
            raise ProblemError(f"expected VehicleLimits or None, got {self.vehicle!r}", "vehicle")
        g = self.gate_brake_mps2
        if g is not None and (isinstance(g, bool) or not isinstance(g, (int, float))
                              or not (math.isfinite(g) and g > 0)):
            raise ProblemError(f"expected None or a finite number > 0, got {g!r}",
                               "gate_brake_mps2")


class _Agv:
    """Mutable per-vehicle state of the simulation."""

    __slots__ = (
        "a",
        "drop",
        "dwell_enter",
        "home",
        "id",
        "itin",
        "j",
        "mode",
        "park_xy",
        "phys",
        "pick",
        "pidx",
        "rho",
        "s",
        "saved",
        "task",
        "tau",
        "v",
    )

    def __init__(self, vid: str, home: str | None, park_xy: np.ndarray):
        self.id, self.home, self.park_xy = vid, home, np.asarray(park_xy, dtype=float)
        self.itin: Itinerary | None = None
        self.s = self.v = self.a = self.j = 0.0
        self.tau = 0.0
        self.rho = 1.0
        self.task: str | None = None
        self.pick = self.drop = -1
        self.mode = "home"  # home | busy | returning
        self.dwell_enter: dict[int, float] = {}
        self.pidx = -1
        self.saved = None
        self.phys: PhysicalVehicle | None = None

    def xy(self) -> np.ndarray:
        return self.park_xy if self.itin is None else self.itin.point(self.s)


class Simulation:
    """A mission: vehicles at their home docks, pallet tasks, the TMS, disturbances, a monitor.

    Parameters
    ----------
    layout
        The warehouse with loading gates and homes (:func:`~traffic_opt.sim.mission_layout`).
    tasks
        The tasks (:func:`~traffic_opt.sim.make_tasks`).
    n_agvs
        Number of vehicles; vehicle ``k`` (``agv{k}``) lives at ``layout.homes[k]``.
    tms
        The traffic manager (default ``TMS(layout.roadmap)``: ``lp`` + ``paper``, 1 s).
    assigner
        Object with ``assign(pending, idle, t_s) -> [(task id, vehicle id)]`` (default
        :class:`~traffic_opt.sim.NearestIdleAssigner`).
    disturbances
        Seeded events (default none).
    config
        :class:`SimConfig`.
    progress
        Show a tqdm bar over ticks (on a terminal only: in a log it would leave escape codes).
    """

    def __init__(self, layout: MissionLayout, tasks: Sequence[Task], n_agvs: int, *,
                 tms: TMS | None = None, assigner=None, disturbances: Disturbances | None = None,
                 config: SimConfig | None = None, progress: bool = False,
                 segment_options: dict | None = None):
        if isinstance(n_agvs, bool) or not (isinstance(n_agvs, (int, np.integer))
                                            and n_agvs >= 1):
            raise ProblemError(f"expected an integer >= 1, got {n_agvs!r}", "n_agvs")
        if n_agvs > len(layout.homes):
            raise ProblemError(f"the layout has {len(layout.homes)} homes", "n_agvs")
        rm = layout.roadmap
        self.roadmap = rm
        self.layout = layout
        self.tms = tms if tms is not None else TMS(rm)
        self.assigner = assigner if assigner is not None else NearestIdleAssigner(rm)
        self.disturbances = disturbances or Disturbances()
        self.config = config or SimConfig()
        check_period(self.tms.period_s, self.config.dt_s)
        check_gate_spacing(layout, n_agvs, self.tms.footprint_radius_m)
        self.progress = progress
        self.segment_options = dict(segment_options or {})
        self.agvs = [_Agv(f"agv{k}", layout.homes[k], rm.position(layout.homes[k]))
                     for k in range(n_agvs)]
        self.tasks = {k.id: k for k in tasks}
        if len(self.tasks) != len(tasks):
            raise ProblemError("task ids must be unique", "tasks")
        self._rec = {k.id: dict(vehicle=None, assigned_s=math.nan, picked_s=math.nan,
                                done_s=math.nan) for k in tasks}
        self._fixed = False

    @classmethod
    def from_itineraries(cls, roadmap, itineraries: Mapping[str, Itinerary], *,
                         tms: TMS | None = None, disturbances: Disturbances | None = None,
                         config: SimConfig | None = None, progress: bool = False) -> Simulation:
        """Vehicles that drive given itineraries (no tasks); the run ends when all arrived."""
        rm = getattr(roadmap, "roadmap", roadmap)
        self = cls.__new__(cls)
        self.roadmap, self.layout = rm, None
        self.tms = tms if tms is not None else TMS(rm)
        self.assigner = None
        self.disturbances = disturbances or Disturbances()
        self.config = config or SimConfig()
        check_period(self.tms.period_s, self.config.dt_s)
        self.progress = progress
        self.segment_options = {}
        self.agvs = []
        for vid, it in itineraries.items():
            agv = _Agv(vid, None, it.point(it.length_m))
            agv.itin, agv.s, agv.mode = it, float(it.start_m), "busy"
            self.agvs.append(agv)
        self.tasks, self._rec, self._fixed = {}, {}, True
        return self

    # ---- the run ---------------------------------------------------------------------------

    def run(self) -> SimResult:
        cfg = self.config
        dt = cfg.dt_s
        per_tick = max(1, round(self.tms.period_s / dt))
        rec_every = None if cfg.record_every_s is None else max(1, round(cfg.record_every_s / dt))
        self.monitor = SafetyMonitor(self.tms.footprint_radius_m,
                                     deadlock_ticks=cfg.deadlock_ticks)
        ids = [a.id for a in self.agvs]
        self.positions: list = []
        self.events: list = []
        self.dwells: list = []
        self._moved = 0.0
        self._busiest = None
        self._trace: list = []
        self._zones: list = []
        self._peaks = np.full(4, -np.inf)  # planned |a|, |j|; driven |a|, |j|
        self._counts = np.zeros(4)  # vehicle-steps in a plan, |a| over, |j| over, sum of lag
        self._max_lag = 0.0
        self._gates = gates_of(None)
        tms = self.tms
        self._limits = cfg.vehicle or VehicleLimits(tms.a_max_mps2 or 1.0, tms.j_max_mps3 or 2.0)
        if not cfg.ideal:
            check_braking(tms, self._limits, cfg.gate_brake_mps2)
        bar = None
        if self.progress:
            from tqdm.auto import tqdm

            bar = tqdm(desc=f"{len(self.agvs)} AGVs, ticks", unit="tick", leave=False,
                       disable=None)  # off when stderr is not a terminal (a log file)
        n_steps = math.ceil(cfg.t_max_s / dt)
        mission, stuck_since = math.nan, math.nan
        for n in range(n_steps + 1):
            t = round(n * dt, 9)  # the clock, without the float noise of n * dt
            if n % per_tick == 0:
                self._tick(t)
                if bar is not None:
                    bar.update()
                stuck = self.monitor.tick(t, self._moved, self._pending(),
                                          [a.id for a in self.agvs if a.mode != "home"])
                self._moved = 0.0
                if stuck:
                    stuck_since = t if math.isnan(stuck_since) else stuck_since
                    if t - stuck_since >= cfg.abort_after_deadlock_s:
                        break
                else:
                    stuck_since = math.nan
            if rec_every is not None and n % rec_every == 0:
                self._record(t)
            self.monitor.step(t, ids, np.array([a.xy() for a in self.agvs]))
            if cfg.trace:
                self._trace += [(t, a.id, a.s if a.itin is not None else math.nan)
                                for a in self.agvs]
            if self._finished():
                mission = t
                break
            self._step(t, dt)
        if bar is not None:
            bar.close()
        if self._fixed:
            tasks = ()
        else:
            tasks = tuple(TaskRecord(k, self.tasks[k].pickup, self.tasks[k].drop, **r)
                          for k, r in self._rec.items())
        return SimResult(len(self.agvs), mission, not math.isnan(mission), tasks,
                         self.monitor.report(), tuple(self.tms.records), self.positions,
                         tuple(self.events), tuple(self.dwells), self._busiest,
                         self._trace, tuple(self._zones),
                         *(float(x) if x >= 0 else math.nan for x in self._peaks),
                         "ideal" if cfg.ideal else "physical", *self._shares())

    def _shares(self) -> tuple:
        n, a_over, j_over, lag = self._counts
        if n == 0:
            return math.nan, math.nan, math.nan, math.nan
        return a_over / n, j_over / n, lag / n, self._max_lag

    def _pending(self) -> bool:
        if self._fixed:
            return any(a.mode != "home" for a in self.agvs)
        return any(math.isnan(r["done_s"]) for r in self._rec.values())

    def _finished(self) -> bool:
        if self._fixed:
            return all(a.mode == "home" for a in self.agvs)
        return not self._pending()

    def _record(self, t: float) -> None:
        for a in self.agvs:
            x, y = a.xy()
            lag = t - a.tau if a.pidx >= 0 else 0.0
            self.positions.append((csv_number(t), a.id, csv_number(x), csv_number(y),
                                   csv_number(a.v), csv_number(a.a), csv_number(a.j),
                                   csv_number(max(lag, 0.0))))

    # ---- ticks -----------------------------------------------------------------------------

    def _idle(self) -> list[IdleVehicle]:
        out = []
        for a in self.agvs:
            if a.mode == "home":
                out.append(IdleVehicle(a.id, a.home))
            elif a.mode == "returning":
                _, lane, u, length = self._lane_of(a)
                end = self.roadmap.nodes[int(self.roadmap.lane_ends[lane, 1])].id
                out.append(IdleVehicle(a.id, place_of(self.roadmap, end), length - u))
        return out

    def _lane_of(self, a: _Agv):
        j, m, u = a.itin.locate(a.s)
        route = a.itin.legs[j].route
        lane = int(route.lanes[m])
        length = float(route.lane_start_m[m + 1] - route.lane_start_m[m])
        return j, lane, u, length

    def _assign(self, t: float) -> list[_Agv]:
        pending = [self.tasks[k] for k, r in self._rec.items() if r["vehicle"] is None]
        if not pending:
            return []
        idle = self._idle()
        if not idle:
            return []
        by_id = {a.id: a for a in self.agvs}
        changed = []
        for task_id, vid in self.assigner.assign(pending, idle, t):
            a, task = by_id[vid], self.tasks[task_id]
            try:
                if a.mode == "home":
                    it, pick, drop = task_itinerary(self.roadmap, task, a.home, start=a.home,
                                                    segment_options=self.segment_options)
                    s_new = 0.0
                else:
                    _, lane, u, length = self._lane_of(a)
                    u = min(u, length - 1e-6)
                    it, pick, drop = task_itinerary(self.roadmap, task, a.home, lane=lane,
                                                    s_in_lane_m=u,
                                                    segment_options=self.segment_options)
                    s_new = u
            except ProblemError:
                continue  # unreachable from here: leave the task for later
            a.saved = (a.itin, a.s, a.mode, a.task, a.pick, a.drop, dict(a.dwell_enter))
            a.itin, a.s, a.mode, a.task, a.pick, a.drop = it, s_new, "busy", task_id, pick, drop
            a.dwell_enter = {}
            self._rec[task_id]["vehicle"] = vid
            changed.append(a)
        return changed

    def _tick(self, t: float) -> None:
        changed = [] if self._fixed else self._assign(t)
        states = []
        for a in self.agvs:
            if a.itin is not None and a.itin.arrived(a.s):
                # the TMS leaves a vehicle this close to its end out of its ticks: it would
                # never be stepped again, so it arrives now (a physical vehicle at rest may
                # stop a micrometre short of its plan's end)
                a.s = a.itin.length_m
                self._events(a, t, at_end=True)
            if a.itin is None:
                continue
            states.append(VehicleState(a.id, a.itin, a.s, a.v, a.a, self._dwell_left(a, t)))
        rec = self.tms.tick(t, states)
        if rec.ok:
            active = self.tms.active
            index = {} if active is None else {v: i for i, v in enumerate(active.ids)}
            for a in self.agvs:
                a.pidx = index.get(a.id, -1)
                a.tau = t
                if a.pidx >= 0 and not self.config.ideal:
                    a.phys = PhysicalVehicle(self._limits, s_m=a.s, v_mps=max(a.v, 0.0),
                                             a_mps2=a.a, t_s=t,
                                             gate_brake_mps2=self.config.gate_brake_mps2)
                    a.phys.set_plan(active.plan.trajectories[a.pidx],
                                    s0_m=float(active.s0_m[a.pidx]), tau_s=t)
            self._gates = gates_of(active)
            if active is not None and (self._busiest is None or active.plan.problem.n_conflicts
                                       > self._busiest.n_conflicts):
                self._busiest = active.plan.problem
            self._zones.append(tick_zones(t, active))
            if active is not None:
                figures = active.plan.report.figures
                for k, key in enumerate(("peak_abs_a_mps2", "peak_abs_j_mps3")):
                    self._peaks[k] = max(self._peaks[k], *figures.get(key, {}).values(), -1.0)
            for a in changed:
                self._rec[a.task]["assigned_s"] = t
                self.events.append((t, a.id, "assigned", a.task))
        else:
            for a in changed:  # the plan does not know the new itineraries: undo them
                self._rec[a.task]["vehicle"] = None
                a.itin, a.s, a.mode, a.task, a.pick, a.drop, a.dwell_enter = a.saved
            self.events.append((t, None, "tick_failed", rec.message))
        for a in changed:
            a.saved = None

    def _dwell_left(self, a: _Agv, t: float) -> float | None:
        it = a.itin
        k = it.segment_at(a.s)
        j = int(it.segment_dwell[k])
        if j < 0 or j not in a.dwell_enter:
            return None
        return max(it.dwell_s[j] - (t - a.dwell_enter[j]), 0.0)

    # ---- steps -----------------------------------------------------------------------------

    def _step(self, t: float, dt: float) -> None:
        active = self.tms.active
        planned = [a for a in self.agvs if a.pidx >= 0 and a.itin is not None]
        if active is None or not planned:
            for a in self.agvs:
                a.v = a.a = 0.0
            return
        ids = [a.id for a in self.agvs]
        free_all = self.disturbances.rate(ids, t)
        n = len(active.ids)
        tau = np.full(n, np.inf)  # vehicles of the plan that have left it never constrain
        free = np.ones(n)
        for k, a in enumerate(self.agvs):
            if a.pidx >= 0:
                tau[a.pidx] = a.tau
                free[a.pidx] = free_all[k]
        prec = active.precedence if self.config.hold else np.zeros((0, 2), dtype=int)
        tau_new = advance_clocks(tau, free, dt, prec, active.exit_first_s,
                                 active.entry_second_s, self.config.coupling_gain_1ps)
        lim = self._limits
        if not self.config.ideal and self.config.hold:
            # the gates: b's zone entry stays closed while a's clock has not passed X_a
            first, exit_s, where, offsets = self._gates
            closed = tau[first] < exit_s
            for a in planned:
                lo, hi = offsets[a.pidx], offsets[a.pidx + 1]
                a.phys.set_gates(where[lo:hi][closed[lo:hi]])
        for a in planned:
            i = a.pidx
            if not self.config.ideal:
                self._drive(a, float(tau_new[i]), bool(free[i] < 1.0), dt, t)
                continue
            traj = active.plan.trajectories[i]
            rho = (tau_new[i] - a.tau) / dt
            s_new = float(active.s0_m[i] + traj(tau_new[i]))
            vp, ap = float(traj(tau_new[i], 1)), float(traj(tau_new[i], 2))
            v = rho * vp
            self._moved += abs(s_new - a.s)
            acc = rho * rho * ap + (rho - a.rho) / dt * vp
            a.j = (acc - a.a) / dt
            self._count(abs(acc), abs(a.j), t + dt - float(tau_new[i]), lim)
            a.a = acc
            a.v, a.s, a.tau, a.rho = max(v, 0.0), s_new, float(tau_new[i]), rho
            self._events(a, round(t + dt, 9))
        for a in self.agvs:
            if a.pidx < 0:
                a.v = a.a = a.j = 0.0

    def _drive(self, a: _Agv, tau_target: float, emergency: bool, dt: float, t: float) -> None:
        """One step of a physical vehicle towards its target clock."""
        veh = a.phys
        s_old = a.s
        veh.step(dt, tau_target_s=tau_target if tau_target < veh.tau_s + dt - 1e-12 else None,
                 emergency=emergency)
        a.s, a.v, a.a, a.j, a.tau = veh.s_m, veh.v_mps, veh.a_mps2, veh.j_mps3, veh.tau_s
        self._moved += abs(a.s - s_old)
        self._count(veh.peak_a_mps2, veh.peak_j_mps3, veh.lag_s, self._limits)
        self._events(a, round(t + dt, 9))

    def _count(self, a_abs: float, j_abs: float, lag: float, lim: VehicleLimits) -> None:
        self._peaks[2] = max(self._peaks[2], a_abs)
        self._peaks[3] = max(self._peaks[3], j_abs)
        self._counts += (1.0, a_abs > lim.a_max_mps2 + 1e-9, j_abs > lim.j_max_mps3 + 1e-9,
                         max(lag, 0.0))
        self._max_lag = max(self._max_lag, lag)

    def _events(self, a: _Agv, t: float, at_end: bool = False) -> None:
        it = a.itin
        starts = it.dwell_start_m
        for j in range(starts.size):
            if j not in a.dwell_enter and a.s >= starts[j] - 1e-9:
                a.dwell_enter[j] = t
            if j in a.dwell_enter and a.s >= starts[j] + it.dwell_length_m - 1e-9 and \
                    (j, "done") not in a.dwell_enter:
                a.dwell_enter[(j, "done")] = t
                self.dwells.append((a.id, j, it.dwell_s[j], t - a.dwell_enter[j]))
                if j == a.pick:
                    self._rec[a.task]["picked_s"] = t
                    self.events.append((t, a.id, "picked", a.task))
                elif j == a.drop:
                    self._rec[a.task]["done_s"] = t
                    self.events.append((t, a.id, "done", a.task))
                    a.task, a.mode, a.pick, a.drop = None, "returning", -1, -1
        if at_end or (it.arrived(a.s) and
                      a.tau >= self.tms.active.plan.trajectories[a.pidx].t_end):
            a.park_xy = it.point(it.length_m)
            a.itin, a.mode, a.pidx, a.v, a.a = None, "home", -1, 0.0, 0.0
            a.dwell_enter = {}
            self.events.append((t, a.id, "arrived", None))
