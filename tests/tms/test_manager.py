"""The receding-horizon TMS: rebuilding the problem from mid-path states, continuity, failures."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from traffic_opt.errors import InfeasibleError, ProblemError
from traffic_opt.tms import TMS, Itinerary, VehicleState, fcfs_order, zone_table


def _state(tms, vid, it, t):
    ap = tms.active
    i = ap.index(vid)
    tr = ap.plan.trajectories[i]
    return VehicleState(vid, it, float(ap.position_m(i, t)), float(tr(t, 1)), float(tr(t, 2)))


def test_replanning_mid_segment_keeps_s_v_a_continuous(wh):
    rm, seg = wh
    its = {"A": Itinerary((seg("g0", "a4.2"),)), "B": Itinerary((seg("g1", "a1.3"),))}
    tms = TMS(rm)
    assert tms.tick(0.0, [VehicleState(v, it, 0.0) for v, it in its.items()]).ok
    for t in (1.37, 2.81, 4.05):  # mid-segment states, re-planned from
        old = tms.active
        states = [_state(tms, v, it, t) for v, it in its.items()]
        k = its["A"].segment_at(states[0].s_m)
        assert its["A"].bounds_m[k] < states[0].s_m < its["A"].bounds_m[k + 1]
        rec = tms.tick(t, states)
        assert rec.ok and tms.active is not old and tms.active.plan.ok
        new = tms.active
        for st in states:
            i = new.index(st.id)
            tr = new.plan.trajectories[i]
            assert new.position_m(i, t) == pytest.approx(st.s_m, abs=1e-9)
            assert float(tr(t, 1)) == pytest.approx(st.v_mps, abs=1e-7)
            assert float(tr(t, 2)) == pytest.approx(st.a_mps2, abs=1e-6)
            # The partial first segment ends where the itinerary's segment ends.
            v = new.plan.problem.vehicles[i]
            it = its[st.id]
            k = it.segment_at(st.s_m)
            assert v.length_m[0] == pytest.approx(it.bounds_m[k + 1] - st.s_m)
            assert v.path_length_m == pytest.approx(it.length_m - st.s_m)
    assert len(tms.records) == 4 and all(r.total_s > 0 for r in tms.records)


def test_zone_ranges_follow_the_vehicle(wh):
    rm, seg = wh
    a, b = Itinerary((seg("g0", "a4.2"),)), Itinerary((seg("g1", "a1.3"),))
    tms = TMS(rm)
    (z,) = zone_table([a, b], rm, tms.proximity)
    _, _, fa, la, fb, lb = z.tolist()
    # A inside the zone (mid-way), B before it: A keeps precedence with range [0, ...].
    s_a = 0.5 * (a.bounds_m[fa] + a.bounds_m[fa + 1])
    tms.tick(0.0, [VehicleState("A", a, s_a), VehicleState("B", b, 0.0)])
    p = tms.active.plan.problem
    (c,) = p.conflicts
    assert c.vehicles == ("A", "B") and c.segments == ((0, la - fa), (fb, lb))
    # the order is the zone's sequence of occupancies (vehicle, global first segment)
    assert list(tms.active.order.values()) == [(("A", fa), ("B", fb))]
    times = tms.active.plan.schedule.vehicle_times(0)
    assert times[la - fa + 1] <= tms.active.plan.schedule.vehicle_times(1)[fb] + 1e-9
    # A past the zone: the zone is dropped.
    tms.tick(1.0, [VehicleState("A", a, a.bounds_m[la + 1] + 0.3), VehicleState("B", b, 0.0)])
    assert tms.active.plan.problem.n_conflicts == 0


def test_dwells_are_kept(wh):
    rm, seg = wh
    it = Itinerary((seg("g0", "a2.1"), seg("a2.1", "g3")), (7.0,))
    assert it.n_segments == it.legs[0].n_segments + 1 + it.legs[1].n_segments
    k = int(np.flatnonzero(it.segment_dwell >= 0)[0])
    assert it.bounds_m[k] == pytest.approx(it.legs[0].path_length_m)
    tms = TMS(rm)
    assert tms.tick(0.0, [VehicleState("A", it, 0.0)]).ok
    times = tms.active.plan.schedule.vehicle_times(0)
    assert times[k + 1] - times[k] >= 7.0 - 1e-9
    # Inside the dwell, 3 s left: the remaining creep takes at least 3 s.
    s = it.bounds_m[k] + 0.4 * it.dwell_length_m
    tms.tick(20.0, [VehicleState("A", it, s, dwell_left_s=3.0)])
    times = tms.active.plan.schedule.vehicle_times(0)
    assert times[1] - times[0] >= 3.0 - 1e-9
    # The polyline stands still over the creep.
    assert np.allclose(it.point(it.bounds_m[k]), it.point(it.bounds_m[k + 1]))
    with pytest.raises(ProblemError):
        Itinerary((seg("g0", "a2.1"), seg("a2.1", "g3")), ())


def test_a_failed_tick_keeps_the_previous_plan(wh, monkeypatch):
    rm, seg = wh
    its = {"A": Itinerary((seg("g0", "a4.2"),)), "B": Itinerary((seg("g1", "a1.3"),))}
    tms = TMS(rm, period_s=0.5)
    tms.tick(0.0, [VehicleState(v, it, 0.0) for v, it in its.items()])
    good = tms.active

    def boom(horizon, **_):
        raise InfeasibleError("planted")

    monkeypatch.setattr(tms, "plan", boom)
    assert tms.due(0.5) and not tms.due(0.4)
    rec = tms.tick(0.5, [_state(tms, v, it, 0.5) for v, it in its.items()])
    assert not rec.ok and "planted" in rec.message and tms.active is good
    assert [r.ok for r in tms.records] == [True, False]


@pytest.mark.parametrize("formulation", ["lp", "milp"])
def test_formulations_and_orders(wh, formulation):
    rm, seg = wh
    its = {"A": Itinerary((seg("g0", "a4.2"),)), "B": Itinerary((seg("g1", "a1.3"),)),
           "C": Itinerary((seg("a3.3", "g0"),))}
    tms = TMS(rm, formulation=formulation)
    assert tms.tick(0.0, [VehicleState(v, it, 0.0) for v, it in its.items()]).ok
    p = tms.active.plan.problem
    first = fcfs_order(p)
    assert first.shape == (p.n_conflicts,)
    assert tms.active.plan.report.ok


def test_held_order_restores_the_previous_plans_order(wh):
    """When FCFS fails, the TMS tries the previous plan's order on the zones it knew: from a
    deliberately flipped base order, every unforced zone must get its old first vehicle."""
    rm, seg = wh
    its = {"A": Itinerary((seg("g0", "a4.2"),)), "B": Itinerary((seg("g1", "a1.3"),)),
           "C": Itinerary((seg("a3.3", "g0"),))}
    tms = TMS(rm)
    assert tms.tick(0.0, [VehicleState(v, it, 0.0) for v, it in its.items()]).ok
    states = [_state(tms, v, it, 1.0) for v, it in its.items()]
    horizon = tms.horizon(1.0, states)
    problem, keys = horizon.problem, horizon.keys
    assert problem.n_conflicts > 0 and len(keys) == problem.n_zones
    veh = problem.conflict_vehicles
    base = fcfs_order(problem)
    forced = (problem.conflict_segments[:, :, 0] == 0).sum(axis=1) == 1
    flipped = np.where(forced, base, np.where(base == veh[:, 0], veh[:, 1], veh[:, 0]))
    held = tms.ordering.held_order(problem, keys, flipped, tms.active.order)
    assert held is not None
    ids = problem.vehicle_ids
    # two-vehicle zones here: pairwise conflict c is zone c, its sequence's head goes first
    assert problem.n_zones == problem.n_conflicts
    for c, key in enumerate(keys):
        expect = ids.index(tms.active.order[key][0][0]) if not forced[c] else flipped[c]
        assert held[c] == expect
    # and that order is the one the previous plan kept: the LP accepts it
    assert tms.ordering.feasible(problem, held)
    # the cascade offers it right after FCFS (when FCFS differs from it)
    cands = tms.ordering.candidates(problem, keys, tms.active.order)
    assert np.array_equal(next(cands), base)
    again = tms.ordering.held_order(problem, keys, base, tms.active.order)
    if again is not None:
        assert np.array_equal(next(cands), again)


def _fcfs_reference(problem):
    """FCFS per encounter written out zone pair by zone pair (independent of fcfs_order)."""
    C = problem.n_conflicts
    veh, seg = problem.conflict_vehicles, problem.conflict_segments
    entry = problem.free_flow_times()[problem.conflict_time_indices()[:, :, 0]]
    group = list(range(C))

    def root(c):
        while group[c] != c:
            c = group[c]
        return c

    def touch(r, s):
        return r[0] <= s[1] + 1 and s[0] <= r[1] + 1

    for i in range(C):
        for j in range(i + 1, C):
            if tuple(veh[i]) == tuple(veh[j]) and touch(seg[i, 0], seg[j, 0]) \
                    and touch(seg[i, 1], seg[j, 1]):
                group[root(j)] = root(i)
    out = []
    for c in range(C):
        inside = seg[c, :, 0] == 0
        if inside.sum() == 1:
            out.append(veh[c, int(np.argmax(inside))])
            continue
        members = [k for k in range(C) if root(k) == root(c)]
        key = [min(-np.inf if seg[k, j, 0] == 0 else entry[k, j] for k in members)
               for j in (0, 1)]
        out.append(veh[c, 0] if key[0] <= key[1] else veh[c, 1])
    return np.array(out)


@pytest.mark.parametrize("kind, n_agvs, seed", [("jam", 8, 0), ("random", 20, 1)])
def test_fcfs_order_matches_a_zone_by_zone_reference(kind, n_agvs, seed):
    """On the random fleet 23 of 334 zones get a different first vehicle when encounters are
    not merged, so the union of touching zones is exercised."""
    from traffic_opt.geometry import make_scenario

    p = make_scenario(kind, n_agvs=n_agvs, seed=seed).to_problem()
    assert p.n_conflicts > 50  # follow tiles: many zones per encounter
    np.testing.assert_array_equal(fcfs_order(p), _fcfs_reference(p))


def test_lp_runs_without_its_kinematic_rows_unless_asked(wh):
    """The TMS's default is the paper's pair: by name, ``lp`` gets ``kinematic=False`` (the
    rows need the continuation, see ``TMS.drivable``), and asking for them works."""
    rm, seg = wh
    its = {"A": Itinerary((seg("g0", "a4.2"),)), "B": Itinerary((seg("g1", "a1.3"),))}
    states = [VehicleState(v, it, 0.0) for v, it in its.items()]
    sizes = []
    for tms in (TMS(rm), TMS(rm, formulation_options={"kinematic": True}), TMS.drivable(rm)):
        assert tms.tick(0.0, states).ok
        s = tms.active.plan.schedule
        assert all(v.a_max_mps2 == 1.0 for v in s.problem.vehicles)
        sizes.append(s.n_constraints - s.problem.n_conflicts)
    assert sizes[0] == 0 and sizes[1] > 0 and sizes[2] > 0


def test_drivable_tms_gives_the_spline_a_work_limit_per_period(wh):
    """4e6 work units per second of the period (deterministic), no wall-clock budget; a
    budget the caller sets (either kind) replaces it."""
    rm, _ = wh
    assert TMS.drivable(rm).smoother_options == {"work_limit": 4e6}
    assert TMS.drivable(rm, period_s=2.0).smoother_options == {"work_limit": 8e6}
    own = TMS.drivable(rm, smoother_options={"time_limit_s": None, "limit_subdivisions": 16})
    assert own.smoother_options == {"time_limit_s": None, "limit_subdivisions": 16}
    own = TMS.drivable(rm, smoother_options={"work_limit": None})
    assert own.smoother_options == {"work_limit": None}


def test_an_lp_instance_takes_the_same_path_as_the_name(wh):
    """The TMS reaches the formulation through its interface (``chooses_order``,
    ``accepts_reference``, ``diagnose``): an ``LP()`` instance plans exactly as ``"lp"``,
    the continuation's reference included."""
    import formulations

    rm, seg = wh
    its = {"A": Itinerary((seg("g0", "a4.2"),)), "B": Itinerary((seg("g1", "a1.3"),)),
           "C": Itinerary((seg("a3.3", "g0"),))}
    lp = formulations.get("lp")
    # deterministic order searches (a wall-clock budget could cut one and not the other)
    det = {"budget_s": None}
    pairs = [(TMS(rm, formulation_options=det, order_budget_s=None),
              TMS(rm, formulation=lp(kinematic=False, **det), order_budget_s=None)),
             (TMS(rm, smoother="spline", formulation_options={"kinematic": True, **det},
                  continuation=True, order_budget_s=None),
              TMS(rm, formulation=lp(**det), smoother="spline", continuation=True,
                  order_budget_s=None))]
    for by_name, instance in pairs:
        for t in (0.0, 1.0, 2.0):
            plans = []
            for tms in (by_name, instance):
                states = [VehicleState(v, it, 0.0) for v, it in its.items()] if t == 0 else \
                    [_state(tms, v, it, t) for v, it in its.items()]
                assert tms.tick(t, states).ok
                plans.append(tms.active.plan)
            a, b = (p.schedule for p in plans)
            assert a.formulation == b.formulation == "lp" and a.backend == b.backend
            np.testing.assert_array_equal(a.speed_mps, b.speed_mps)
            assert a.objective == b.objective and a.n_variables == b.n_variables
        assert b.n_variables > b.problem.n_segments or not instance.continuation


