"""``TMS(pipeline=...)``: the paper's pair and the drivable loop one argument apart, with
``formulation``/``smoother``/... overriding a pipeline's choice one by one (issue 21)."""

from __future__ import annotations

import numpy as np
import pytest

from traffic_opt.errors import ProblemError
from traffic_opt.tms import PIPELINES, TMS, Itinerary, VehicleState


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
    assert paper.order_budget_s == pytest.approx(0.15) and paper.smoother_options == {}
    assert (drivable.formulation, drivable.smoother, drivable.continuation) == (
        "lp",
        "spline",
        True,
    )
    assert drivable.order_budget_s == 0
    assert drivable.smoother_options == {"time_limit_s": 0.25}
    assert _kinematic_rows(paper, _states(seg)) == 0
    assert _kinematic_rows(drivable, _states(seg)) > 0


def test_options_override_within_a_pipeline(wh):
    rm, seg = wh
    t = TMS(rm, pipeline="drivable", smoother="paper")
    # the paper smoother takes no time limit; the rows and the continuation stay
    assert t.smoother == "paper" and t.smoother_options == {} and t.continuation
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
