"""LP with the precedence heuristic on hand-solved cases, backends agreement, verifier.

The paper's LP is ``ordering="heuristic"``; the default improves the order (tested in
``test_order_search.py``), which changes the hand-solved optimum of ``chain`` only.
"""

import numpy as np
import pytest

import traffic_opt as to
from formulations.timing import SAFETY_MARGIN_S
from tests.formulations import LP_BACKENDS
from traffic_opt.precedence import constructive_speeds, heuristic_order
from traffic_opt.synthetic import crossing_lanes


def veh(vid, n=10, release=0.0, v_max=1.0, v_min=0.05):
    return to.Vehicle(vid, [1.0] * n, [v_min] * n, [v_max] * n, release_time_s=release)


def crossing():
    # a reaches its zone (segments 4-5) at 4 s, b reaches its zone (segments 5-6) at 5 s.
    # a goes first and leaves at 6 s; b must wait 1 s: travel times 10 and 11 s.
    return to.Problem((veh("a"), veh("b")), (to.Conflict(("a", "b"), ((4, 5), (5, 6))),))


def in_zone():
    # a stands inside the zone (its range starts at segment 0) until its release at 5 s,
    # b would reach the zone first (3 s) but a must go first: a leaves at 7 s, b enters
    # segment 3 at 7 s and arrives at 14 s. Travel times 10 and 14 s.
    return to.Problem(
        (veh("a", release=5.0), veh("b")), (to.Conflict(("a", "b"), ((0, 1), (3, 4))),)
    )


def chain():
    # a<b at zone 0 (a first come), b<c at zone 1, so a⇝c: zone 2 keeps a before c even
    # though c would come first there. c waits for a to leave segment 8 at 9 s instead of
    # entering segment 7 at 7 s: travel times 10, 10, 12 s.
    return to.Problem(
        (veh("a"), veh("b"), veh("c")),
        (
            to.Conflict(("a", "b"), ((1, 1), (2, 2))),
            to.Conflict(("b", "c"), ((4, 4), (5, 5))),
            to.Conflict(("a", "c"), ((8, 8), (7, 7))),
        ),
    )


def head_on():
    # A single-lane corridor: a's segments 3-6 are b's segments 3-6 driven the other way.
    # b is released 1 s before a, reaches the corridor first (3 s vs 4 s) and leaves at 7 s;
    # a enters at 7 s: travel times 13 s (a, released at 1 s) and 10 s (b).
    return to.Problem(
        (veh("a", release=1.0), veh("b")), (to.Conflict(("a", "b"), ((3, 6), (3, 6))),)
    )


CASES = [
    # (problem factory, heuristic order by vehicle id, mean travel time, waiting vehicles)
    (crossing, ["a"], (10 + 11) / 2, 1),
    (in_zone, ["a"], (10 + 14) / 2, 1),
    (chain, ["a", "b", "a"], (10 + 10 + 12) / 3, 1),
    (head_on, ["b"], (13 + 10) / 2, 1),
]


@pytest.mark.parametrize("make,order,optimum,n_wait", CASES)
@pytest.mark.parametrize("backend", LP_BACKENDS)
def test_hand_solved(make, order, optimum, n_wait, backend):
    p = make()
    s = to.solve(p, "lp", backend=backend, ordering="heuristic")  # the paper's LP
    assert s.status == to.Status.OPTIMAL
    assert [c["first"] for c in s.order()] == order
    # Each waiting vehicle waits SAFETY_MARGIN_S longer than the exact optimum.
    exact = optimum + n_wait * SAFETY_MARGIN_S / p.n_vehicles
    assert s.objective == pytest.approx(exact, rel=1e-7)
    assert s.mean_travel_time_s == pytest.approx(exact, rel=1e-7)
    assert to.verify(p, s).ok


def test_tie_is_broken_by_vehicle_order():
    # Identical arrivals: the first-listed vehicle goes first, deterministically.
    p = to.Problem((veh("a"), veh("b")), (to.Conflict(("a", "b"), ((4, 5), (4, 5))),))
    assert heuristic_order(p).tolist() == [0]
    q = to.Problem((veh("b"), veh("a")), (to.Conflict(("a", "b"), ((4, 5), (4, 5))),))
    assert [q.vehicle_ids[i] for i in heuristic_order(q)] == ["b"]


def test_both_inside_a_zone_is_infeasible():
    p = to.Problem((veh("a"), veh("b")), (to.Conflict(("a", "b"), ((0, 1), (0, 2))),))
    with pytest.raises(to.InfeasibleError, match="both start inside zone 0"):
        to.solve(p, "lp")