def test_formulations_say_how_the_tms_may_use_them():
    import formulations

    lp, milp = formulations.get("lp"), formulations.get("milp")
    assert not lp.chooses_order and lp.accepts_reference and lp.requires == ()
    assert milp.chooses_order and not milp.accepts_reference
    assert "diagnose" in lp().get_params()
    assert lp().improves_order and not lp(ordering="heuristic").improves_order
    assert not lp(budget_s=0).improves_order and not milp().improves_order


def _four_missions(seg):
    """Four AGVs from the four gates to an aisle and back, a 3 s dwell there. The cascade
    (the heuristic's order: FCFS is infeasible) gives a mean travel time of 105.9 s; the
    order search, 64–65 s."""
    legs = [("g2", "a2.3", "g3"), ("g0", "a2.3", "g2"), ("g1", "a4.1", "g1"),
            ("g3", "a2.1", "g0")]
    return {f"V{k}": Itinerary((seg(a, b), seg(b, c)), (3.0,))
            for k, (a, b, c) in enumerate(legs)}


def test_order_budget_zero_keeps_the_cascade_and_the_search_beats_it(wh):
    rm, seg = wh
    states = [VehicleState(v, it, 0.0) for v, it in _four_missions(seg).items()]
    plain = TMS(rm, order_budget_s=0)
    assert plain.tick(0.0, states).ok
    p = plain.active.plan.problem
    cands = list(plain.ordering.candidates(p))  # (FCFS is infeasible here: the heuristic)
    assert any(np.array_equal(plain.active.plan.schedule.order_first, c) for c in cands)
    better = TMS(rm, order_budget_s=None, formulation_options={"budget_s": None})
    assert better.tick(0.0, states).ok
    s = better.active.plan.schedule
    assert s.objective < 0.7 * plain.active.plan.schedule.objective
    assert better.active.plan.report.ok
    with pytest.raises(ProblemError, match="order_budget_s"):
        TMS(rm, order_budget_s=-1.0)
    assert TMS(rm, period_s=2.0).order_budget_s == pytest.approx(0.3)


