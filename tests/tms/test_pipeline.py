"""``TMS(pipeline=...)``: the paper's pair and the drivable loop one argument apart, with
``formulation``/``smoother``/... overriding a pipeline's choice one by one (issue 21)."""

from __future__ import annotations

import numpy as np
import pytest

from traffic_opt.errors import InfeasibleError, ProblemError
from traffic_opt.problem import Conflict, Problem, Vehicle
from traffic_opt.tms import PIPELINES, TMS, Itinerary, VehicleState
from traffic_opt.tms.horizon import Horizon


def _kinematic_rows(tms, states):
    """Rows of the tick's Step-1 program beyond the zone rows (0 without kinematic rows)."""
    assert tms.tick(0.0, states).ok
    s = tms.active.plan.schedule
    return s.n_constraints - s.problem.n_conflicts


def _states(seg):
    its = {"A": Itinerary((seg("g0", "a4.2"),)), "B": Itinerary((seg("g1", "a1.3"),))}
    return [VehicleState(v, it, 0.0) for v, it in its.items()]


def test_each_pipeline_sets_its_pair(wh):
    rm, seg = wh
    paper, drivable = TMS(rm), TMS(rm, pipeline="drivable")
    assert set(PIPELINES) == {"paper", "drivable"}
    assert paper.pipeline == "paper"  # the default until the drivable one meets the targets
    assert (paper.formulation, paper.smoother, paper.continuation) == ("lp", "paper", False)
    assert paper.order_budget_s == pytest.approx(0.15)
    assert paper.smoother_options == {"cap_boundaries": True}  # see tests/tms/test_slow_lane
    assert (drivable.formulation, drivable.smoother, drivable.continuation) == (
        "lp",
        "spline",
        True,
    )
    assert drivable.order_budget_s == 0
    assert drivable.smoother_options == {"work_limit": 4e6}  # deterministic, see manager
    assert _kinematic_rows(paper, _states(seg)) == 0
    assert _kinematic_rows(drivable, _states(seg)) > 0


def test_options_override_within_a_pipeline(wh):
    rm, seg = wh
    t = TMS(rm, pipeline="drivable", smoother="paper")
    # the paper smoother takes no time limit; the rows and the continuation stay
    assert t.smoother == "paper" and t.smoother_options == {"cap_boundaries": True}
    assert t.continuation
    assert _kinematic_rows(t, _states(seg)) > 0
    t = TMS(
        rm,
        pipeline="drivable",
        formulation_options={"kinematic": False},
        continuation=False,
        order_budget_s=0.1,
    )
    assert not t.continuation and t.order_budget_s == 0.1
    assert _kinematic_rows(t, _states(seg)) == 0
    t = TMS(rm, pipeline="paper", smoother="spline", formulation_options={"kinematic": True})
    assert t.smoother_options == {} and not t.continuation  # no drivable extras
    assert _kinematic_rows(t, _states(seg)) > 0


def test_unknown_pipeline_and_drivable_conflicts_name_the_field(wh):
    rm, _ = wh
    with pytest.raises(ProblemError, match="pipeline"):
        TMS(rm, pipeline="fast")
    for name, value in (("pipeline", "paper"), ("smoother", "paper"), ("continuation", False)):
        with pytest.raises(ProblemError, match=name):
            TMS.drivable(rm, **{name: value})


def test_drivable_pipeline_is_tms_drivable(wh):
    """The two ways of asking for the drivable pipeline plan the same tick (the loop is
    deterministic there: no order improvement), within the limits."""
    rm, seg = wh
    speeds = []
    for tms in (TMS(rm, pipeline="drivable"), TMS.drivable(rm)):
        assert tms.tick(0.0, _states(seg)).ok
        assert tms.active.plan.status == "optimal"
        speeds.append(tms.active.plan.schedule.speed_mps)
    np.testing.assert_array_equal(speeds[0], speeds[1])


def _no_drivable_order():
    """A starts at rest inside a 1 m zone that B, which cannot wait (v_min = 1 m/s, moving
    at 1 m/s, 1 m before the zone), enters by t = 1 s. A first is forced (it is inside).
    Within a_max = 1 m/s², A needs at least sqrt(2 · 1 m / a_max) = 1.41 s to leave the
    zone (s = a t² / 2): no drivable plan exists, for any order. The paper's LP lets A leave
    at 1.5 m/s, at 0.67 s, before B enters at 1 s at the latest."""
    ones = np.ones(3)
    a = Vehicle("A", ones, np.full(3, 0.05), np.full(3, 1.5), a_max_mps2=1.0, j_max_mps3=2.0)
    b = Vehicle(
        "B", ones, np.full(3, 1.0), np.full(3, 1.5), v0_mps=1.0, a_max_mps2=1.0, j_max_mps3=2.0
    )
    p = Problem((a, b), (Conflict(("A", "B"), ((0, 0), (1, 1))),), 0.0)
    return Horizon(p, (("A", "B", "a", "b", 0, 1),), np.zeros(2), None)


def test_drivable_pipeline_plans_without_rows_when_no_order_is_drivable(wh):
    rm, _ = wh
    h = _no_drivable_order()
    plan = TMS(rm, pipeline="drivable").plan(h)
    assert plan.status == "limits_exceeded" and plan.extra["kinematic_rows_dropped"]
    t = plan.schedule.vehicle_times(0)
    assert t[1] <= 1.0  # A leaves the zone before B can have entered it
    assert plan.trajectories[0].peak_abs(2) > 1.0  # over a_max, as derived above
    # outside the drivable pipeline rows that were asked for stay a failure
    with pytest.raises(InfeasibleError):
        TMS(rm, formulation_options={"kinematic": True}).plan(h)
