"""The vectorised zone construction and conflict validation against plain references.

``find_conflicts`` and ``Problem``'s conflict validation avoid per-zone Python code (issue 5's
300-vehicle target); these tests pin their helpers to straightforward implementations and
the zones to the ones the earlier per-object code produced.
"""

from __future__ import annotations

import dataclasses
import hashlib
import pickle

import numpy as np
import pytest

from traffic_opt import Conflict, Problem, Vehicle
from traffic_opt.errors import ProblemError
from traffic_opt.geometry import Scenario, make_scenario, warehouse_jam
from traffic_opt.geometry.conflicts import (
    LaneOccurrences,
    absorbed_by_stretches,
    conflicts_of_rows,
    expand_ranges,
    join_occurrences,
    unchecked_conflict,
    unchecked_conflicts,
    unique_rows,
)

# ---- zones unchanged ---------------------------------------------------------------------

# sha256 prefixes of repr(conflicts) as built by the earlier per-object implementation.
GOLDEN = {
    ("jam", 30, 0, 4.0): (3100, "6ef11d50504fadc4"),
    ("jam", 30, 0, None): (450, "57fbe7f15e721be5"),
    ("random", 30, 0, 4.0): (680, "4e00b922fe762a51"),
    ("random", 30, 3, 4.0): (892, "8bf5aa397a7ddded"),
}


# The tasks random_tasks(30, 0) drew before it refused a start zone shared with a kept
# vehicle at draw time (issue 17; it now draws another set): the zones are pinned on these.
RANDOM_30_0 = [("a26.2", "a20.0"), ("a9.2", "a8.1"), ("a0.2", "a2.1"), ("a25.1", "a20.1"),
               ("a15.2", "a19.0"), ("a22.3", "a19.3"), ("a29.1", "a17.1"), ("a12.1", "a27.0"),
               ("a1.0", "a24.0"), ("a12.2", "a13.0"), ("a3.3", "a0.0"), ("a20.3", "a16.2"),
               ("a11.3", "a14.2"), ("g3", "a25.0"), ("a21.1", "a29.3"), ("a18.0", "a22.2"),
               ("a8.0", "a17.3"), ("a22.1", "a18.2"), ("a23.3", "a10.2"), ("a28.0", "a10.1"),
               ("a2.2", "a1.2"), ("a9.3", "a7.2"), ("a9.1", "a28.1"), ("a27.3", "a6.1"),
               ("a27.1", "g0"), ("g2", "a28.3"), ("a27.2", "a8.2"), ("a6.0", "a24.2"),
               ("a16.1", "a23.1"), ("a14.3", "a18.3")]


@pytest.mark.parametrize("key", list(GOLDEN))
def test_zones_match_the_earlier_implementation(key):
    kind, n, seed, tile = key
    sc = make_scenario(kind, n, seed)
    if key[:3] == ("random", 30, 0):
        sc = Scenario(sc.roadmap, tuple((f"agv{i}", s, g) for i, (s, g) in
                                        enumerate(RANDOM_30_0)))
    # the earlier implementation's zones are the per-pair ones (follow_zones="pair")
    sc = Scenario(sc.roadmap, sc.vehicles, follow_tile_m=tile, follow_zones="pair")
    conflicts = sc.conflicts()
    count, digest = GOLDEN[key]
    assert len(conflicts) == count
    assert hashlib.sha256(repr(conflicts).encode()).hexdigest()[:16] == digest
    for c in conflicts[:50]:
        assert type(c) is Conflict
        assert all(type(v) is str for v in c.vehicles)
        assert all(type(k) is int for r in c.segments for k in r)


def test_problem_arrays_match_the_conflicts():
    sc = warehouse_jam(30, follow_zones="pair")  # two-vehicle zones: pair c is zone c
    p = sc.to_problem()
    veh = np.array([[p.vehicle_index(a), p.vehicle_index(b)] for a, b in
                    (c.vehicles for c in p.conflicts)])
    seg = np.array([c.segments for c in p.conflicts])
    assert p.conflict_vehicles.dtype == veh.dtype and p.conflict_segments.dtype == seg.dtype
    np.testing.assert_array_equal(p.conflict_vehicles, veh)
    np.testing.assert_array_equal(p.conflict_segments, seg)
    assert not p.conflict_vehicles.flags.writeable


# ---- helpers against references ----------------------------------------------------------


