"""The heuristic and the encounters on zones per place (issue 17) against plain references.

``heuristic_order`` visits each vehicle pair once and ``encounters`` compares a zone only
with the zones of its pair whose ranges can touch; the references below are the
straightforward versions (every conflict visited in first-come order, every couple of
zones of a pair compared), written from the definitions in the docstrings.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.kzones import random_zone_problem
from traffic_opt.geometry import random_tasks, warehouse_jam
from traffic_opt.precedence import encounters, fcfs_order, heuristic_order


def heuristic_reference(p) -> np.ndarray:
    """Conflicts with a vehicle inside first (that vehicle wins; its edge is added unless
    it would close a cycle), then the others by earliest free-flow entry: the graph's order
    if it has one, else the earlier entry (ties: distance to the zone, then index)."""
    veh, seg = p.conflict_vehicles, p.conflict_segments
    free = p.free_flow_times()
    tidx = p.conflict_time_indices()
    entry = free[tidx[:, :, 0]]
    dist = np.concatenate(([0.0], p.length_m.cumsum()))
    start = dist[p.offsets[veh] + seg[:, :, 0]] - dist[p.offsets[veh]]
    inside = seg[:, :, 0] == 0
    V = p.n_vehicles
    reach = np.eye(V, dtype=bool)
    first = np.empty(p.n_conflicts, dtype=int)
    forced = [c for c in range(p.n_conflicts) if inside[c].any()]
    rest = sorted(set(range(p.n_conflicts)) - set(forced), key=lambda c: (entry[c].min(), c))
    for c in forced + rest:
        a, b = int(veh[c, 0]), int(veh[c, 1])
        if inside[c].any():
            win, lose = (a, b) if inside[c, 0] else (b, a)
            first[c] = win
            if reach[lose, win]:
                continue
        elif reach[a, b] or reach[b, a]:
            win, lose = (a, b) if reach[a, b] else (b, a)
        else:
            win, lose = (
                (a, b) if (entry[c, 0], start[c, 0], a) <= (entry[c, 1], start[c, 1], b) else (b, a)
            )
        first[c] = win
        reach |= np.outer(reach[:, win], reach[lose])  # transitive closure of the new edge
    return first


def same_partition(x, y) -> bool:
    pairs = set(zip(x.tolist(), y.tolist()))
    return len(pairs) == len(set(x.tolist())) == len(set(y.tolist()))


def encounters_reference(p) -> np.ndarray:
    """Union-find over every couple of zones of a pair that overlap or touch on both."""
    veh, seg = p.conflict_vehicles, p.conflict_segments
    parent = list(range(p.n_conflicts))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    by_pair: dict = {}
    for c in range(p.n_conflicts):
        by_pair.setdefault(tuple(veh[c]), []).append(c)
    for cs in by_pair.values():
        for i in cs:
            for j in cs:
                if i < j and all(
                    seg[i, s, 0] <= seg[j, s, 1] + 1 and seg[j, s, 0] <= seg[i, s, 1] + 1
                    for s in (0, 1)
                ):
                    parent[find(i)] = find(j)
    return np.array([find(i) for i in range(p.n_conflicts)])


PROBLEMS = {
    "jam8": lambda: warehouse_jam(8, n_aisles=8, n_gates=1).to_problem(),
    "random10": lambda: random_tasks(10, 1, n_aisles=8).to_problem(),
    "kzones": lambda: random_zone_problem(4, n_vehicles=6, n_zones=8),
}


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_heuristic_and_encounters_match_the_references(name):
    p = PROBLEMS[name]()
    assert p.n_conflicts > 0
    np.testing.assert_array_equal(heuristic_order(p), heuristic_reference(p))
    enc = encounters(p)
    assert same_partition(enc, encounters_reference(p))
    # fcfs: per encounter, the earliest free-flow entry (or the vehicle inside) goes first
    f = fcfs_order(p)
    assert f.shape == (p.n_conflicts,)
    veh = p.conflict_vehicles
    assert np.all((f == veh[:, 0]) | (f == veh[:, 1]))


def fcfs_reference(p, enc) -> np.ndarray:
    """Per encounter, the side whose earliest free-flow entry over the encounter is the
    earlier (a tie: the pair's first vehicle); a vehicle inside the zone (range from
    segment 0), when only one is, goes first regardless."""
    veh, seg = p.conflict_vehicles, p.conflict_segments
    entry = p.free_flow_times()[p.conflict_time_indices()[:, :, 0]]
    inside = seg[:, :, 0] == 0
    best: dict = {}
    for c in range(p.n_conflicts):
        for s in (0, 1):
            key = -np.inf if inside[c, s] else entry[c, s]
            e = (int(enc[c]), s)
            best[e] = min(best.get(e, np.inf), key)
    out = np.empty(p.n_conflicts, dtype=int)
    for c in range(p.n_conflicts):
        if inside[c, 0] != inside[c, 1]:
            side = 0 if inside[c, 0] else 1
        else:
            side = 1 if best[(int(enc[c]), 1)] < best[(int(enc[c]), 0)] else 0
        out[c] = veh[c, side]
    return out


@pytest.mark.parametrize("seed", range(8))
def test_encounters_and_fcfs_on_multi_vehicle_zones(seed):
    """Random problems with zones of 3–6 occupancies (tests.kzones): the encounters are
    the reference's partition, labelled in order of each encounter's first conflict, and
    FCFS is the per-encounter rule evaluated conflict by conflict."""
    p = random_zone_problem(seed, n_vehicles=6, n_segments=24, n_zones=10, k_range=(3, 6))
    enc = encounters(p)
    assert same_partition(enc, encounters_reference(p))
    _, first = np.unique(enc, return_index=True)
    assert np.all(np.diff(first) > 0)  # label e's first conflict precedes label e+1's
    np.testing.assert_array_equal(fcfs_order(p), fcfs_reference(p, enc))
