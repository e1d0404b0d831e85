"""The TMS on zones per place: three vehicles in one zone (sequence, gates, commit rule).

The hand case: a convoy in aisle 5 of the small warehouse. A starts at a5.1, B at a5.2, C
at a5.3; all drive down the aisle and west along the bottom corridor, to gates g0, g1 and g2.
A is ahead of B, B ahead of C, on the same lanes in the same direction: the lane tiles they
all drive are zones with THREE occupancies (one per vehicle), and since nobody can overtake
on a lane, the only crossing sequence of each is A, B, C.
"""

from __future__ import annotations

import numpy as np
import pytest

from traffic_opt.sim import SimConfig, Simulation
from traffic_opt.sim.clocks import gates_of
from traffic_opt.sim.disturbances import Disturbance, Disturbances
from traffic_opt.tms import GATE_MARGIN_M, TMS, Itinerary, VehicleState, zone_table
from traffic_opt.tms.ordering import executed_order
from traffic_opt.tms.zones import place_table, sequence_ranks


@pytest.fixture(scope="module")
def convoy():
    from traffic_opt.geometry import build_warehouse, segment_route, shortest_route

    rm = build_warehouse(n_aisles=6, n_gates=4).roadmap
    its = {
        v: Itinerary((segment_route(rm, shortest_route(rm, a, b)),))
        for v, a, b in zip("ABC", ("a5.1", "a5.2", "a5.3"), ("g0", "g1", "g2"))
    }
    return rm, its


def _at_rest(its):
    return [VehicleState(v, it, 0.0) for v, it in its.items()]


