"""Zones with k ≥ 3 occupancies in Step 1 (issue 17): each form against the other, expanded.

* the fixed-order LP with rows between consecutive occupancies only has the same optimum as
  the LP with one row per pair, for the same order (random orders that are sequences, and
  the heuristic's);
* ``milp`` finds the same optimum on a k-zone problem as on its pairwise expansion (written
  in ``tests.kzones`` from the conflicts alone), and as brute-force enumeration of every
  pairwise order (``tests.formulations.test_milp.brute_force``, rows written from the
  problem's definition, solved by ``scipy.optimize.linprog``);
* ``qp`` and ``nlp`` return verified schedules on k-zone problems.
"""

from __future__ import annotations

import numpy as np
import pytest

import traffic_opt as to
from formulations import backends
from formulations.lp import order_lp
from formulations.milp import MILP
from tests.formulations.test_milp import brute_force
from tests.kzones import pairwise_expansion, random_zone_problem
from traffic_opt.precedence import heuristic_order, zone_sequences
from traffic_opt.schedule import Status


def sequence_order(problem, rng) -> np.ndarray:
    """A random crossing order that is a sequence in every zone: a random permutation of
    each zone's occupancies, a vehicle's own occupancies put back in path order; the first
    vehicle of every pair is the one earlier in it."""
    pos = np.empty(problem.n_occupancies)
    for z, c in enumerate(problem.conflicts):
        lo = problem.zone_offsets[z]
        k = len(c.vehicles)
        perm = rng.permutation(k).astype(float)
        for vid in set(c.vehicles):
            mine = [j for j in range(k) if c.vehicles[j] == vid]
            by_path = sorted(mine, key=lambda j: c.segments[j][0])
            slots = sorted(perm[mine])
            for j, slot in zip(by_path, slots):
                perm[j] = slot
        pos[lo : lo + k] = perm
    occ = problem.pair_occupancies
    earlier = np.where(pos[occ[:, 0]] < pos[occ[:, 1]], 0, 1)
    return problem.conflict_vehicles[np.arange(problem.n_conflicts), earlier]


def _solve(problem, order, all_pairs, kinematic=False):
    prog = order_lp(problem, order, kinematic=kinematic, all_pairs=all_pairs)
    return backends.solve(prog, "direct"), prog


@pytest.mark.parametrize("seed", range(30))
def test_consecutive_rows_lp_equals_all_pairs_lp(seed):
    rng = np.random.default_rng(seed)
    p = random_zone_problem(seed, n_vehicles=5, n_zones=4, k_range=(3, 6))
    for order in (sequence_order(p, rng), heuristic_order(p)):
        seq = zone_sequences(p, order)
        r1, prog1 = _solve(p, order, all_pairs=False)
        r2, prog2 = _solve(p, order, all_pairs=True)
        assert prog2.n_constraints == p.n_conflicts
        if seq.linear.all():
            # at most k - 1 rows per zone
            assert prog1.n_constraints <= p.n_occupancies - p.n_zones
        assert r1.status == r2.status
        if r1.status == Status.OPTIMAL:
            assert r1.objective == pytest.approx(r2.objective, rel=1e-7, abs=1e-9)
            # and the consecutive LP's point is feasible for every pair
            a, b = prog2.a, prog2.row_hi
            assert np.all(a @ r1.x[: p.n_segments] <= b + 1e-7)


def test_sequence_of_a_hand_zone():
    """Zone of a0 [1, 1], a1 [1, 1], a0 [3, 3], a2 [2, 2] with a1 first everywhere, then a0,
    then a2 (pairs in occupancy order: (0,1) a0-a1, (0,3) a0-a2, (1,2) a1-a0, (1,3) a1-a2,
    (2,3) a0-a2): the sequence a1, a0 [1,1], a0 [3,3], a2; links a1→a0 (pair 0) and
    a0 [3,3]→a2 (pair 4); the link a0→a0 needs no row."""
    vs = tuple(to.Vehicle(f"a{i}", np.ones(5), np.full(5, 0.1), np.ones(5)) for i in range(3))
    p = to.Problem(vs, (to.Conflict(("a0", "a1", "a0", "a2"), ((1, 1), (1, 1), (3, 3), (2, 2))),))
    assert p.conflict_vehicles.tolist() == [[0, 1], [0, 2], [1, 0], [1, 2], [0, 2]]
    order = np.array([1, 0, 1, 1, 0])
    seq = zone_sequences(p, order)
    assert seq.linear.tolist() == [True]
    assert seq.occupancies.tolist() == [1, 0, 2, 3]
    assert seq.links.tolist() == [0, 4]
    # a2 before a0's first visit but after its second: not a sequence, all pairs kept
    bad = zone_sequences(p, np.array([1, 2, 1, 1, 0]))
    assert bad.linear.tolist() == [False] and bad.links.tolist() == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("seed", range(4))
def test_milp_same_optimum_as_on_the_pairwise_expansion(seed):
    p = random_zone_problem(
        seed, n_vehicles=3, n_segments=6, n_zones=2, k_range=(3, 3), repeat=False
    )
    e = pairwise_expansion(p)
    m = MILP(kinematic=False, mip_gap=0.0)
    s_k, s_e = m.solve(p), m.solve(e)
    best = brute_force(e)
    assert s_k.ok == s_e.ok == (best is not None)
    if best is not None:
        assert s_k.objective == pytest.approx(s_e.objective, rel=1e-6)
        assert s_k.objective == pytest.approx(best, rel=1e-5)
        assert to.verify(p, s_k).ok


@pytest.mark.parametrize("name", ["qp", "nlp"])
def test_disjunctive_forms_accept_k_zones(name):
    p = random_zone_problem(3, n_vehicles=4, n_zones=2, k_range=(3, 4))
    s = to.solve(p, name, fallback=False)
    assert s.ok and to.verify(p, s).ok
