"""``traffic_opt.drivable``: plans within the limits from the LP at the whole a_max and the
``zone_spline``."""

from __future__ import annotations

import numpy as np
import pytest

import traffic_opt as to
from traffic_opt.drivable import drivable_plan, over_limits
from traffic_opt.synthetic import crossing_lanes


@pytest.fixture(scope="module")
def lanes():
    return crossing_lanes(4, a_max_mps2=1.0, j_max_mps3=2.0, seed=2)


def test_drivable_plan_within_the_limits_and_no_faster_than_the_paper_lp(lanes):
    pl = drivable_plan(lanes)
    assert pl.report.ok and pl.report.limits_ok and pl.status == "optimal"
    assert over_limits(pl).size == 0
    # the kinematic rows only add constraints to the paper's LP of the same order: the
    # mean travel time cannot be below it
    paper = to.solve(lanes, "lp", kinematic=False, ordering="heuristic")
    assert pl.schedule.mean_travel_time_s >= paper.mean_travel_time_s - 1e-9
    # and the default drivable pair (rows at the min-jerk share, spline) is no faster here
    default = to.plan(lanes, "lp", "spline", formulation_options={"ordering": "heuristic"})
    assert pl.schedule.mean_travel_time_s <= default.schedule.mean_travel_time_s + 1e-9


def test_over_limits_of_a_plan_with_speed_jumps(lanes):
    # the "none" smoother's speed jumps are infinite accelerations: every vehicle is over
    pl = to.smooth(to.solve(lanes, "lp", ordering="heuristic"), "none")
    assert over_limits(pl).tolist() == list(range(lanes.n_vehicles))


def test_rounds_must_be_positive(lanes):
    with pytest.raises(ValueError, match="rounds"):
        drivable_plan(lanes, rounds=0)
    assert np.isfinite(drivable_plan(lanes, rounds=1).schedule.mean_travel_time_s)