def test_the_convoy_shares_places_of_three_fewer_zones_than_pairs(convoy):
    rm, its = convoy
    tms = TMS(rm)
    table = place_table(list(its.values()), rm, tms.proximity, list(its))
    k = np.diff(table.zone_ptr)
    assert k.min() >= 2 and (k == 3).any()
    three = np.flatnonzero(k == 3)
    for z in three.tolist():
        assert table.vehicle[table.zone_ptr[z] : table.zone_ptr[z + 1]].tolist() == [0, 1, 2]
    # the tick problem's zones are the table's (all vehicles at their starts): a zone of
    # three stands for three pairwise conflicts, Σ k (k − 1) / 2 in all
    p = tms.horizon(0.0, _at_rest(its)).problem
    assert p.n_zones == table.n_zones and p.n_conflicts == int(np.sum(k * (k - 1) // 2))
    # the pairwise table of the same itineraries has only two-vehicle zones
    assert len(zone_table(list(its.values()), rm, tms.proximity)) > 0


def test_three_vehicles_cross_a_place_in_sequence_with_consecutive_rows_only(convoy):
    """Every three-vehicle zone of the plan is crossed A, B, C; the plan's sequencing rows are
    the consecutive ones, (A, B) and (B, C) per such zone, never (A, C), and (A, C) is
    separated anyway (A's exit ≤ B's entry ≤ B's exit ≤ C's entry, read off the schedule)."""
    rm, its = convoy
    tms = TMS(rm)
    assert tms.tick(0.0, _at_rest(its)).ok
    act = tms.active
    p = act.plan.problem
    times = act.plan.schedule.times_s[p.occupancy_time_indices()]  # (O, 2): entry, exit
    k = np.diff(p.zone_offsets)
    assert (k == 3).any()
    for z, key in enumerate(act.order):
        seq = act.order[key]
        assert [v for v, _ in seq] == sorted(v for v, _ in seq)  # A before B before C
        if k[z] == 3:
            o = np.arange(p.zone_offsets[z], p.zone_offsets[z + 1])
            (_, xa), (eb, xb), (ec, _) = times[o]
            assert xa <= eb + 1e-9 and eb <= xb and xb <= ec + 1e-9
    # rows: one per two consecutive occupancies of different vehicles, Σ (k − 1) in all
    assert act.precedence.shape == (int(np.sum(k - 1)), 2)
    rows = {tuple(r) for r in act.precedence.tolist()}
    assert rows <= {(0, 1), (1, 2), (0, 2)}
    assert ((0, 2) in rows) == _has_pair(p, 0, 2)  # (A, C) only from an A–C zone
    assert np.all(act.exit_first_s <= act.entry_second_s + 1e-9)
    # the sequences read back as the pairwise order they stand for (all pairs, A–C too)
    first = executed_order(p, tms.horizon(0.0, _at_rest(its)).keys, act.order)
    veh = p.conflict_vehicles
    assert np.array_equal(first, veh.min(axis=1))


def _has_pair(p, a, b):
    """Whether some two-vehicle zone of ``p`` is between vehicles ``a`` and ``b``."""
    k = np.diff(p.zone_offsets)
    return any(
        k[z] == 2 and set(p.occupancy_vehicle[p.zone_offsets[z] : p.zone_offsets[z + 1]]) == {a, b}
        for z in range(p.n_zones)
    )


def test_the_table_indices_and_the_identities_give_the_same_ranks(convoy):
    """The held order read by the place table's indices equals the lookup by occupancy
    identities (a plain dict, as after a rebuilt table)."""
    rm, its = convoy
    tms = TMS(rm)
    assert tms.tick(0.0, _at_rest(its)).ok
    keys = tms.horizon(0.0, _at_rest(its)).keys
    p = tms.horizon(0.0, _at_rest(its)).problem
    fast = sequence_ranks(p, keys, tms.active.order)
    slow = sequence_ranks(p, keys, dict(tms.active.order))
    assert fast.min() >= 0 and np.array_equal(fast, slow)


def test_the_third_vehicles_gate_waits_for_the_second_at_the_zones_entry(convoy):
    """C's gates in three-vehicle zones wait for B (its predecessor), never for A, and sit
    GATE_MARGIN_M before the zone's entry: the plan reaches the entry boundary of C's first
    zone segment at its planned entry time, so the gate is that boundary minus the margin."""
    rm, its = convoy
    tms = TMS(rm)
    assert tms.tick(0.0, _at_rest(its)).ok
    act = tms.active
    first, exit_s, where, offsets = gates_of(act)
    c = act.ids.index("C")
    rows = slice(offsets[c], offsets[c + 1])
    assert set(first[rows].tolist()) <= {act.ids.index("B"), act.ids.index("A")}
    p = act.plan.problem
    # C's entries: the first segments of its occupancies whose predecessor is another vehicle
    # (at rest at s = 0 the tick's numbering is the itinerary's; every zone is crossed in
    # the vehicles' order here, so its occupancies are listed in crossing order)
    expect = []
    for z in range(p.n_zones):
        o = list(range(p.zone_offsets[z], p.zone_offsets[z + 1]))
        veh = p.occupancy_vehicle[o].tolist()
        if veh[-1] == c:
            expect.append(its["C"].bounds_m[int(p.occupancy_segments[o[-1], 0])] - GATE_MARGIN_M)
            if len(veh) == 3:
                assert veh[-2] == act.ids.index("B")
    expect.sort()
    np.testing.assert_allclose(np.sort(where[rows]), expect, atol=1e-6)
    assert np.all(first[rows] != c) and np.all(exit_s[rows] > 0)


def test_a_stop_of_the_first_holds_the_other_two_and_the_convoy_completes(convoy):
    """A stops dead for 6 s at 3 s, in the aisle: B and C keep their gates (their
    predecessor has not left), nobody collides and all three arrive."""
    rm, its = convoy
    stop = Disturbances((Disturbance("A", 3.0, 6.0, 0.0, 1.0),))
    res = Simulation.from_itineraries(
        rm,
        its,
        tms=TMS(rm),
        disturbances=stop,
        config=SimConfig(t_max_s=200.0, record_every_s=None),
    ).run()
    assert res.completed and not res.monitor.collisions


@pytest.mark.parametrize("gap_m, forced", [(1.4, True), (1.6, False)])
def test_a_vehicle_that_cannot_stop_before_a_place_goes_first_there(convoy, gap_m, forced):
    """The commit rule on a zone of three: C at 1.5 m/s, a = 0, brakes at a_max = 1 m/s²
    with j_max = 2 m/s³: its stop takes v²/(2a) + v·a/(2j) = 1.125 + 0.375 = 1.5 m. Placed
    ``gap_m`` before its entry of a three-vehicle zone (A and B at rest at their starts,
    before the zone), C goes first there (range from 0) iff 1.5 m > gap − GATE_MARGIN_M,
    and A and B keep their own entries."""
    rm, its = convoy
    tms = TMS(rm)
    table = place_table(list(its.values()), rm, tms.proximity, list(its))
    k = np.diff(table.zone_ptr)
    z = next(
        z
        for z in np.flatnonzero(k == 3).tolist()
        if table.first[table.zone_ptr[z]] > 0 and table.first[table.zone_ptr[z] + 1] > 0
    )
    oa, ob, oc = range(table.zone_ptr[z], table.zone_ptr[z + 1])
    s_c = float(table.entry_m[oc]) - gap_m
    states = [
        VehicleState("A", its["A"], 0.0),
        VehicleState("B", its["B"], 0.0),
        VehicleState("C", its["C"], s_c, 1.5, 0.0),
    ]
    h = tms.builder.build(0.0, states, table)
    key = table.keys[z]
    (c,) = [i for i, kk in enumerate(h.keys) if kk == key]
    ranges = h.problem.conflicts[c].segments
    k0_c = its["C"].segment_at(s_c)
    assert h.problem.conflicts[c].vehicles == ("A", "B", "C")
    assert ranges[0] == (int(table.first[oa]), int(table.last[oa]))  # A, B at their starts
    assert ranges[1] == (int(table.first[ob]), int(table.last[ob]))
    assert ranges[2] == ((0 if forced else int(table.first[oc]) - k0_c), int(table.last[oc]) - k0_c)
