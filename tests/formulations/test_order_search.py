"""The crossing-order improvement of ``lp`` (issue 22): hand cases, bounds, anytime.

Yardsticks independent of the search: hand-derived optima, the brute-force enumeration of
``test_milp`` (every order solved by ``scipy.optimize.linprog`` on rows written from the
problem definition), the enumeration of the kinematic LP over all orders, and the MILP.
Every budget here is deterministic (``budget_s=None`` with or without ``max_evaluations``):
nothing depends on the machine's speed.
"""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest

import formulations
import traffic_opt as to
from formulations.lp import LP
from formulations.order_search import Relaxation, order_graph_acyclic, search
from formulations.timing import SAFETY_MARGIN_S, first_side
from tests.enumeration import best_over_orders
from tests.formulations.test_milp import brute_force, small_problem
from traffic_opt.precedence import fcfs_order, heuristic_order, vehicle_order_graph
from traffic_opt.synthetic import crossing_lanes
from traffic_opt.testing.catalogue import chain, in_zone

EXACT = dict(budget_s=None)  # search to a local optimum, deterministically
TOL = 1e-5  # the LP's 1e-6 s margin, summed over a few waits


def unit(vid, n=10, release=0.0):
    return to.Vehicle(vid, [1.0] * n, [0.1] * n, [1.0] * n, release_time_s=release)


def platoon() -> to.Problem:
    """p crosses q1's lane at its segment 3 and q2's at its segment 4; q1 (released 0.1 s)
    and q2 (1.2 s) reach their zones (their segment 3) at 3.1 and 4.2 s. All segments
    1 m at most 1 m/s, 10 per path.

    * p first in both (the heuristic's and FCFS's order: p reaches zone 0 at 3 s, zone 1
      at 4 s): q1 waits until p leaves its segment 3 at 4 s (0.9 s), q2 until p leaves
      its segment 4 at 5 s (0.8 s): mean (10 + 10.9 + 10.8) / 3 = 31.7 / 3.
    * q1 and q2 first: p enters segment 3 when q1 leaves, at 4.1 s, and segment 4 when q2
      leaves, at 5.2 s: p waits 1.2 s, mean 31.2 / 3, the optimum.
    * q1 first, p first at zone 1: p leaves its segment 4 at 6.1 s at the earliest, q2
      waits 1.9 s and p 1.1 s: 3.0 s of waiting. p first at zone 0, q2 first: p may enter
      segment 4 only at 5.2 s, so it leaves segment 3 (zone 0) then, q1 waits 2.1 s and
      p 1.2 s: 3.3 s.

    So neither single flip from the heuristic's order helps (1.7 s of waiting against 3.0
    and 3.3); flipping both does (1.2 s).
    """
    return to.Problem(
        (unit("p"), unit("q1", release=0.1), unit("q2", release=1.2)),
        (to.Conflict(("p", "q1"), ((3, 3), (3, 3))), to.Conflict(("p", "q2"), ((4, 4), (3, 3)))),
    )


def ids(problem, order):
    return [problem.vehicle_ids[int(i)] for i in order]


# ---- hand cases --------------------------------------------------------------------------


def test_platoon_needs_the_window_move_and_it_finds_the_optimum():
    p = platoon()
    heur = to.solve(p, "lp", ordering="heuristic")
    assert ids(p, heur.order_first) == ["p", "p"]
    assert heur.objective == pytest.approx(31.7 / 3, abs=TOL)
    for order, mean in (([1, 0], 33.0 / 3), ([0, 2], 33.3 / 3)):  # the single flips
        assert to.solve(p, "lp", order=order).objective == pytest.approx(mean, abs=TOL)
    best = to.solve(p, "lp", **EXACT)
    assert ids(p, best.order_first) == ["q1", "q2"]
    assert best.objective == pytest.approx(31.2 / 3, abs=TOL)
    assert best.objective == pytest.approx(brute_force(p), abs=TOL)
    assert to.verify(p, best).ok
    # flips alone stay at the heuristic's order
    relax = Relaxation(p)
    starts = {"heuristic": heuristic_order(p), "fcfs": fcfs_order(p)}
    flips = search(p, relax, starts, window=0)
    assert ids(p, flips.order_first) == ["p", "p"] and flips.stopped == "local optimum"
    found = search(p, relax, starts)
    assert ids(p, found.order_first) == ["q1", "q2"]
    assert [h[3] for h in found.history] == ["start", "window 2"]


