"""A tick within its period: the order improvement and the MILP of last resort get what is left
of it, the MILP goes on in the background, and orders carry over rebuilt itineraries."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import formulations
from traffic_opt.precedence import fcfs_order, heuristic_order
from traffic_opt.schedule import Status
from traffic_opt.sim import SimConfig, Simulation, make_tasks, mission_layout
from traffic_opt.tms import TMS, Itinerary, VehicleState
from traffic_opt.tms.ordering import BackgroundSearch, OrderCascade


def test_itineraries_built_alike_share_their_key_and_their_zone_keys(wh):
    rm, seg = wh
    a1, a2 = Itinerary((seg("g0", "a4.2"),)), Itinerary((seg("g0", "a4.2"),))
    b1, b2 = Itinerary((seg("g1", "a1.3"),)), Itinerary((seg("g1", "a1.3"),))
    assert a1 is not a2 and a1.key == a2.key and hash(a1.key) == hash(a2.key)
    assert a1.key != b1.key
    assert Itinerary((seg("g0", "a4.2"),), start_m=1.0).key != a1.key
    tms = TMS(rm)
    k1 = tms.horizon(0.0, [VehicleState("A", a1, 0.0), VehicleState("B", b1, 0.0)]).keys
    k2 = tms.horizon(0.0, [VehicleState("A", a2, 0.0), VehicleState("B", b2, 0.0)]).keys
    assert k1 and k1 == k2
    # so the previous plan's order is found again for a rebuilt (equal) itinerary
    assert tms.tick(0.0, [VehicleState("A", a1, 0.0), VehicleState("B", b1, 0.0)]).ok
    assert set(tms.active.order) == set(k2)


def test_the_background_search_hands_over_the_milps_order_once(wh):
    rm, seg = wh
    its = [Itinerary((seg("g0", "a4.2"),)), Itinerary((seg("g1", "a1.3"),)),
           Itinerary((seg("g2", "a4.1"),))]
    tms = TMS(rm)
    h = tms.horizon(0.0, [VehicleState(v, it, 0.0) for v, it in zip("ABC", its)])
    search = BackgroundSearch()
    assert not search.pending and search.take_order() is None
    search.start(OrderCascade(milp_time_limit_s=30.0), h.problem, h.keys, kinematic=False)
    assert search.pending and search.wait(60.0)
    # its schedule is only for the problem it was started on (the same object)
    other = tms.horizon(0.0, [VehicleState(v, it, 0.0) for v, it in zip("ABC", its)]).problem
    assert search.take_result(other) is None
    order = search.take_order()
    assert not search.pending and search.take_order() is None
    # The order it hands over is the MILP's optimum: its LP reaches the MILP's objective,
    # which no other order beats (all orders enumerated).
    ids = h.problem.vehicle_ids
    first = np.array([ids.index(order[k]) for k in h.keys])
    lp = formulations.create("lp", {"kinematic": False, "ordering": "heuristic"})
    best = lp.solve(h.problem, order=first)
    assert best.status == Status.OPTIMAL
    veh = h.problem.conflict_vehicles
    for bits in np.ndindex(*(2,) * veh.shape[0]):
        s = lp.solve(h.problem, order=veh[np.arange(veh.shape[0]), list(bits)])
        if s.status == Status.OPTIMAL:
            assert s.objective >= best.objective - 1e-6
    # a TMS with a search in its state still pickles (e.g. to a Dask worker)
    assert not pickle.loads(pickle.dumps(search)).pending


@pytest.fixture(scope="module")
def first_ticks():
    """Ten AGVs leaving the gates of a mission layout (seed 2): neither FCFS nor the
    precedence heuristic gives a feasible crossing order at the start."""
    layout = mission_layout(10, n_aisles=10, n_loading_gates=4)
    tms = TMS(layout.roadmap, order_budget_s=0)
    problems = []
    plan = tms.plan

    def keep(horizon, **kw):
        problems.append(horizon.problem)
        return plan(horizon, **kw)

    tms.plan = keep
    res = Simulation(layout, make_tasks(layout, 10, seed=2), 10, tms=tms,
                     config=SimConfig(t_max_s=30.0, record_every_s=None)).run()
    return res, problems


def test_a_tick_without_a_feasible_candidate_fails_and_a_later_one_takes_the_milps_order(
        first_ticks):
    res, problems = first_ticks
    lp = formulations.create("lp", {"kinematic": False, "diagnose": False})
    p0 = problems[0]
    assert lp.solve(p0, order=fcfs_order(p0)).status == Status.INFEASIBLE
    assert lp.solve(p0, order=heuristic_order(p0)).status == Status.INFEASIBLE
    ticks = res.ticks
    assert not ticks[0].ok and "in the background" in ticks[0].message
    ok = [k for k, r in enumerate(ticks) if r.ok]
    assert ok, "no tick found a plan within 30 s"
    assert all(not r.ok for r in ticks[:ok[0]])
    # the failed ticks kept the vehicles at rest, so the first plan starts from the gates
    # and every tick after it succeeds
    assert all(r.ok for r in ticks[ok[0]:])
    assert not res.monitor.collisions
