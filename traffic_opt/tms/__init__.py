"""The receding-horizon traffic management system (TMS): re-plan every period from the state.

Use::

    tms = TMS(warehouse.roadmap, formulation="lp", smoother="paper", period_s=1.0)
    for t in ticks:
        result = tms.tick(t, states)          # states: VehicleState per moving vehicle
        plan = tms.active                     # the plan to execute until the next tick

A vehicle's remaining route is an :class:`Itinerary`: one or more legs (routes cut into
segments, :class:`~traffic_opt.geometry.SegmentedPath`) joined by *dwells* (a pallet is loaded
or unloaded). A dwell is one short *creep segment* (``dwell_length_m``, 5 cm by default) whose
speed bound ``v_max = length / dwell`` makes the vehicle spend at least the dwell time there:
the Problem semantics then cover a stop in mid-path without any new concept, and a vehicle
dwelling in another's way simply occupies that conflict zone.

The tick (:meth:`TMS.tick`)
---------------------------
1. Conflict zones between the itineraries are computed once per set of itineraries and
   cached, so that zones do not shift from tick to tick: zones per *place*, each with k
   occupancies (:func:`~traffic_opt.tms.zones.place_table`:
   :func:`~traffic_opt.geometry.find_conflicts` with ``follow_zones="place"`` on every leg,
   mapped onto the itineraries' global segment numbering; an occupancy touching a leg end is
   extended over the dwell there). Its size grows with the (vehicle, zone) occupancies, not
   with pairs of vehicles (the pairwise rows of :func:`zone_table` remain for the VDA 5050
   master's locks).
2. The problem is rebuilt from the vehicles' current arc positions
   (:class:`~traffic_opt.tms.horizon.HorizonBuilder`), vectorised over the occupancies: the
   current segment becomes a partial first segment, occupancies a vehicle has passed are
   dropped (and zones left with one vehicle), and a vehicle inside a zone (or committed to
   it) gets the range ``[0, last]``: the Problem semantics make it go first. (If two are
   inside or committed, which only a brand-new itinerary can cause, the one first in the
   previous plan's sequence of the zone, else the one closer to leaving, keeps precedence
   and the others' ranges start at their next segment; an occupancy that is only the
   vehicle's current segment is dropped.) A crossing order is a sequence per zone
   (:attr:`ActivePlan.order`), and the plan's sequencing rows, which the vehicles' gates
   keep, are its consecutive occupancies only.
3. Speed bounds get acceleration caps (``a_plan_mps2``,
   :func:`~traffic_opt.kinematics.mean_reachable_speed`): from the current speed at the start,
   to rest before every dwell and at the end, from rest after every dwell, so that Step 1 does
   not ask for the impossible.
4. Step 1 (``formulation``), Step 2 (``smoother``, from the current ``(v, a)`` through
   ``Vehicle.v0_mps/a0_mps2``) and the verifier run through :func:`traffic_opt.plan` (or the
   formulation's ``solve`` and :func:`traffic_opt.smooth`).

Crossing orders are tried in turn, each only if the one before gives an infeasible LP
(:class:`~traffic_opt.tms.ordering.OrderCascade`): first-come-first-served per encounter
(:func:`fcfs_order`, the default ``order_rule``), then the previous plan's order on the zones
it knew (FCFS on new ones), then the precedence-graph heuristic, then the exact MILP within
half a period. A formulation that takes a fixed order (``lp``: ``chooses_order`` false)
solves each candidate itself, and the tick then fails fast; the others get a last free run
(``qp``/``nlp``/``milp`` choose their own order). A formulation with ``improves_order``
(``lp``'s default ``ordering="improve"``) then improves the first feasible candidate's order
within ``order_budget_s`` (15 % of the period), the previous tick's order being tried first,
so that the improvement carries over from tick to tick (issue 22). ``order_hold_s`` (off by
default) adds hysteresis: the improved order replaces the executed one only if it saves that
much travel time per vehicle whose order it reverses
(:func:`~traffic_opt.tms.ordering.switch_pays`).

Two pipelines, one argument apart: ``TMS(roadmap, pipeline="paper")`` (the default) is the
paper's pair, ``lp`` without kinematic rows and the ``paper`` smoother;
``TMS(roadmap, pipeline="drivable")`` is ``lp`` with its kinematic rows, the ``spline``
smoother and the continuation below. ``formulation=``/``smoother=`` (and the other options)
override a pipeline's choice one by one. When no crossing order is feasible with the kinematic
rows, a drivable tick plans once more without them: a verified plan over the limits
(``limits_exceeded``) rather than a failed tick. Within the limits is measured, not
guaranteed (``benchmarks.tms``; benchmarks/README.md, issue 21).

Drivable plans in the loop (``continuation=True``, with ``formulation_options={"kinematic":
True}`` and the ``spline`` smoother): the previous plan's *continuation* (its remaining segment
entry times) is kept feasible and preferred for every vehicle that is on its plan. Bounds are
widened to contain it, the kinematic rows it violates are relaxed to it, the partial first
segment keeps its time, and an L1 tie-break pulls the LP's many equally fast optima towards
it. Without this, the rows on the partial first segment contradict the plan being driven
(infeasible orders), and a re-timed short remainder needs a huge jerk.

If the tick fails (``InfeasibleError``/``SolverError``), the TMS keeps the previous verified
plan (:attr:`TMS.active` is unchanged) and records the failure in :attr:`TMS.records`; the
caller keeps executing it (vehicles that the old plan does not know keep their old itinerary).

Timing of every tick (zones, build, Step 1, Step 2 with verification, total) is recorded.

Modules: :mod:`.itinerary` (:class:`Itinerary`), :mod:`.zones` (:func:`zone_table`),
:mod:`.horizon` (the rebuild of item 2, and the continuation), :mod:`.ordering`
(:func:`fcfs_order`, the cascade), :mod:`.state` (:class:`VehicleState`, :class:`ActivePlan`,
:class:`TickRecord`) and :mod:`.manager` (:class:`TMS`).
"""

from .horizon import GATE_MARGIN_M, zone_key
from .itinerary import ARRIVED_M, Itinerary
from .manager import PIPELINES, TMS
from .ordering import fcfs_order
from .state import ActivePlan, TickRecord, VehicleState
from .zones import zone_table

__all__ = ["ARRIVED_M", "GATE_MARGIN_M", "PIPELINES", "TMS", "ActivePlan", "Itinerary",
           "TickRecord", "VehicleState", "fcfs_order", "zone_key", "zone_table"]