def test_chain_the_heuristic_keeps_a_transitive_order_the_search_drops_it():
    # catalogue.chain: the heuristic's a, b, a costs 26/3 s, c first in zone 2 costs 25/3 s
    p = chain()
    s = to.solve(p, "lp", **EXACT)
    assert ids(p, s.order_first) == ["a", "b", "c"]
    assert s.objective == pytest.approx(25 / 3, abs=TOL)
    assert s.extra["order_returned"] == "search" and s.extra["order_changes"] == 1
    assert to.solve(p, "lp", ordering="heuristic").objective == pytest.approx(26 / 3, abs=TOL)


def test_already_inside_goes_first_even_when_it_costs():
    # catalogue.in_zone: b first would give 3.5 s, but a stands inside the zone
    p = in_zone()
    s = to.solve(p, "lp", **EXACT)
    assert ids(p, s.order_first) == ["a"]
    assert s.objective == pytest.approx(6.5, abs=TOL)


# ---- bounds: never worse than the heuristic, never better than the optimum ---------------


@pytest.mark.parametrize("key", ["chain", "forced", "uneven", "lanes4_0", "lanes4_1",
                                 "lanes5_2", "lanes5_3"])
def test_between_the_brute_force_optimum_and_the_heuristic(key):
    p = small_problem(key)
    best = brute_force(p)
    heur = to.solve(p, "lp", ordering="heuristic").objective
    for extra in (EXACT, dict(budget_s=None, max_evaluations=3)):
        s = to.solve(p, "lp", **extra)
        assert s.status == to.Status.OPTIMAL and to.verify(p, s).ok
        assert best * (1 - 1e-6) <= s.objective <= heur * (1 + 1e-9)
        assert order_graph_acyclic(p, s.order_first)


@pytest.mark.parametrize("seed", [0, 2, 5])
def test_kinematic_rows_are_those_of_lp_and_the_result_is_bounded_by_enumeration(seed):
    """With limits the improvement solves the same kinematic LP as ``lp``: its objective is
    that LP's optimum for its order, and between the best of all orders (enumerated with
    the kinematic rows) and the heuristic's."""
    p = crossing_lanes(4, n_segments=12, release_spread_s=1.5, seed=seed, a_max_mps2=1.0,
                       j_max_mps3=2.0)
    assert 1 <= p.n_conflicts <= 6
    best = best_over_orders(p, kinematic=True)
    s = to.solve(p, "lp", **EXACT)
    again = to.solve(p, "lp", order=s.order_first)  # the kinematic LP of that order
    assert s.objective == pytest.approx(again.objective, rel=1e-9)
    assert s.n_constraints == again.n_constraints > p.n_conflicts
    heur = to.solve(p, "lp", ordering="heuristic").objective
    assert best * (1 - 1e-7) <= s.objective <= heur * (1 + 1e-9)


@pytest.mark.parametrize("seed", [2, 3])
def test_small_random_warehouses_between_milp_and_heuristic(seed):
    """Seed 2: the heuristic is 21.6 % above the optimum (73.96 s against 60.83 s)."""
    from traffic_opt.geometry import make_scenario

    p = make_scenario("random", n_agvs=5, seed=seed).to_problem()
    # the MILP from the heuristic's order, not from the improvement under test
    exact = to.solve(p, "milp", backend="direct", mip_gap=1e-7, start="heuristic")
    assert exact.status == to.Status.OPTIMAL
    s = to.solve(p, "lp", **EXACT)
    heur = to.solve(p, "lp", ordering="heuristic")
    assert to.verify(p, s).ok
    assert exact.objective_bound * (1 - 1e-7) <= s.objective <= heur.objective * (1 + 1e-9)
    assert exact.objective <= s.objective * (1 + 1e-6)