def test_expand_matches_concatenated_ranges():
    rng = np.random.default_rng(1)
    for size in (0, 1, 7, 50):
        start = rng.integers(0, 100, size)
        count = rng.integers(0, 4, size)
        row, index = expand_ranges(start, count)
        ref_row = [r for r in range(size) for _ in range(count[r])]
        ref_index = [i for s, c in zip(start, count) for i in range(s, s + c)]
        assert row.tolist() == ref_row and index.tolist() == ref_index


@pytest.mark.parametrize("radix", [(50, 6, 6, 6, 6), (2**40, 2**10, 2**10, 2**10, 2**10)])
def test_unique_rows_matches_numpy(radix):
    # The second radix overflows int64: the numpy fallback.
    rng = np.random.default_rng(2)
    z = np.stack([rng.integers(0, min(r, 50), 400) for r in radix], axis=1).astype(np.int64)
    z = np.concatenate([z, z[::3]])
    np.testing.assert_array_equal(unique_rows(z, radix), np.unique(z, axis=0))
    assert unique_rows(z[:0], radix).shape == (0, 5)


def test_join_matches_brute_force():
    sc = make_scenario("random", 12, 4)
    occ = LaneOccurrences.of(sc.paths, len(sc.roadmap.lanes))
    prox = sc.proximity
    nv = len(sc.paths)
    oi, box, oj, same = join_occurrences(occ, prox, nv)
    ref = []
    for i in range(occ.lane.size):
        for b in range(prox.box_ptr[occ.lane[i]], prox.box_ptr[occ.lane[i] + 1]):
            for j in range(occ.lane.size):
                if occ.lane[j] == prox.box_b[b] and occ.vehicle[i] < occ.vehicle[j]:
                    ref.append((i, b, j))
    # Within an (oi, box) the reference walks occurrences in index order, as by_lane does.
    assert list(zip(oi.tolist(), box.tolist(), oj.tolist())) == ref
    np.testing.assert_array_equal(same, occ.lane[oi] == occ.lane[oj])


def _absorbed_reference(pair, sa0, sa1, sb0, sb1, st, h):
    sp, delta, s0, s1, w = st
    eps = 1e-6 + h
    out = np.zeros(pair.size, dtype=bool)
    for r in range(pair.size):
        for k in np.flatnonzero(sp == pair[r]):
            out[r] |= bool(
                sa0[r] >= s0[k] - eps and sa1[r] <= s1[k] + eps
                and sb0[r] >= s0[k] + delta[k] - eps and sb1[r] <= s1[k] + delta[k] + eps
                and sb0[r] - sa1[r] <= delta[k] + w[k] and sb1[r] - sa0[r] >= delta[k] - w[k]
            )
    return out


def test_absorbed_with_several_stretches_per_pair():
    rng = np.random.default_rng(3)
    sp = np.sort(rng.integers(0, 8, 20))  # pairs with 0 to several stretches
    s0 = rng.uniform(0, 50, sp.size)
    s1 = s0 + rng.uniform(1, 20, sp.size)
    delta = rng.uniform(-5, 5, sp.size)
    w = rng.uniform(0.5, 2, sp.size)
    st = (sp, delta, s0, s1, w)
    n = 3000
    pair = rng.integers(0, 10, n)
    sa0 = rng.uniform(0, 70, n)
    sa1 = sa0 + rng.uniform(0, 3, n)
    off = rng.uniform(-6, 6, n)
    sb0 = sa0 + off
    sb1 = sb0 + rng.uniform(0, 3, n)
    got = absorbed_by_stretches(pair, sa0, sa1, sb0, sb1, st, 0.1)
    ref = _absorbed_reference(pair, sa0, sa1, sb0, sb1, st, 0.1)
    np.testing.assert_array_equal(got, ref)
    assert 0 < got.sum() < n
    assert not absorbed_by_stretches(pair, sa0, sa1, sb0, sb1, None, 0.1).any()


# ---- Conflict objects --------------------------------------------------------------------


