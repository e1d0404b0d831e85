"""Conflict zones: hand-built geometries with known zones, and an independent brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from traffic_opt.errors import InfeasibleError
from traffic_opt.geometry import Scenario, random_tasks, roadmap_from_spec, warehouse_jam

R, MARGIN = 0.6, 0.1
CLEAR = 2 * R + MARGIN
N, E, S, W = math.pi / 2, 0.0, -math.pi / 2, math.pi
# The detector may flag pairs up to about 2 h (h = 0.1 m) farther apart than the clearance.
SLACK = 0.3


def _problem(nodes, lanes, vehicles, **kw):
    rm = roadmap_from_spec(nodes, lanes)
    return Scenario(rm, vehicles, footprint_radius_m=R, margin_m=MARGIN, **kw).to_problem()


def _maximal(nodes, lanes, vehicles):
    """Zones as the paper's maximal runs (no tiling of same-direction stretches)."""
    return _problem(nodes, lanes, vehicles, follow_tile_m=None)


def _cells(problem, a, b, clearance, step=0.05):
    """Brute force: segment pairs of a and b with sampled points closer than ``clearance``."""
    out = set()
    va, vb = (problem.vehicles[problem.vehicle_index(v)] for v in (a, b))
    ga, gb = problem.geometry.paths[a], problem.geometry.paths[b]
    sa = np.linspace(0, va.path_length_m, math.ceil(va.path_length_m / step) + 1)
    sb = np.linspace(0, vb.path_length_m, math.ceil(vb.path_length_m / step) + 1)
    pa, pb = ga.point(sa), gb.point(sb)
    ka = np.clip(np.searchsorted(va.segment_start_m, sa, side="right") - 1, 0, va.n_segments - 1)
    kb = np.clip(np.searchsorted(vb.segment_start_m, sb, side="right") - 1, 0, vb.n_segments - 1)
    for lo in range(0, sa.size, 2000):
        i, j = np.nonzero(cdist(pa[lo:lo + 2000], pb) < clearance)
        out.update(zip(ka[lo + i].tolist(), kb[j].tolist()))
    return out


def _zones(problem, a, b):
    """Zone boxes of the pair, oriented as (a-range, b-range): every (a, b) couple of
    occupancies of a zone (a zone with k occupancies excludes each such couple)."""
    boxes = []
    for c in problem.conflicts:
        occ = list(zip(c.vehicles, c.segments))
        boxes += [(ra, rb) for va, ra in occ for vb, rb in occ if (va, vb) == (a, b)]
    return boxes


def _runs(ks):
    ks = sorted(set(ks))
    runs, start = [], ks[0]
    for p, q in zip(ks, ks[1:] + [None]):
        if q is None or q > p + 1:
            runs.append((start, p))
            if q is not None:
                start = q
    return runs


def _check_against_brute_force(problem):
    """No missed conflict, and no zone without a (nearly) conflicting pair of points."""
    ids = problem.vehicle_ids
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            truth = _cells(problem, a, b, CLEAR)
            boxes = _zones(problem, a, b)
            for ka, kb in truth:
                assert any(fa <= ka <= la and fb <= kb <= lb for (fa, la), (fb, lb) in boxes), \
                    f"missed conflict {a}[{ka}] / {b}[{kb}]"
            if boxes:
                near = _cells(problem, a, b, CLEAR + SLACK)
                for (fa, la), (fb, lb) in boxes:
                    assert any(fa <= ka <= la and fb <= kb <= lb for ka, kb in near)


def test_x_crossing_has_the_known_zone():
    # A drives east on y = 0 and crosses B's northbound lane x = 10.5 at s_A = 10.5 and
    # s_B = 10. Points within 1.3 m of the other line: s_A ∈ (9.2, 11.8), s_B ∈ (8.7, 11.3).
    p = _problem(
        [("a0", 0, 0, E), ("a1", 20, 0, E), ("b0", 10.5, -10, N), ("b1", 10.5, 10, N)],
        [("a", "a0", "a1"), ("b", "b0", "b1")],
        [("A", "a0", "a1"), ("B", "b0", "b1")],
    )
    assert [c.vehicles for c in p.conflicts] == [("A", "B")]
    assert p.conflicts[0].segments == ((9, 11), (8, 11))
    _check_against_brute_force(p)


