"""``milp``: the exact crossing order, checked against brute-force enumeration.

The oracle enumerates all 2^C orders and solves each with ``scipy.optimize.linprog`` on
constraint rows written here from the problem definition alone (not from
``formulations.timing``).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog

import traffic_opt as to
from formulations.milp import MILP, big_m, milp_program
from tests.enumeration import best_over_orders
from traffic_opt.synthetic import crossing_lanes

REL = 1e-5


def brute_force(problem: to.Problem):
    """Best mean travel time over every admissible order (None if no order is feasible)."""
    vehicles = problem.vehicles
    start = np.cumsum([0] + [v.n_segments for v in vehicles])
    n = int(start[-1])
    lengths = np.concatenate([v.length_m for v in vehicles])
    ids = [v.id for v in vehicles]

    def time_row(i, k):
        """Coefficients and constant of vehicle i's entry time into its segment k."""
        row = np.zeros(n)
        for j in range(k):
            row[start[i] + j] = vehicles[i].length_m[j]
        return row, vehicles[i].release_time_s

    zones = []
    for conflict in problem.conflicts:
        sides = []
        for vid, (first, last) in zip(conflict.vehicles, conflict.segments):
            i = ids.index(vid)
            sides.append((time_row(i, first), time_row(i, last + 1), first == 0))
        zones.append(sides)
    c = lengths / len(vehicles)
    lo = np.concatenate([1 / v.v_max_mps for v in vehicles])
    hi = np.concatenate([1 / v.v_min_mps for v in vehicles])
    best = None
    for order in itertools.product((0, 1), repeat=len(zones)):
        rows, rhs, ok = [], [], True
        for (sides, first) in zip(zones, order):
            if sides[1 - first][2]:  # the second one starts inside the zone: not allowed
                ok = False
                break
            (_, (ex_row, ex_c), _), ((en_row, en_c), _, _) = sides[first], sides[1 - first]
            # exit(first) + clearance ≤ entry(second)
            rows.append(ex_row - en_row)
            rhs.append(en_c - ex_c - problem.clearance_time_s)
        if not ok:
            continue
        res = linprog(
            c, A_ub=np.array(rows) if rows else None, b_ub=np.array(rhs) if rhs else None,
            bounds=list(zip(lo, hi)), method="highs",
        )
        if res.status == 0 and (best is None or res.fun < best):
            best = float(res.fun)
    return best


def veh(vid, n, release=0.0, v_max=1.0, v_min=0.1):
    return to.Vehicle(vid, [1.0] * n, [v_min] * n, [v_max] * n, release_time_s=release)


def hand_built():
    """Small hand-built problems: a chain, a forced in-zone order, uneven segments."""
    chain = to.Problem(
        (veh("a", 8), veh("b", 8), veh("c", 8)),
        (
            to.Conflict(("a", "b"), ((1, 1), (2, 2))),
            to.Conflict(("b", "c"), ((3, 3), (4, 4))),
            to.Conflict(("a", "c"), ((5, 6), (5, 5))),
        ),
    )
    forced = to.Problem(
        (veh("a", 4, release=5.0), veh("b", 3), veh("c", 6, release=0.5)),
        (
            to.Conflict(("a", "b"), ((0, 1), (1, 1))),
            to.Conflict(("b", "c"), ((2, 2), (2, 3))),
            to.Conflict(("a", "c"), ((3, 3), (4, 4))),
        ),
        clearance_time_s=0.3,
    )
    uneven = to.Problem(
        (
            to.Vehicle("p", [0.5, 2.0, 1.0, 1.5, 0.7], [0.2] * 5, [1.2, 1.5, 0.8, 1.0, 1.5]),
            to.Vehicle("q", [1.0, 1.0, 0.4, 2.5], [0.1] * 4, [1.0, 2.0, 2.0, 1.0],
                       release_time_s=0.4),
            to.Vehicle("r", [2.0, 0.3, 0.3, 0.3, 2.0], [0.3] * 5, [1.5] * 5,
                       release_time_s=1.1),
        ),
        (
            to.Conflict(("p", "q"), ((1, 2), (1, 2))),
            to.Conflict(("q", "r"), ((2, 3), (1, 3))),
            to.Conflict(("p", "r"), ((3, 4), (2, 4))),
        ),
    )
    return {"chain": chain, "forced": forced, "uneven": uneven}


SMALL = {
    f"lanes{n}_{seed}": (n, seg, seed)
    for n, seg, seed in [(4, 10, 0), (4, 12, 1), (5, 12, 2), (5, 12, 3), (6, 14, 4), (6, 14, 5)]
}


def small_problem(key):
    hb = hand_built()
    if key in hb:
        return hb[key]
    n, seg, seed = SMALL[key]
    return crossing_lanes(n, n_segments=seg, release_spread_s=4.0, seed=seed)