def test_bulk_conflicts_equal_constructed_ones():
    vehicles = [("a", "b"), ("a", "b"), ("b", "c")]
    segments = [((0, 2), (3, 4)), ((5, 5), (0, 1)), ((1, 1), (2, 9))]
    made = unchecked_conflicts(vehicles, segments) + [unchecked_conflict(vehicles[0], segments[0])]
    ref = [Conflict(v, s) for v, s in zip(vehicles, segments)]
    ref.append(Conflict(vehicles[0], segments[0]))
    for c, r in zip(made, ref):
        assert type(c) is Conflict
        assert c == r and hash(c) == hash(r) and repr(c) == repr(r)
        assert vars(c) == vars(r) and list(vars(c)) == ["vehicles", "segments"]
        assert pickle.loads(pickle.dumps(c)) == r
        with pytest.raises(dataclasses.FrozenInstanceError):
            c.vehicles = ("x", "y")


def test_conflicts_of_rows():
    ids = ["p", "q", "r"]
    z = np.array([[1, 0, 2, 3, 4], [1, 5, 5, 0, 0], [5, 1, 1, 2, 9]], dtype=np.int64)
    got = conflicts_of_rows(z, ids, 3)
    assert got == (Conflict(("p", "q"), ((0, 2), (3, 4))), Conflict(("p", "q"), ((5, 5), (0, 0))),
                   Conflict(("q", "r"), ((1, 1), (2, 9))))
    assert all(type(k) is int for c in got for r in c.segments for k in r)


# ---- Problem validation of conflicts -----------------------------------------------------


def _vehicles():
    return tuple(Vehicle(v, np.ones(4), np.full(4, 0.1), np.ones(4)) for v in ("a", "b", "c"))


def _raw(vehicles, segments):
    """A Conflict that skips normalisation (as built in bulk), so shapes may be wrong."""
    c = object.__new__(Conflict)
    object.__setattr__(c, "vehicles", vehicles)
    object.__setattr__(c, "segments", segments)
    return c


GOOD = Conflict(("a", "b"), ((0, 1), (2, 3)))


@pytest.mark.parametrize("bad, where, words", [
    (_raw(("a", "z"), ((0, 1), (2, 3))), "conflicts[1].vehicles[1]", "unknown"),
    (_raw(("a", "a"), ((0, 1), (2, 3))), "conflicts[1].vehicles", "itself"),
    (_raw(("a", "b", "c"), ((0, 1), (2, 3))), "conflicts[1].segments", "3 [first, last]"),
    (_raw(("a",), ((0, 1),)), "conflicts[1].vehicles", "at least two"),
    (_raw(("a", "b"), ((0, 1),)), "conflicts[1].segments", "2 [first, last]"),
    (_raw(("a", "b"), ((0, 1, 2), (2, 3))), "conflicts[1].segments", "2 [first, last]"),
    (_raw(("a", "b", "a"), ((0, 1), (2, 3), (1, 2))), "conflicts[1].segments[2]", "overlapping"),
    (_raw(("a", "b"), ((2, 1), (2, 3))), "conflicts[1].segments[0]", "reversed"),
    (_raw(("a", "b"), ((0, 1), (2, 4))), "conflicts[1].segments[1]", "out of bounds"),
    (_raw(("a", "b"), ((-1, 1), (2, 3))), "conflicts[1].segments[0]", "out of bounds"),
])
def test_bad_conflicts_are_named(bad, where, words):
    with pytest.raises(ProblemError) as e:
        Problem(_vehicles(), (GOOD, bad, GOOD))
    assert e.value.path == where and words in str(e.value)


def test_first_unpackable_error_wins_as_before():
    # A shape error later in the list is reported before an earlier range error, as the
    # conflict-by-conflict loop always did (ranges are checked once all are read).
    reversed_ = _raw(("a", "b"), ((2, 1), (2, 3)))
    misaligned = (_raw(("a", "b", "c"), ((0, 1), (2, 3))), _raw(("a",), ((0, 1), (2, 3))))
    with pytest.raises(ProblemError) as e:
        Problem(_vehicles(), (reversed_, GOOD) + misaligned)
    assert e.value.path == "conflicts[2].segments"  # three vehicles, two ranges


def test_validated_arrays_and_empty_conflicts():
    cs = (GOOD, Conflict(("c", "a"), ((3, 3), (0, 0))))
    p = Problem(_vehicles(), cs)
    assert p.conflict_vehicles.tolist() == [[0, 1], [2, 0]]
    assert p.conflict_segments.tolist() == [[[0, 1], [2, 3]], [[3, 3], [0, 0]]]
    assert p.conflict_vehicles.dtype == np.array([1]).dtype
    empty = Problem(_vehicles(), ())
    assert empty.conflict_vehicles.shape == (0, 2) and empty.conflict_segments.shape == (0, 2, 2)
