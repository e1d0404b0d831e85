"""The TMS with a clearance time (the VDA 5050 master's release allowance): every zone's second
vehicle enters at least ``clearance_time_s`` after the first has left (read off the plan)."""

from __future__ import annotations

import numpy as np
import pytest

from traffic_opt.errors import ProblemError
from traffic_opt.tms import TMS, Itinerary, VehicleState


@pytest.mark.parametrize("clearance", [0.0, 2.0])
def test_ticks_keep_the_clearance(wh, clearance):
    rm, seg = wh
    its = {"A": Itinerary((seg("g0", "a3.0"),)), "B": Itinerary((seg("g1", "a4.0"),))}
    tms = TMS(rm, clearance_time_s=clearance)
    rec = tms.tick(0.0, [VehicleState(k, it, 0.0) for k, it in its.items()])
    assert rec.ok, rec.message
    act = tms.active
    assert act.plan.problem.clearance_time_s == clearance
    gaps = act.entry_second_s - act.exit_first_s
    assert gaps.size and np.all(gaps >= clearance - 1e-6)
    if clearance:  # the plain TMS plans with none: some zone is closer than 2 s there
        plain = TMS(rm)
        plain.tick(0.0, [VehicleState(k, it, 0.0) for k, it in its.items()])
        p = plain.active
        assert np.min(p.entry_second_s - p.exit_first_s) < clearance


def test_bad_clearance(wh):
    with pytest.raises(ProblemError, match="clearance_time_s"):
        TMS(wh[0], clearance_time_s=-1.0)