# 2^C LPs per case: the two 6-vehicle cases (about 1,000 each, 3 s) run with -m slow
@pytest.mark.parametrize("key", [
    *hand_built(),
    *(pytest.param(k, marks=pytest.mark.slow) if SMALL[k][0] >= 6 else k for k in SMALL),
])
def test_milp_matches_brute_force(key):
    problem = small_problem(key)
    assert problem.n_conflicts <= 10
    best = brute_force(problem)
    s = MILP().solve(problem)
    assert s.status == to.Status.OPTIMAL, s.message
    assert to.verify(problem, s).ok
    assert s.objective == pytest.approx(best, rel=REL)
    # The heuristic can only be worse.
    assert to.solve(problem, "lp").objective >= best * (1 - REL)


def test_forced_order_respected():
    problem = hand_built()["forced"]
    s = to.solve(problem, "milp")
    assert s.status == to.Status.OPTIMAL
    assert problem.vehicle_ids[s.order_first[0]] == "a"  # a starts inside zone 0
    # Without the rule b would go first in zone 0 and do better: the rule costs something.
    free = to.Problem(
        (veh("a", 5, release=5.0), veh("b", 3), problem.vehicles[2]),
        (
            to.Conflict(("a", "b"), ((1, 2), (1, 1))),
            *problem.conflicts[1:2],
            to.Conflict(("a", "c"), ((4, 4), (4, 4))),
        ),
        clearance_time_s=0.3,
    )
    assert to.solve(free, "milp").order_first[0] == free.vehicle_index("b")


def test_both_backends_agree():
    problem = crossing_lanes(6, n_segments=16, release_spread_s=4.0, seed=7)
    direct = MILP(backend="direct").solve(problem)
    assert direct.status == to.Status.OPTIMAL
    highs = MILP(backend="highs").solve(problem)
    assert highs.status == to.Status.OPTIMAL
    assert highs.objective == pytest.approx(direct.objective, rel=REL)


def test_big_m_is_valid_for_every_point_in_the_box():
    problem = crossing_lanes(6, n_segments=14, release_spread_s=3.0, seed=3)
    m = big_m(problem)
    rng = np.random.default_rng(0)
    lo, hi = 1 / problem.v_max_mps, 1 / problem.v_min_mps
    idx = problem.conflict_time_indices()  # (C, 2, 2): entry, exit slots
    worst = np.full((problem.n_conflicts, 2), -np.inf)
    for x in [lo, hi, *(rng.uniform(lo, hi) for _ in range(200)),
              *(np.where(rng.random(lo.size) < 0.5, lo, hi) for _ in range(200))]:
        t = problem.entry_times(problem.length_m * x)
        gap_a = t[idx[:, 0, 1]] - t[idx[:, 1, 0]] + problem.clearance_time_s
        gap_b = t[idx[:, 1, 1]] - t[idx[:, 0, 0]] + problem.clearance_time_s
        worst = np.maximum(worst, np.column_stack((gap_a, gap_b)))
    assert np.all(worst <= m + 1e-9)
    # Tight: the corner "a at its slowest, b at its fastest" attains M_a (minus the margin).
    for c, (ia, _) in enumerate(problem.conflict_vehicles):
        x = lo.copy()
        x[problem.segment_vehicle == ia] = hi[problem.segment_vehicle == ia]
        t = problem.entry_times(problem.length_m * x)
        gap_a = t[idx[c, 0, 1]] - t[idx[c, 1, 0]] + problem.clearance_time_s
        assert gap_a == pytest.approx(m[c, 0] - 1e-6, abs=1e-9)
    # ... and never looser than the global horizon bound.
    assert np.all(m <= problem.release_time_s.max() + (problem.length_m / problem.v_min_mps).sum())


def test_program_shape_and_integrality():
    problem = crossing_lanes(4, n_segments=12, seed=0)
    prog = milp_program(problem)
    assert prog.n_variables == problem.n_segments + problem.n_conflicts
    assert prog.integer.sum() == problem.n_conflicts
    assert prog.n_constraints == 2 * problem.n_conflicts


def test_infeasible_in_every_order():
    # a starts inside the zone and stays 4 s; b reaches it at 1 s and can wait at most
    # 1 s·(1/0.9 − 1) ≈ 0.11 s: a-first is impossible, b-first is forbidden.
    problem = to.Problem(
        (veh("a", 5), to.Vehicle("b", [1.0] * 3, [0.9] * 3, [1.0] * 3)),
        (to.Conflict(("a", "b"), ((0, 3), (1, 1))),),
    )
    s = MILP().solve(problem)
    assert s.status == to.Status.INFEASIBLE
    with pytest.raises(to.InfeasibleError):
        to.solve(problem, "milp")


def test_time_limit_returns_verified_incumbent():
    problem = crossing_lanes(20, n_segments=40, release_spread_s=8.0, seed=11)
    s = to.solve(problem, "milp", time_limit_s=0.05)
    assert s.status in (to.Status.TIME_LIMIT, to.Status.OPTIMAL), s.message
    assert to.verify(problem, s).ok
    if s.status == to.Status.TIME_LIMIT:
        assert s.mip_gap >= 0 or np.isnan(s.mip_gap)
        assert "incumbent" in s.message
    assert s.objective <= to.solve(problem, "lp", ordering="heuristic").objective * (1 + 1e-9)


