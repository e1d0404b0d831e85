"""The TMS keeps the crossing order being executed unless a switch pays for itself
(``TMS(order_hold_s=...)``, :func:`traffic_opt.tms.ordering.switch_pays`).

The hand case: ``a`` and ``b`` cross one zone, segment 2 of both 4-segment paths (segments
1 m, at most 1 m/s); ``a`` is released at 0, ``b`` at −0.1 s (the tick's problem measures
each travel time from its vehicle's release).

* ``a`` first: ``a`` is in the zone during [2, 3] s and leaves at 3 s; ``b`` would enter at
  1.9 s and waits 1.1 s. Travel times 4 and 5.1 s: total 9.1 s.
* ``b`` first: ``b`` is in the zone during [1.9, 2.9] s; ``a`` waits 0.9 s. Travel times
  4.9 and 4 s: total 8.9 s.

So ``b`` first saves 0.2 s in total (0.1 s of mean travel time, which the order search finds
from the held ``a`` first), and the switch changes the order of both vehicles: it pays iff
0.2 ≥ 2 ``hold_s``, i.e. ``hold_s`` ≤ 0.1 s. (The LP's 1e-6 s safety margin per order edge
is the same in both orders.)
"""

from __future__ import annotations

import numpy as np
import pytest

import traffic_opt as to
from formulations.lp import LP
from traffic_opt.errors import ProblemError
from traffic_opt.tms import TMS
from traffic_opt.tms.horizon import Horizon
from traffic_opt.tms.ordering import executed_order, switch_pays
from traffic_opt.tms.state import ActivePlan

KEY = ("a", "b", "zone")  # the zone's identity across ticks (any hashable)
A_FIRST = (("a", 2), ("b", 2))  # its crossing sequence: occupancies (vehicle, first segment)


def crossing() -> to.Problem:
    def veh(vid, release):
        return to.Vehicle(vid, [1.0] * 4, [0.1] * 4, [1.0] * 4, release_time_s=release)

    return to.Problem((veh("a", 0.0), veh("b", -0.1)), (to.Conflict(("a", "b"), ((2, 2), (2, 2))),))


def solved(problem, first: str) -> to.Schedule:
    order = np.array([problem.vehicle_index(first)])
    return LP(kinematic=False, diagnose=False).solve(problem, order=order)


def test_the_hand_case_travel_times():
    p = crossing()
    a_first, b_first = solved(p, "a"), solved(p, "b")
    assert a_first.travel_times_s == pytest.approx([4.0, 5.1], abs=1e-5)
    assert b_first.travel_times_s == pytest.approx([4.9, 4.0], abs=1e-5)


@pytest.mark.parametrize("hold_s, pays", [(0.0, True), (0.09, True), (0.11, False), (1.0, False)])
def test_a_switch_pays_iff_it_saves_hold_s_per_vehicle_whose_order_changes(hold_s, pays):
    p = crossing()
    executed = executed_order(p, (KEY,), {KEY: A_FIRST})
    assert executed.tolist() == [0]
    assert switch_pays(solved(p, "a"), solved(p, "b"), executed, hold_s) is pays


def test_a_zone_the_previous_plan_did_not_know_switches_for_free():
    p = crossing()
    executed = executed_order(p, (KEY,), {("other", "zone"): A_FIRST})
    assert executed.tolist() == [-1]
    assert switch_pays(solved(p, "a"), solved(p, "b"), executed, 10.0)


@pytest.mark.parametrize("hold_s, first", [(0.0, "b"), (0.05, "b"), (0.15, "a")])
def test_the_tms_keeps_the_executed_order_unless_the_switch_pays(wh, hold_s, first):
    """The tick's plan when the previous plan sends ``a`` first: the order search finds
    ``b`` first (0.2 s less in total, see the module), which the TMS takes only while
    0.2 ≥ 2 ``hold_s``; the plan is verified either way."""
    p = crossing()
    tms = TMS(
        wh[0], order_budget_s=None, order_hold_s=hold_s, formulation_options={"budget_s": None}
    )
    held = to.smooth(solved(p, "a"), "paper")
    tms.active = ActivePlan.of(held, 0.0, (), (KEY,), np.zeros(2))
    assert tms.active.order == {KEY: A_FIRST}
    plan = tms.plan(Horizon(p, (KEY,), np.zeros(2)))
    assert plan.ok
    assert p.vehicle_ids[int(plan.schedule.order_first[0])] == first
    expected = {"a": 9.1, "b": 8.9}[first]
    assert float(np.sum(plan.schedule.travel_times_s)) == pytest.approx(expected, abs=1e-4)


def test_order_hold_s_is_checked_and_auto_is_the_pipelines(wh):
    assert TMS(wh[0]).order_hold_s == 0.0  # measured: no rule helps the jam, see TMS
    assert TMS(wh[0], order_hold_s=1).order_hold_s == 1.0
    for bad in (-1.0, float("nan"), "big"):
        with pytest.raises(ProblemError, match="order_hold_s"):
            TMS(wh[0], order_hold_s=bad)