# ---- anytime --------------------------------------------------------------------------------


@pytest.mark.parametrize("budget", [dict(budget_s=0), dict(budget_s=None, max_evaluations=0),
                                    dict(budget_s=0.5, max_evaluations=0)])
def test_a_zero_budget_is_the_heuristics_schedule(budget):
    p = crossing_lanes(8, n_segments=24, release_spread_s=4.0, seed=3)
    paper = to.solve(p, "lp", ordering="heuristic")
    s = to.solve(p, "lp", **budget)
    np.testing.assert_array_equal(s.order_first, paper.order_first)
    np.testing.assert_array_equal(s.speed_mps, paper.speed_mps)
    assert not LP(**budget).improves_order


def test_any_budget_gives_a_verified_schedule_no_worse_with_more_evaluations():
    p = crossing_lanes(10, n_segments=30, release_spread_s=5.0, seed=0)
    heur = to.solve(p, "lp", ordering="heuristic").objective
    seen = []
    for k in (1, 2, 3, 5, 8, 13, 40, None):
        s = to.solve(p, "lp", budget_s=None, max_evaluations=k)
        assert s.status == to.Status.OPTIMAL and to.verify(p, s).ok
        # the two starts (heuristic, FCFS) are always evaluated; they count
        assert s.extra["order_evaluations"] <= (max(k, 2) if k is not None else np.inf)
        seen.append(s.objective)
    assert seen[0] <= heur * (1 + 1e-9)
    # without kinematic rows the relaxation is the LP: the best so far only improves
    assert all(b <= a * (1 + 1e-9) for a, b in itertools.pairwise(seen))
    assert seen[-1] < heur * (1 - 0.01)  # this grid: 7.3 % above the optimum (issue 22)
    # deterministic: the same budget gives the same order
    again = to.solve(p, "lp", budget_s=None, max_evaluations=13)
    np.testing.assert_array_equal(again.order_first,
                                  to.solve(p, "lp", budget_s=None,
                                           max_evaluations=13).order_first)


def test_a_warm_start_is_the_start_and_is_returned_unless_beaten():
    p = platoon()
    heur = to.solve(p, "lp", ordering="heuristic")
    s = LP(**EXACT).solve(p, warm_start=heur)
    assert ids(p, s.order_first) == ["q1", "q2"] and s.extra["order_returned"] == "search"
    best = LP(**EXACT).solve(p, warm_start=s)  # already the optimum: returned as it is
    assert best.extra["order_returned"] == "warm_start"
    np.testing.assert_array_equal(best.speed_mps, s.speed_mps)
    # a warm start of another problem object is not used as a baseline
    other = LP(**EXACT).solve(platoon(), warm_start=heur)
    assert "warm_start" not in other.extra["order_start_bounds_s"]


def test_bad_parameters_are_named():
    p = platoon()
    for params, field in ((dict(ordering="best"), "ordering"), (dict(budget_s=-1.0), "budget_s"),
                          (dict(max_evaluations=2.5), "max_evaluations")):
        with pytest.raises(to.ProblemError, match=field):
            to.solve(p, "lp", **params)


# ---- the relaxation ----------------------------------------------------------------------


def _random_orders(problem, n, rng):
    veh = problem.conflict_vehicles
    forced = (problem.conflict_segments[:, :, 0] == 0)
    for _ in range(n):
        side = rng.integers(0, 2, problem.n_conflicts)
        side = np.where(forced[:, 0], 0, np.where(forced[:, 1], 1, side))
        yield veh[np.arange(problem.n_conflicts), side]


@pytest.mark.parametrize("make, some_infeasible", [
    (lambda: crossing_lanes(6, n_segments=16, release_spread_s=3.0, seed=2), True),
    (lambda: small_problem("uneven"), True), (lambda: small_problem("forced"), False)])