MERGE_NODES = [
    ("m0", 0, 0, E), ("m1", 20, 0, E), ("m2", 30, 0, E), ("m3", 45, 0, E),
    ("b0", 15, -15, N), ("b1", 15, -5, N), ("b2", 35, -5, S), ("b3", 35, -15, S),
]
MERGE_LANES = [
    ("m01", "m0", "m1"), ("m12", "m1", "m2"), ("m23", "m2", "m3"),
    ("b01", "b0", "b1"), ("b1m1", "b1", "m1", "g2"), ("m2b2", "m2", "b2", "g2"),
    ("b23", "b2", "b3"),
]


def test_t_merge_shared_stretch_and_diverge_form_one_maximal_zone():
    p = _maximal(MERGE_NODES, MERGE_LANES, [("A", "m0", "m3"), ("B", "b0", "b3")])
    assert len(p.conflicts) == 1
    (fa, la), (fb, lb) = p.conflicts[0].segments
    truth = _cells(p, "A", "B", CLEAR)
    ta, tb = _runs(k for k, _ in truth), _runs(k for _, k in truth)
    assert len(ta) == len(tb) == 1
    # The zone is the true run, up to one segment of conservatism at each end.
    assert ta[0][0] - 1 <= fa <= ta[0][0] and ta[0][1] <= la <= ta[0][1] + 1
    assert tb[0][0] - 1 <= fb <= tb[0][0] and tb[0][1] <= lb <= tb[0][1] + 1
    # It spans the merge at x = 20 and the diverge at x = 30 (A's s = x).
    assert fa <= 18 and la >= 31
    _check_against_brute_force(p)


def test_shared_stretch_is_tiled_so_vehicles_can_follow():
    p = _problem(MERGE_NODES, MERGE_LANES, [("A", "m0", "m3"), ("B", "b0", "b3")])
    _check_against_brute_force(p)
    zones = [c.segments for c in p.conflicts]
    assert len(zones) >= 3  # the merge, tiles of the shared 10 m, the diverge
    # Zones of the shared stretch (A's s = x between 20 and 30) are short: A may enter
    # a tile right after B left it, so they can drive one behind the other.
    inner = [(a, b) for a, b in zones if a[0] >= 20 and a[1] < 30]
    assert inner and all(a[1] - a[0] <= 4 + 3 for a, _ in inner)
    # Together the zones still span the merge at x = 20 and the diverge at x = 30.
    assert min(a[0] for a, _ in zones) <= 18 and max(a[1] for a, _ in zones) >= 31


def test_head_on_corridor_forms_one_zone():
    # A drives east through the corridor 0 ≤ x ≤ 20 (y = 0), B drives west through it.
    nodes = [
        ("a0", -10, 0, E), ("e0", 0, 0, E), ("e1", 20, 0, E), ("a2", 25, 5, N), ("a3", 25, 15, N),
        ("b0", 25, -15, N), ("b1", 25, -5, N), ("w1", 20, 0, W), ("w0", 0, 0, W),
        ("b2", -5, -5, S), ("b3", -5, -15, S),
    ]
    lanes = [
        ("a0e0", "a0", "e0"), ("e0e1", "e0", "e1"), ("e1a2", "e1", "a2", "g2"), ("a23", "a2", "a3"),
        ("b01", "b0", "b1"), ("b1w1", "b1", "w1", "g2"), ("w1w0", "w1", "w0"),
        ("w0b2", "w0", "b2", "g2"), ("b23", "b2", "b3"),
    ]
    p = _problem(nodes, lanes, [("A", "a0", "a3"), ("B", "b0", "b3")])
    assert len(p.conflicts) == 1
    (fa, la), (_fb, _lb) = p.conflicts[0].segments
    seg_a = p.vehicles[0].length_m[0]
    assert fa * seg_a <= 10 - CLEAR + 0.5 and (la + 1) * seg_a >= 30  # the whole corridor
    truth = _cells(p, "A", "B", CLEAR)
    # Head on: the earlier A is in the corridor, the later B is (anti-diagonal cells).
    early_a = [kb for ka, kb in truth if ka == min(k for k, _ in truth) + 2]
    late_a = [kb for ka, kb in truth if ka == max(k for k, _ in truth) - 2]
    assert min(early_a) > max(late_a)
    _check_against_brute_force(p)


