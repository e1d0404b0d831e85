"""The order search evaluates its starts on the zone sequences' consecutive links only
(issue 17): the relaxation's least solution must be the one on all pairwise edges.

Compared on random problems with multi-vehicle zones, for orders that are sequences and for
the heuristic's and FCFS orders (whose zones need not all be sequences: those keep all their
pairs), against ``Relaxation.evaluate`` with every edge active.
"""

from __future__ import annotations

import numpy as np
import pytest

from formulations.order_search import Relaxation
from formulations.timing import first_side
from tests.formulations.test_kzones import sequence_order
from tests.kzones import random_zone_problem
from traffic_opt.precedence import fcfs_order, heuristic_order, zone_sequences


@pytest.mark.parametrize("seed", range(25))
@pytest.mark.parametrize("kinematic", [False, True])
def test_least_solution_on_links_equals_all_pairs(seed, kinematic):
    p = random_zone_problem(seed, n_vehicles=6, n_segments=12, n_zones=6, k_range=(3, 6))
    relax = Relaxation(p, kinematic=kinematic, a_max_mps2=1.0)
    rng = np.random.default_rng(seed)
    for order in (sequence_order(p, rng), heuristic_order(p), fcfs_order(p)):
        side = first_side(p, order)
        active = np.zeros(p.n_conflicts, dtype=bool)
        active[zone_sequences(p, order).links] = True
        full, links = relax.evaluate(side), relax.evaluate(side, active)
        assert (full is None) == (links is None)
        if full is not None:
            assert links.objective_s == pytest.approx(full.objective_s, rel=1e-12)
            np.testing.assert_allclose(links.tau, full.tau, rtol=0, atol=1e-9)
