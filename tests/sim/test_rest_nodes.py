"""Issue 19: the default TMS (``lp`` + ``paper``, no continuation) drives through kinks.

Before kinks were rest nodes, the segments touching a kink were capped at a 0.2 m/s crawl.
A vehicle standing at the start of such a segment, followed by a 1 m/s one, got the paper
smoother's three-phase piece there (the FixFix quintic from rest to 1 m/s with a mean of
0.2 m/s reverses): stand still for half of the segment's 4.2 s, then go. The TMS re-plans
every second from the measured (unchanged) state, so every tick planned the same standing
phase again and the vehicle never moved: the simulation reported a deadlock (Demo-01 with
the default TMS stopped at 64 s). With rest nodes, the vehicle brakes to rest at the
kink and the next segment's bound is the lane's again, so the loop completes.

The layout of ``tests/geometry/test_curves.py``: a polyline a → b with a vertex kink at √5 m,
a joint kink at b, then a NURBS quarter circle to c.
"""

import math
import warnings

import numpy as np
import pytest

from tests.geometry.test_curves import _doc
from traffic_opt.geometry import (
    Roadmap,
    make_scenario,
    segment_route,
    shipped_layout,
    shortest_route,
)
from traffic_opt.geometry.imports import LayoutWarning
from traffic_opt.sim import SimConfig, Simulation
from traffic_opt.tms import TMS, Itinerary


def test_default_tms_drives_through_the_kinks_and_stops_at_them():
    rm = Roadmap.from_json(_doc())
    it = Itinerary((segment_route(rm, shortest_route(rm, "a", "c")),))
    config = SimConfig(t_max_s=120.0, trace=True)
    sim = Simulation.from_itineraries(rm, {"v1": it}, tms=TMS(rm), config=config)
    result = sim.run()
    summary = result.summary()
    assert summary["deadlocks"] == 0 and summary["failed_ticks"] == 0
    assert math.isfinite(result.mission_time_s)
    # the driven speed comes down to (almost) rest at each kink, rather than a crawl through
    t, s = np.array([(t, s) for t, _, s in result.trace]).T
    v = np.diff(s) / np.diff(t)
    mid = (s[1:] + s[:-1]) / 2
    for kink in it.bounds_m[it.stop_boundaries]:
        near = np.abs(mid - kink) < 0.02
        assert near.any() and v[near].min() < 0.02, (kink, v[near].min())


@pytest.mark.slow
def test_default_tms_completes_demo01():
    """Notebook 06's closed loop with ``TMS(demo)``: four random tasks (seed 1) on the
    shipped Demo-01, which deadlocked at 64 s while kinks were crawls (15 s of wall time)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LayoutWarning)
        demo = Roadmap.from_opentcs(shipped_layout("Demo-01.xml"))
    sc = make_scenario("random", 4, seed=1, roadmap=demo)
    its = {vid: Itinerary((p,)) for vid, p in zip(sc.ids, sc.paths)}
    result = Simulation.from_itineraries(
        demo, its, tms=TMS(demo), config=SimConfig(t_max_s=400.0)
    ).run()
    summary = result.summary()
    assert summary["deadlocks"] == 0 and summary["collisions"] == 0
    assert math.isfinite(result.mission_time_s)
