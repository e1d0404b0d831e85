"""``SimResult.vehicle_ticks`` (issue 21's measure): vehicle-ticks within the limits, by
hand from tick records, and as the TMS records them."""

from __future__ import annotations

from tests.sim.traces import crossing_itineraries
from traffic_opt.sim import SimConfig, Simulation
from traffic_opt.sim.monitor import MonitorReport
from traffic_opt.sim.results import SimResult
from traffic_opt.tms import TMS, TickRecord


def _tick(ok, n, over, status="optimal"):
    return TickRecord(0.0, ok, n, 0, 0.0, 0.0, 0.0, 0.0, 0.0, status, "", over)


def test_vehicle_ticks_by_hand():
    """Ticks of 3 vehicles (none over), 3 (two over), 2 (failed: both count as not within)
    and an idle one (0 vehicles): 3 + 1 + 0 = 4 of 3 + 3 + 2 = 8."""
    ticks = (
        _tick(True, 3, 0),
        _tick(True, 3, 2, "limits_exceeded"),
        _tick(False, 2, 0, "failed"),
        _tick(True, 0, 0, "idle"),
    )
    monitor = MonitorReport((), (), float("inf"), None, float("nan"), 0)
    r = SimResult(3, 10.0, True, (), monitor, ticks)
    assert r.vehicle_ticks == (4, 8)
    assert r.summary()["within_limits_vehicle_ticks"] == 4
    assert r.summary()["vehicle_ticks"] == 8


def test_the_tms_records_the_vehicles_over_their_limits():
    """The paper's pair on the crossing asks for more than a_max (its plans jump in
    speed); the drivable pipeline does not: the record counts what the verifier found."""
    for pipeline, over in (("paper", True), ("drivable", False)):
        rm, its = crossing_itineraries()
        cfg = SimConfig(t_max_s=3.0, record_every_s=None)
        r = Simulation.from_itineraries(rm, its, tms=TMS(rm, pipeline=pipeline), config=cfg).run()
        first = r.ticks[0]
        plan_over = first.status == "limits_exceeded"
        assert plan_over == over and (first.n_over_limits > 0) == over
        within, n = r.vehicle_ticks
        assert n == sum(t.n_vehicles for t in r.ticks) and (within < n) == over