def test_no_conflicts():
    problem = to.Problem((veh("a", 3), veh("b", 4, v_max=0.5)))
    s = to.solve(problem, "milp")
    assert s.status == to.Status.OPTIMAL
    assert s.objective == pytest.approx((3 + 8) / 2, rel=1e-9)


def test_kinematic_milp_is_the_best_order_of_the_kinematic_lp_by_enumeration():
    """With limits, ``milp`` (kinematic rows by default, as ``lp``) is the best crossing order
    of the kinematic LP: checked against all 2^C orders, each solved as an LP with the
    rows; the rows cost time against the paper's problem (``kinematic=False``)."""
    p = crossing_lanes(3, n_segments=12, release_spread_s=1.0, seed=2, a_max_mps2=1.0,
                       j_max_mps3=2.0)
    assert 1 <= p.n_conflicts <= 6
    best = best_over_orders(p, kinematic=True)
    exact = to.solve(p, "milp", backend="direct")
    assert exact.objective == pytest.approx(best, rel=1e-6)
    plain = to.solve(p, "milp", backend="direct", kinematic=False)
    assert plain.objective < exact.objective - 1e-3
    assert to.solve(p, "lp").objective >= exact.objective - 1e-9


@pytest.mark.parametrize("key", ["chain", "uneven", "lanes4_0", "lanes5_2"])
@pytest.mark.parametrize("backend", ["direct", "highs"])
def test_the_proven_bound_is_reported_and_valid(key, backend):
    """``objective_bound`` never exceeds the brute-force optimum, and ``mip_gap`` is the
    travel-time gap to it (within ``mip_gap``, 1e-4 by default, when optimal)."""
    problem = small_problem(key)
    best = brute_force(problem)
    s = MILP(backend=backend).solve(problem)
    assert s.status == to.Status.OPTIMAL
    assert np.isfinite(s.objective_bound)
    # (the brute force has no 1e-6 s safety margin: REL covers the margins' waits)
    assert s.objective_bound <= best * (1 + REL) and best <= s.objective * (1 + REL)
    assert s.mip_gap == pytest.approx((s.objective - s.objective_bound) / s.objective, abs=1e-9)
    assert 0 <= s.mip_gap <= 1e-4 + 1e-9


def test_a_loose_mip_gap_stops_early_within_it():
    problem = crossing_lanes(10, n_segments=30, release_spread_s=5.0, seed=0)
    exact = MILP(backend="direct", mip_gap=1e-6, start="heuristic").solve(problem)
    loose = MILP(backend="direct", mip_gap=0.2, start="heuristic").solve(problem)
    for s in (exact, loose):
        assert s.status == to.Status.OPTIMAL and to.verify(problem, s).ok
        assert s.objective_bound <= exact.objective * (1 + 1e-7)
    assert loose.objective <= exact.objective * 1.2
    assert loose.mip_gap <= 0.2 + 1e-9


def test_start_orders_and_the_mip_start():
    """``start="improve"`` (default) starts HiGHS from ``lp``'s improved order, a valid
    incumbent and cut-off: the result is never worse than it, even when the time limit
    leaves the search no time; ``start="heuristic"`` reaches the same optimum."""
    problem = crossing_lanes(10, n_segments=30, release_spread_s=5.0, seed=2)
    a = MILP(backend="direct").solve(problem)
    b = MILP(backend="direct", start="heuristic").solve(problem)
    assert a.objective == pytest.approx(b.objective, rel=1e-6)
    short = MILP(backend="direct", time_limit_s=0.05).solve(problem)
    assert to.verify(problem, short).ok
    assert short.objective <= short.extra["start_objective_s"] * (1 + 1e-9)
    assert short.extra["start_objective_s"] <= to.solve(
        problem, "lp", ordering="heuristic").objective * (1 + 1e-9)
    with pytest.raises(to.ProblemError, match="start"):
        MILP(start="best").solve(problem)


@pytest.mark.parametrize("backend", ["direct", "highs"])
def test_max_solutions_stops_at_a_verified_order_no_better_than_the_optimum(backend):
    """``max_solutions=1`` (the TMS's last resort) returns a verified schedule whose mean
    travel time is at least the brute-force optimum; with no limit it is the optimum."""
    problem = small_problem("lanes5_3")
    best = brute_force(problem)
    first = MILP(backend=backend, max_solutions=1, start="heuristic", cutoff=False,
                 kinematic=False).solve(problem)
    assert first.ok and first.status in (to.Status.OPTIMAL, to.Status.TIME_LIMIT)
    assert to.verify(problem, first).ok
    assert first.objective >= best * (1 - REL)
    full = MILP(backend=backend, kinematic=False).solve(problem)
    assert full.objective == pytest.approx(best, rel=REL)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "1"])
def test_max_solutions_must_be_a_positive_integer(bad):
    with pytest.raises(to.ProblemError, match="max_solutions"):
        MILP(max_solutions=bad).solve(small_problem("lanes4_0"))
    with pytest.raises(to.ProblemError, match="max_solutions"):  # set_params is checked too
        MILP().set_params(max_solutions=bad).solve(small_problem("lanes4_0"))
