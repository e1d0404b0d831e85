"""The TMS carries a route's rest nodes (its kinks) into every tick's problem, and plans
that stop there: the layout of ``tests/geometry/test_curves.py`` (a polyline a → b with a
vertex kink at √5 m, a joint kink at b, 2√5 m, then a NURBS quarter circle to c)."""

import math

import numpy as np

from tests.geometry.test_curves import _doc
from traffic_opt import verify
from traffic_opt.geometry import Roadmap, segment_route, shortest_route
from traffic_opt.tms import TMS, Itinerary, VehicleState, zone_table
from traffic_opt.tms.horizon import HorizonBuilder, carried_stops

KINKS_M = (math.sqrt(5), 2 * math.sqrt(5))


def _itinerary():
    rm = Roadmap.from_json(_doc())
    return rm, Itinerary((segment_route(rm, shortest_route(rm, "a", "c")),))


def test_rest_nodes_shift_with_the_partial_first_segment_and_passed_ones_drop():
    """At s = 1 m the vehicle is in the first segment: both kinks lie ahead, at 1 m less
    than their global arc lengths. At s = 3 m (past √5 ≈ 2.24 m) only the second one is
    left, at 2√5 − 3 m from the vehicle."""
    rm, it = _itinerary()
    np.testing.assert_allclose(it.bounds_m[it.stop_boundaries], KINKS_M, atol=1e-9)
    builder = HorizonBuilder()
    for s, ahead in ((1.0, KINKS_M), (3.0, KINKS_M[1:])):
        st = VehicleState("v1", it, s, 0.4)
        hz = builder.build(0.0, [st], zone_table([it], rm, TMS(rm).proximity))
        v = hz.problem.vehicles[0]
        np.testing.assert_allclose(
            v.segment_start_m[v.stop_boundaries], np.array(ahead) - s, atol=1e-9
        )
    # standing on a rest node: it is passed (the vehicle starts from its measured state)
    k = int(it.stop_boundaries[0])
    assert carried_stops(it, k, it.n_segments - k).tolist() == [int(it.stop_boundaries[1]) - k]


def test_a_tms_tick_plans_a_stop_at_every_kink_ahead():
    rm, it = _itinerary()
    tms = TMS(rm)
    rec = tms.tick(0.0, [VehicleState("v1", it, 0.5, 0.3)])
    assert rec.ok, rec
    plan = tms.active.plan
    problem = plan.schedule.problem
    v = problem.vehicles[0]
    assert v.stop_boundaries.size == 2
    assert verify(problem, plan).ok
    tr = plan.trajectories[0]
    for t in plan.schedule.vehicle_times(0)[v.stop_boundaries]:
        assert abs(float(tr(t, 1))) < 1e-7