def test_forced_cycle_is_kept_per_zone_and_the_lp_decides():
    # a stands in zone 0 (before b), b in zone 1 (before c), c in zone 2 (before a): a cycle
    # between vehicles, yet each zone's order can be honoured (everyone leaves its start
    # zone before the others arrive). The heuristic keeps the forced orders, the LP solves
    # it, and only the vehicle-level constructive schedule reports the cycle.
    p = to.Problem(
        (veh("a"), veh("b"), veh("c")),
        (
            to.Conflict(("a", "b"), ((0, 1), (5, 6))),
            to.Conflict(("b", "c"), ((0, 1), (5, 6))),
            to.Conflict(("c", "a"), ((0, 1), (5, 6))),
        ),
    )
    order = heuristic_order(p)
    assert [p.vehicle_ids[i] for i in order] == ["a", "b", "c"]
    s = to.solve(p, "lp")
    assert to.verify(p, s).ok
    assert s.mean_travel_time_s == pytest.approx(10.0, rel=1e-9)  # nobody has to wait
    with pytest.raises(to.InfeasibleError, match="precedence cycle") as info:
        constructive_speeds(p, order)
    assert set(info.value.vehicles) == {"a", "b", "c"}


def test_cannot_slow_down_enough_names_vehicle_zone_and_waits():
    # b must wait 1 s before its zone at segment 5 but may not drive slower than 0.9 m/s:
    # five 1 m segments at 0.9 m/s give at most 5/0.9 - 5 = 0.556 s of waiting.
    b = to.Vehicle("b", [1.0] * 10, [0.9] * 10, [1.0] * 10)
    p = to.Problem((veh("a"), b), (to.Conflict(("a", "b"), ((4, 5), (5, 6))),))
    with pytest.raises(to.InfeasibleError) as info:
        to.solve(p, "lp")
    msg = str(info.value)
    assert "'b'" in msg and "zone 0" in msg and "1.000 s" in msg and "0.556 s" in msg


def test_constructive_schedule_is_feasible_and_optimal_for_the_order():
    p = crossing_lanes(12, n_segments=30, release_spread_s=6.0, seed=4)
    order = heuristic_order(p)
    s = to.Schedule(p, "fallback", speed_mps=constructive_speeds(p, order), order_first=order)
    assert to.verify(p, s).ok
    lp = to.solve(p, "lp", order=order)
    # The LP for the same order can only be better (it also sees the margin).
    assert lp.mean_travel_time_s <= s.mean_travel_time_s + 1e-5


@pytest.mark.parametrize("backend", LP_BACKENDS[1:])
def test_backends_agree_on_a_30_vehicle_problem(backend):
    p = crossing_lanes(30, n_segments=50, release_spread_s=5.0, seed=1)
    assert p.n_segments == 1500 and p.n_conflicts > 100
    ref = to.solve(p, "lp", backend="direct")
    # the same LP: the direct solve's order imposed (an order search may depend on the clock)
    other = to.solve(p, "lp", backend=backend, order=ref.order_first)
    assert other.status == to.Status.OPTIMAL, other.message  # not a fallback
    assert other.objective == pytest.approx(ref.objective, rel=1e-7)
    np.testing.assert_array_equal(other.order_first, ref.order_first)


def test_reference_lp_with_scipy_linprog():
    # Independent reference: scipy's HiGHS wrapper with constraint rows written here.
    from scipy.optimize import linprog

    p = crossing_lanes(6, n_segments=16, release_spread_s=4.0, seed=2)
    s = to.solve(p, "lp")
    L, off, rel = p.length_m, p.offsets, p.release_time_s
    rows, rhs = [], []
    for c, conf in enumerate(p.conflicts):
        i, j = (p.vehicle_index(v) for v in conf.vehicles)
        first = int(s.order_first[c])
        (fi, li), (fj, lj) = conf.segments
        if first == j:
            i, j, fi, li, fj, lj = j, i, fj, lj, fi, li
        row = np.zeros(p.n_segments)
        row[off[i] : off[i] + li + 1] += L[off[i] : off[i] + li + 1]
        row[off[j] : off[j] + fj] -= L[off[j] : off[j] + fj]
        rows.append(row)
        rhs.append(rel[j] - rel[i] - SAFETY_MARGIN_S)
    res = linprog(
        L / p.n_vehicles,
        A_ub=np.array(rows),
        b_ub=np.array(rhs),
        bounds=list(zip(1 / p.v_max_mps, 1 / p.v_min_mps)),
    )
    assert res.status == 0
    assert s.objective == pytest.approx(res.fun, rel=1e-7)


def test_verifier_catches_planted_overlap_and_bounds():
    p = crossing()
    bad = to.Schedule(p, "optimal", speed_mps=p.v_max_mps, order_first=[0])
    rep = to.verify(p, bad)
    assert not rep.ok
    assert [v.kind for v in rep.violations] == ["overlap"]
    assert "zone 0" in rep.violations[0].message
    too_fast = to.Schedule(p, "optimal", speed_mps=np.full(20, 1.2))
    kinds = {v.kind for v in to.verify(p, too_fast).violations}
    assert "speed_bound" in kinds