def test_without_kinematic_rows_the_relaxation_is_the_lp(make, some_infeasible):
    p = make()
    relax = Relaxation(p)
    rng = np.random.default_rng(0)
    feasible = infeasible = 0
    for order in _random_orders(p, 40, rng):
        ev = relax.evaluate(first_side(p, order))
        lp = LP(kinematic=False, diagnose=False).solve(p, order=order) \
            if order_graph_acyclic(p, order) else None
        if lp is None or lp.status != to.Status.OPTIMAL:
            assert ev is None
            infeasible += 1
            continue
        feasible += 1
        assert ev is not None and ev.objective_s == pytest.approx(lp.objective, rel=1e-9)
    assert feasible and (infeasible > 0) == some_infeasible


def test_with_kinematic_rows_and_a_reference_the_relaxation_is_a_lower_bound():
    p = crossing_lanes(6, n_segments=16, release_spread_s=3.0, seed=2, a_max_mps2=1.0,
                       j_max_mps3=2.0)
    base = to.solve(p, "lp", ordering="heuristic")
    x_ref = 1.0 / base.speed_mps
    x_ref[p.segment_vehicle == 1] = np.nan  # vehicle 1 has no reference
    fixed = np.zeros(p.n_segments, dtype=bool)
    fixed[p.offsets[0]:p.offsets[0] + 3] = True  # vehicle 0 holds its first three segments
    reference = formulations.Reference(x_ref, fixed, 1e-3)
    for ref in (None, reference):
        kw = {} if ref is None else {"reference": ref.x, "fixed": ref.fixed}
        relax = Relaxation(p, kinematic=True, **kw)
        plain = Relaxation(p)
        for order in _random_orders(p, 25, np.random.default_rng(1)):
            side = first_side(p, order)
            lp = LP(diagnose=False).solve(p, order=order, reference=ref)
            ev = relax.evaluate(side)
            if lp.status == to.Status.OPTIMAL:
                assert ev is not None and ev.objective_s <= lp.objective * (1 + 1e-9)
                # the start and end rows it keeps only tighten the paper's relaxation
                low = plain.evaluate(side)
                assert low is None or ev.objective_s >= low.objective_s * (1 - 1e-12) \
                    or ref is not None


def test_the_order_graph_may_have_vehicle_cycles_but_no_event_cycles():
    """a and b meet twice: a first in the zone at a's segment 1 (b's 5), b first in the one
    at a's 6 (b's 2). Each passes the other once: a cycle between the vehicles, none
    between the events. The other way round (b first where a is early and a first where b
    is early) asks each to leave a zone before the other enters it after: a cycle."""
    p = to.Problem(
        (unit("a"), unit("b")),
        (to.Conflict(("a", "b"), ((1, 1), (5, 5))), to.Conflict(("a", "b"), ((6, 6), (2, 2)))),
    )
    good, bad = np.array([0, 1]), np.array([1, 0])
    assert not nx.is_directed_acyclic_graph(vehicle_order_graph(p, good))
    assert order_graph_acyclic(p, good) and not order_graph_acyclic(p, bad)
    relax = Relaxation(p)
    assert relax.evaluate(first_side(p, bad)) is None
    assert relax.evaluate(first_side(p, good)) is not None
    s = LP(diagnose=False).solve(p, order=bad)
    assert s.status == to.Status.INFEASIBLE
    best = to.solve(p, "lp", **EXACT)
    assert order_graph_acyclic(p, best.order_first)
    assert best.objective == pytest.approx(brute_force(p), abs=TOL)


def test_margin_is_kept():
    # the LP's safety margin is in the relaxation's order edges too
    p = to.Problem((unit("a", 4), unit("b", 4)), (to.Conflict(("a", "b"), ((2, 2), (2, 2))),))
    ev = Relaxation(p).evaluate(np.array([0]))
    assert ev.objective_s == pytest.approx((4 + 5 + SAFETY_MARGIN_S) / 2, rel=1e-12)
