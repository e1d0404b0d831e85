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
from traffic_opt.tms.ordering import BackgroundSearch, OrderCascade, executed_order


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
    # (a sequence per zone, read back as the first vehicle of every pairwise conflict)
    first = executed_order(h.problem, h.keys, order)
    assert np.all(first >= 0)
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


class _Stop(Exception):
    pass


@pytest.fixture(scope="module")
def start_states():
    """The states of the first tick of ten AGVs leaving the gates of a mission layout
    (seed 2): neither FCFS nor the precedence heuristic gives a feasible crossing order."""
    layout = mission_layout(10, n_aisles=10, n_loading_gates=4)
    tms = TMS(layout.roadmap, order_budget_s=0)
    seen = []

    def tick(t_s, states):
        seen.append(list(states))
        raise _Stop

    tms.tick = tick
    with pytest.raises(_Stop):
        Simulation(layout, make_tasks(layout, 10, seed=2), 10, tms=tms,
                   config=SimConfig(t_max_s=5.0, record_every_s=None)).run()
    return layout, seen[0]


def test_a_tick_without_a_feasible_candidate_fails_and_a_later_one_takes_the_milps_order(
        start_states):
    layout, states = start_states
    # A period so short that the tick cannot wait for the MILP: it must fail, whatever the
    # machine's speed, and leave the search running.
    tms = TMS(layout.roadmap, order_budget_s=0, period_s=0.01)
    p0 = tms.horizon(0.0, states).problem
    lp = formulations.create("lp", {"kinematic": False, "diagnose": False})
    assert lp.solve(p0, order=fcfs_order(p0)).status == Status.INFEASIBLE
    assert lp.solve(p0, order=heuristic_order(p0)).status == Status.INFEASIBLE
    first = tms.tick(0.0, states)
    assert not first.ok and "in the background" in first.message
    assert tms.active is None  # nothing planned: the vehicles stay at rest
    # With a normal period the next ticks wait for it; one of them takes its order. Neither
    # FCFS nor the heuristic is feasible, so a plan can only come from the MILP's order.
    tms.period_s = 1.0
    for k in range(1, 60):
        rec = tms.tick(0.01 * k, states)
        if rec.ok:
            break
        assert "background" in rec.message or "has just finished" in rec.message
    assert rec.ok, "no tick found a plan"
    assert tms.active.plan.ok and tms.active.plan.problem.n_conflicts == p0.n_conflicts
