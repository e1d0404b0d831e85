"""Zones per place (issue 17): every shared lane cut into tiles, one zone per tile with an
occupancy per vehicle that drives the lane.

The brute-force coverage checks of ``tests/geometry/test_conflicts.py`` (sampled points of
every pair closer than the clearance must lie in some zone both occupy) run on the default,
``follow_zones="place"``; here the structure of the tiles, derived by hand on a straight
corridor, and the plans' safety in the plane.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import traffic_opt as to
from formulations import backends
from formulations.lp import order_lp
from tests.kzones import pairwise_expansion
from traffic_opt.errors import ProblemError
from traffic_opt.geometry import Scenario, roadmap_from_spec, warehouse_jam
from traffic_opt.precedence import heuristic_order
from traffic_opt.schedule import Status

R, MARGIN = 0.6, 0.1
N, E, S = math.pi / 2, 0.0, -math.pi / 2


def _corridor(**kw):
    """Three vehicles come up spurs x = 0, 10, 20 (from y = -10) onto an eastbound corridor
    y = 0 and leave it down spurs x = 60, 70, 80; all three drive the corridor lane 20 → 60
    (40 m), the first two also 10 → 20 (10 m)."""
    nodes = [
        ("c0", 0, 0, E),
        ("c1", 10, 0, E),
        ("c2", 20, 0, E),
        ("c6", 60, 0, E),
        ("c7", 70, 0, E),
        ("c8", 80, 0, E),
    ]
    lanes = [
        ("c01", "c0", "c1"),
        ("c12", "c1", "c2"),
        ("c26", "c2", "c6"),
        ("c67", "c6", "c7"),
        ("c78", "c7", "c8"),
    ]
    vehicles = []
    for k, (xs, xg) in enumerate([(0, 80), (10, 70), (20, 60)]):
        nodes += [(f"s{k}", xs, -10, N), (f"g{k}", xg, -10, S)]
        lanes += [
            (f"up{k}", f"s{k}", f"c{xs // 10}", "g2"),
            (f"dn{k}", f"c{xg // 10}", f"g{k}", "g2"),
        ]
        vehicles.append((f"v{k}", f"s{k}", f"g{k}"))
    rm = roadmap_from_spec(nodes, lanes)
    return Scenario(rm, vehicles, footprint_radius_m=R, margin_m=MARGIN, **kw)


def test_corridor_lane_is_cut_into_tiles_shared_by_all_its_vehicles():
    # The 40 m lane c2 → c6 with 4 m tiles: ceil(40 / 4) = 10 tiles, each one zone with
    # the three vehicles; the 10 m lane c1 → c2: ceil(10 / 4) = 3 tiles with v0 and v1.
    sc = _corridor()
    p = sc.to_problem()
    by_k = {}
    for c in p.conflicts:
        by_k.setdefault(tuple(sorted(c.vehicles)), []).append(c)
    assert len(by_k[("v0", "v1", "v2")]) == 10
    tiles01 = [c for c in by_k[("v0", "v1")] if len(c.vehicles) == 2]
    assert len(tiles01) >= 3
    # Every occupancy of a tile spans the tile (4 m) widened on both sides by w/2 + h
    # (w ≈ the clearance 1.3 m + 2 h on a straight lane): about 5.6 m, so 5 to 7 segments
    # of 1 m (segment rounding adds up to one at each end).
    for c in by_k[("v0", "v1", "v2")]:
        for first, last in c.segments:
            assert 5 <= last - first + 1 <= 8
    # Along the corridor, a tile's occupancies are the same stretch of road for all three:
    # v0 enters the lane c2 → c6 after 10 m of spur and 20 m of corridor more than v2,
    # v1 after 10 m more, so their segment ranges are shifted by those distances.
    p_len = {v.id: v.segment_start_m for v in p.vehicles}
    shifts = []
    for c in by_k[("v0", "v1", "v2")]:
        start = {vid: p_len[vid][r[0]] for vid, r in zip(c.vehicles, c.segments)}
        shifts.append((start["v0"] - start["v2"], start["v1"] - start["v2"]))
    shifts = np.array(shifts[1:-1])  # inner tiles (the end tiles are clipped at the spurs)
    assert np.all(np.abs(shifts[:, 0] - 20) <= 1.5)
    assert np.all(np.abs(shifts[:, 1] - 10) <= 1.5)


def test_a_small_jam_has_zones_shared_by_several_vehicles():
    place = warehouse_jam(8, n_aisles=8, n_gates=1).to_problem()
    pair = warehouse_jam(8, n_aisles=8, n_gates=1, follow_zones="pair").to_problem()
    assert max(len(c.vehicles) for c in place.conflicts) >= 3
    assert all(len(c.vehicles) == 2 for c in pair.conflicts)


def test_consecutive_rows_equal_all_pairs_on_place_zones():
    # Same order, two LPs: rows between consecutive occupancies vs one row per pair (and the
    # pairwise expansion written from the conflicts alone): the same optimum.
    p = warehouse_jam(8, n_aisles=8, n_gates=1).to_problem()
    order = heuristic_order(p)
    values = []
    for prog in (order_lp(p, order), order_lp(p, order, all_pairs=True)):
        res = backends.solve(prog, "direct")
        assert res.status == Status.OPTIMAL
        values.append(res.objective)
    expanded = pairwise_expansion(p)
    assert expanded.n_conflicts == p.n_conflicts
    res = backends.solve(order_lp(expanded, order, all_pairs=True), "direct")
    values.append(res.objective)
    np.testing.assert_allclose(values, values[0], rtol=1e-7)


def test_place_plan_keeps_footprints_apart_in_the_plane():
    p = warehouse_jam(10, n_aisles=10, n_gates=1).to_problem()
    plan = to.plan(p)
    assert plan.ok
    assert "distance" in plan.report.checks
    # the verifier's continuous-time check: the smallest gap between footprints
    assert plan.report.figures["min_distance_m"] >= 0


def test_follow_zones_is_validated():
    with pytest.raises(ProblemError) as err:
        _corridor(follow_zones="lane")
    assert err.value.path == "follow_zones"
