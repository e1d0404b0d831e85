"""Every registered formulation on a catalogue of problems, through ``traffic_opt.solve``.

Each case carries its optimum where it can be derived by hand (mean travel time, s) and the
formulations expected to reach it; every other result must be verified and no better than
the optimum. SAFETY_MARGIN_S (1 µs) makes solver objectives ≈1e-6 s larger: rel tol 1e-5.
"""

from __future__ import annotations

import numpy as np
import pytest

import formulations
import traffic_opt as to
from traffic_opt.synthetic import crossing_lanes

REL = 1e-5


def veh(vid, n, release=0.0, v_max=1.0, v_min=0.1):
    return to.Vehicle(vid, [1.0] * n, [v_min] * n, [v_max] * n, release_time_s=release)


def crossing(clearance=0.0):
    # Both reach their one-segment zone at 2 s at full speed and would share it during
    # [2, 3] s: one waits until the other leaves (plus the clearance). Travel 4 and 5 s.
    return to.Problem(
        (veh("a", 4), veh("b", 4)),
        (to.Conflict(("a", "b"), ((2, 2), (2, 2))),),
        clearance_time_s=clearance,
    )


def in_zone():
    # a stands inside the zone (range starts at segment 0) until its release at 5 s and
    # occupies it during [5, 7] s; b would pass during [1, 2] s, but a must go first, so b
    # enters segment 1 at 7 s: travel 4 s (a) and 9 s (b), although b first would give 3.5.
    return to.Problem(
        (veh("a", 4, release=5.0), veh("b", 3)), (to.Conflict(("a", "b"), ((0, 1), (1, 1))),)
    )


def chain():
    # Zone 0: a [1, 2] s before b [2, 3] s; zone 1: b [3, 4] s before c [4, 5] s, so the
    # heuristic's graph implies a before c in zone 2, where a occupies [5, 7] s and c [5, 6] s:
    # c waits 2 s (mean 26/3 s). The optimum lets c go first and a wait 1 s: mean 25/3 s
    # (zone 2 needs a delay of ≥ 1 s on a or ≥ 2 s on c; zones 0 and 1 need none).
    return to.Problem(
        (veh("a", 8), veh("b", 8), veh("c", 8)),
        (
            to.Conflict(("a", "b"), ((1, 1), (2, 2))),
            to.Conflict(("b", "c"), ((3, 3), (4, 4))),
            to.Conflict(("a", "c"), ((5, 6), (5, 5))),
        ),
    )


def head_on():
    # One corridor driven both ways: a's segments 2..7 are b's segments 2..7 of the reversed
    # path (a's k is b's 9 − k). Both occupy it during [2, 8] s at full speed: one waits 6 s.
    return to.Problem(
        (veh("a", 10), veh("b", 10)), (to.Conflict(("a", "b"), ((2, 7), (2, 7))),)
    )


def free_roads():
    # No conflicts: everybody drives at full speed.
    return to.Problem((veh("a", 3), veh("b", 5, v_max=0.5)))


EVERYONE = ("lp", "qp", "milp")
CASES = {
    # name: (factory, optimum or None, formulations expected to reach it)
    "crossing": (crossing, (4 + 5) / 2, EVERYONE),
    "crossing_clearance": (lambda: crossing(0.5), (4 + 5.5) / 2, EVERYONE),
    "in_zone": (in_zone, (4 + 9) / 2, EVERYONE),
    "chain": (chain, 25 / 3, ("milp",)),
    "head_on": (head_on, (10 + 16) / 2, EVERYONE),
    "free_roads": (free_roads, (3 + 10) / 2, (*EVERYONE, "nlp")),
    "lanes4": (lambda: crossing_lanes(4, n_segments=12, release_spread_s=2.0, seed=1), None, ()),
    "lanes6": (lambda: crossing_lanes(6, n_segments=14, release_spread_s=3.0, seed=2), None, ()),
    "lanes8": (lambda: crossing_lanes(8, n_segments=24, release_spread_s=4.0, seed=3), None, ()),
}


@pytest.fixture(scope="module")
def optima():
    """The MILP optimum of every case (the yardstick for the cases without a hand optimum)."""
    return {name: to.solve(f(), "milp").objective for name, (f, _, _) in CASES.items()}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("name", formulations.available())
def test_formulation_on_catalogue(name, case, optima):
    factory, optimum, exact = CASES[case]
    problem = factory()
    schedule = to.solve(problem, name)
    assert to.verify(problem, schedule).ok
    # The formulation itself delivered (no fallback).
    assert schedule.status in (to.Status.OPTIMAL, to.Status.LOCALLY_OPTIMAL), schedule.message
    assert schedule.objective == pytest.approx(schedule.mean_travel_time_s, rel=1e-9)
    best = optimum if optimum is not None else optima[case]
    assert schedule.objective >= best * (1 - REL)
    if name in exact:
        assert schedule.objective == pytest.approx(optimum, rel=REL)
    if name == "milp" and optimum is not None:
        assert optima[case] == pytest.approx(optimum, rel=REL)
    if case == "in_zone":  # a starts inside the zone: it crosses first
        assert problem.vehicle_ids[schedule.order_first[0]] == "a"


def test_chain_heuristic_gap():
    # The heuristic keeps the transitively implied order; the exact MILP does not.
    problem = chain()
    lp = to.solve(problem, "lp")
    milp = to.solve(problem, "milp")
    assert lp.objective == pytest.approx(26 / 3, rel=REL)
    assert milp.objective == pytest.approx(25 / 3, rel=REL)
    ids = problem.vehicle_ids
    assert [ids[i] for i in lp.order_first] == ["a", "b", "a"]
    assert [ids[i] for i in milp.order_first] == ["a", "b", "c"]
    assert np.all(to.solve(problem, "qp").objective <= lp.objective * (1 + 1e-9))