def test_a_pair_crossing_twice_gets_two_zones():
    nodes = [("a0", 0, 0, E), ("a1", 40, 0, E), ("b0", 5, -10, N), ("b1", 5, 5, N),
             ("b2", 10, 10, E), ("b3", 25, 10, E), ("b4", 30, 5, S), ("b5", 30, -10, S)]
    lanes = [("a", "a0", "a1"), ("b01", "b0", "b1"), ("b12", "b1", "b2", "g2"),
             ("b23", "b2", "b3"), ("b34", "b3", "b4", "g2"), ("b45", "b4", "b5")]
    p = _problem(nodes, lanes, [("A", "a0", "a1"), ("B", "b0", "b5")])
    assert len(p.conflicts) == 2
    (a1, b1), (a2, b2) = (c.segments for c in p.conflicts)
    assert a1 == (3, 6) and a2 == (28, 31)  # s_A ∈ (3.7, 6.3) and (28.7, 31.3)
    assert b1[1] < b2[0]
    _check_against_brute_force(p)


CORRIDOR = [("c0", 0, 0, E), ("c1", 10, 0, E), ("c2", 20, 0, E)]


def test_start_on_another_path_is_a_zone_from_segment_zero():
    nodes = CORRIDOR + [("s", 10, 1.0, N), ("t", 10, 11, N)]
    p = _problem(nodes, [("c01", "c0", "c1"), ("c12", "c1", "c2"), ("st", "s", "t")],
                 [("A", "c0", "c2"), ("B", "s", "t")])
    assert len(p.conflicts) == 1
    (fa, _la), (fb, _lb) = p.conflicts[0].segments
    assert fb == 0 and fa > 0
    _check_against_brute_force(p)


def test_goal_on_another_path_is_infeasible():
    nodes = CORRIDOR + [("s", 10, 11, S), ("t", 10, 1.0, S)]
    with pytest.raises(InfeasibleError, match=r"goal of vehicle 'B'.*path of vehicle 'A'") as err:
        _problem(nodes, [("c01", "c0", "c1"), ("c12", "c1", "c2"), ("st", "s", "t")],
                 [("A", "c0", "c2"), ("B", "s", "t")])
    assert err.value.vehicles == ("B", "A")


def test_goal_at_another_start_is_allowed():
    # B parks next to A's start: A leaves first, so B never blocks it.
    nodes = CORRIDOR + [("s", 0, 11, S), ("t", 0, 1.0, S)]
    p = _problem(nodes, [("c01", "c0", "c1"), ("c12", "c1", "c2"), ("st", "s", "t")],
                 [("A", "c0", "c2"), ("B", "s", "t")])
    assert len(p.conflicts) == 1
    (fa, _), (_, lb) = p.conflicts[0].segments
    assert fa == 0 and lb == p.vehicles[1].n_segments - 1


def test_both_starting_in_one_zone_is_infeasible():
    nodes = CORRIDOR + [("w0", 20, 0.5, W), ("w1", 0, 0.5, W)]
    with pytest.raises(InfeasibleError, match="both start inside the same conflict zone"):
        _problem(nodes, [("c01", "c0", "c1"), ("c12", "c1", "c2"), ("w", "w0", "w1")],
                 [("A", "c0", "c2"), ("B", "w0", "w1")])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_missed_conflict_on_random_scenarios(seed):
    sc = random_tasks(8, seed, n_aisles=6, n_gates=2)
    p = sc.to_problem()
    assert p.n_conflicts > 0
    _check_against_brute_force(p)


def test_no_missed_conflict_in_a_small_jam():
    p = warehouse_jam(6, n_aisles=6, n_gates=1).to_problem()
    _check_against_brute_force(p)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(3, 13))
def test_no_missed_conflict_on_more_random_scenarios(seed):
    p = random_tasks(12, seed, n_aisles=10, locations_per_aisle=3).to_problem()
    _check_against_brute_force(p)