def test_the_improvement_carries_over_from_tick_to_tick(wh):
    """Every tick's search starts from the previous tick's order: the TMS tries the held
    order first and hands the schedule of the first feasible candidate to the formulation
    as its warm start (recorded here by a subclass of ``lp``)."""
    import formulations

    class Recording(formulations.get("lp")):
        def improve(self, problem, warm_start=None, reference=None):
            self.starts.append(None if warm_start is None else
                               (problem, np.array(warm_start.order_first)))
            return super().improve(problem, warm_start, reference)

    rm, seg = wh
    its = _four_missions(seg)
    lp = Recording(kinematic=False, budget_s=None)
    lp.starts = []
    tms = TMS(rm, formulation=lp, order_budget_s=None)
    assert tms.tick(0.0, [VehicleState(v, it, 0.0) for v, it in its.items()]).ok
    for t in (1.0, 2.0):
        before = tms.active
        states = [_state(tms, v, it, t) for v, it in its.items()]
        assert tms.tick(t, states).ok
        problem, start = lp.starts[-1]
        assert problem is tms.active.plan.problem
        # the warm start is the previous plan's order on every (unforced) zone it knew
        ids = problem.vehicle_ids
        assert problem.n_zones == problem.n_conflicts  # two-vehicle zones: zone c is pair c
        held = [before.order.get(k, ((None,),))[0][0] for k in tms.horizon(t, states).keys]
        for c, first in enumerate(held):
            if first is not None and (problem.conflict_segments[c, :, 0] > 0).all():
                assert ids[start[c]] == first
    # and the held order is the first candidate of the cascade when improving
    hz = tms.horizon(2.0, states)
    first = next(tms.ordering.candidates(hz.problem, hz.keys, tms.active.order,
                                         held_first=True))
    held = tms.ordering.held_order(hz.problem, hz.keys, None, tms.active.order)
    np.testing.assert_array_equal(first, held if held is not None else fcfs_order(hz.problem))


def test_warm_starts_accumulate_the_improvement_under_a_small_budget():
    """The mechanism the TMS relies on, at the LP: with 8 relaxation evaluations per solve
    (three of them the starts), a chain of solves, each warm-started from the previous one,
    improves further than one solve: 34.59, 34.44, 34.32 s on this grid (the heuristic:
    35.17 s); a fresh solve restarts and gets the first result again. (On an unchanging
    problem the deterministic scan then stalls; in the TMS the problem moves on.)"""
    import traffic_opt as to
    from formulations.lp import LP
    from traffic_opt.synthetic import crossing_lanes

    p = crossing_lanes(30, n_segments=49, release_spread_s=5.0, seed=1)
    lp = LP(budget_s=None, max_evaluations=8)
    chain = [lp.solve(p)]
    for _ in range(3):
        chain.append(lp.solve(p, warm_start=chain[-1]))
    objs = [s.objective for s in chain]
    assert all(b <= a * (1 + 1e-9) for a, b in itertools.pairwise(objs))
    assert objs[2] < objs[1] < objs[0]
    assert lp.solve(p).objective == pytest.approx(objs[0], rel=1e-12)
    assert all(to.verify(p, s).ok for s in chain)