def test_verifier_catches_wrong_order_claim_and_in_zone_rule():
    p = crossing()
    s = to.solve(p, "lp")
    lie = s.with_(order_first=np.array([1]))
    assert [v.kind for v in to.verify(p, lie).violations] == ["order"]
    q = in_zone()
    # At full speed b crosses [3, 5] s and a, released at 5 s, [5, 7] s: separated, but a
    # stands inside the zone from the start, so b passing first is a violation.
    sched = to.Schedule(q, "optimal", speed_mps=q.v_max_mps)
    assert [x.kind for x in to.verify(q, sched).violations] == ["order"]


def test_failed_backend_falls_back_to_verified_schedule():
    from formulations import backends

    def broken(program, **kw):
        raise RuntimeError("segfault in a galaxy far away")

    p = crossing_lanes(6, n_segments=16, seed=0)
    with backends.registered("broken", broken):
        assert "broken" in backends.available()
        s = to.solve(p, "lp", backend="broken")
        assert s.status == to.Status.FALLBACK
        assert "failed" in s.message and "galaxy" in s.message
        assert to.verify(p, s).ok
        with pytest.raises(to.SolverError):
            to.solve(p, "lp", backend="broken", fallback=False)
        with pytest.raises(ValueError, match="already registered"):
            backends.register("broken", broken)
    assert "broken" not in backends.available()
    with pytest.raises(to.SolverError, match="unknown backend 'broken'"):
        backends.unregister("broken")


def test_to_frame_is_tidy():
    p = chain()
    df = to.solve(p, "lp", ordering="heuristic").to_frame()  # c waits 2 s (see chain)
    assert list(df.columns[:3]) == ["vehicle", "segment", "length_m"]
    assert len(df) == 30
    np.testing.assert_allclose(df.duration_s, df.length_m / df.speed_mps)
    assert df.groupby("vehicle").duration_s.sum()["c"] == pytest.approx(12, rel=1e-6)


def test_bad_formulation_name_and_option():
    p = crossing()
    with pytest.raises(to.ProblemError, match="unknown formulation 'simplex'"):
        to.solve(p, "simplex")
    with pytest.raises(to.ProblemError, match="bad option"):
        to.solve(p, "lp", bogus=1)
    with pytest.raises(to.ProblemError, match="order"):
        to.solve(p, "lp", order=[0, 1])


def test_registering_a_third_party_formulation():
    import formulations
    from formulations.base import Formulation
    from traffic_opt.testing import CATALOGUE, check_formulation

    class Constructive(Formulation):
        """Theorem 1's constructive schedule for the heuristic order, as a formulation."""

        name = "constructive"
        chooses_order = False  # it keeps the order it is given

        def _solve(self, problem, *, warm_start=None, order=None):
            order, t = self._timed_heuristic(problem, order)
            v = constructive_speeds(problem, order)
            s = to.Schedule(problem, to.Status.OPTIMAL, speed_mps=v, order_first=order,
                            formulation=self.name, heuristic_time_s=t)
            return s.with_(objective=s.mean_travel_time_s)

    with formulations.registered("constructive", Constructive):
        assert "constructive" in formulations.available()
        with pytest.raises(ValueError, match="already registered"):
            formulations.register("constructive", Constructive)
        with pytest.raises(TypeError):
            formulations.register("bogus", dict)
        p = chain()
        s = to.solve(p, "constructive")
        assert to.verify(p, s).ok
        assert s.mean_travel_time_s == pytest.approx(32 / 3)  # earliest times for this order
        # The conformance kit passes it as it passes lp, but for the chain: there the
        # optimal order is a cycle between vehicles, which Theorem 1's vehicle-by-vehicle
        # construction reports as infeasible; so is the order of a vehicle that passes a
        # place twice with another in between ("returning").
        cyclic = ("chain", "returning")
        check_formulation("constructive", cases=[c for c in CATALOGUE if c not in cyclic])
        for name in cyclic:
            with pytest.raises(AssertionError, match=rf"case '{name}'.*precedence cycle"):
                check_formulation("constructive", cases=[name])
    assert "constructive" not in formulations.available()
    formulations.register("constructive", Constructive)
    formulations.unregister("constructive")
    assert "constructive" not in formulations.available()
    with pytest.raises(KeyError, match="no formulation named 'constructive'"):
        formulations.unregister("constructive")


def test_unknown_smoother_is_a_problem_error():
    s = to.solve(crossing(), "lp")
    with pytest.raises(to.ProblemError, match="unknown smoother 'silk'"):
        to.smooth(s, "silk")


def test_plan_metrics_include_the_first_order_lag_comparison():
    # A lone vehicle released at rest into 1.5 m/s segments: a first-order speed loop with a
    # 0.2 s time constant starts with acceleration 1.5 / 0.2 = 7.5 m/s² (by hand). (The
    # paper smoother must reach 1.5 m/s *on average* over the first 1 m segment, so its own
    # peak is higher here: the start is where the kinematic LP rows of issue 6 matter.)
    p = to.Problem((veh("a", n=20, v_max=1.5),))
    m = to.plan(p, "lp", "paper").metrics()
    assert m.first_order_peak_a_mps2[0] == pytest.approx(7.5, rel=1e-9)
