"""Crossing order: the precedence-graph heuristic (paper §II-A), first-come-first-served per
encounter, and the constructive feasible schedule of Theorem 1's proof.

The heuristic builds a DAG whose nodes are vehicles and whose edge i → j means "i crosses
before j". Conflicts are visited in first-come order (earliest free-flow entry into the zone);
an order the graph already implies (a path i ⇝ j) is kept, otherwise the vehicle that reaches
the zone first at full speed goes first (ties: the shorter distance to the zone, then the lower
vehicle index). A vehicle whose zone range starts at segment 0 is already inside the zone and
always goes first. Reachability is kept as a boolean transitive-closure matrix so each query is
O(1) and each new edge O(V²) vectorised.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from .errors import InfeasibleError
from .problem import Problem

__all__ = ["ZoneSequences", "constructive_speeds", "encounters", "fcfs_order",
           "heuristic_order", "vehicle_order_graph", "zone_sequences"]


def heuristic_order(problem: Problem) -> np.ndarray:
    """The crossing order chosen by the precedence-graph heuristic.

    Returns
    -------
    numpy.ndarray
        ``(C,)`` index of the vehicle that crosses first in every conflict.

    Raises
    ------
    InfeasibleError
        If two vehicles both start inside the same zone.

    Notes
    -----
    The "already inside" rule is applied per zone even where it contradicts the graph
    (vehicles standing in each other's zones); such an edge is not added, so the graph stays
    acyclic, but the order is then no longer a vehicle-level DAG and the constructive
    schedule of Theorem 1 does not apply to it (the LP still decides feasibility).
    """
    C = problem.n_conflicts
    V = problem.n_vehicles
    first = np.empty(C, dtype=int)
    if C == 0:
        return first
    veh = problem.conflict_vehicles
    pocc = problem.pair_occupancies
    # Per occupancy first (O), then gathered per pair: the pairs are the zones' squares.
    free = problem.free_flow_times()
    occ_entry = free[problem.occupancy_time_indices()[:, 0]]
    occ_inside = problem.occupancy_segments[:, 0] == 0
    inside = occ_inside[pocc]  # (C, 2)
    both = np.flatnonzero(inside[:, 0] & inside[:, 1])
    if both.size:
        c = int(both[0])
        a, b = (problem.vehicle_ids[i] for i in veh[c])
        raise InfeasibleError(
            f"vehicles {a!r} and {b!r} both start inside zone {problem.pair_zone[c]} "
            f"(conflict {c}); "
            "the initial state is not conflict free",
            vehicles=(a, b),
            conflicts=(c,),
        )
    reach = np.zeros((V, V), dtype=bool)
    is_forced = inside[:, 0] | inside[:, 1]
    forced, rest = np.flatnonzero(is_forced), np.flatnonzero(~is_forced)  # (no setdiff sort)
    # Only the first visit of a vehicle pair can change the graph: ``reach`` only grows and
    # stays acyclic, so once a pair is ordered (by an edge or a path) every later conflict
    # of the same two vehicles is decided by ``reach`` alone, and a forced edge already in
    # place (or refused) is so again. The loop therefore visits each ordered (winner, loser)
    # of the forced conflicts and each vehicle pair of the others once, in first-come order
    # (zones per place have many conflicts per pair: the loop was 1.9 s of 100 jam AGVs).
    fwin = np.where(inside[forced, 0], veh[forced, 0], veh[forced, 1])
    flose = np.where(inside[forced, 0], veh[forced, 1], veh[forced, 0])
    _, firsts = np.unique(fwin.astype(np.int64) * V + flose, return_index=True)
    # The others: per vehicle pair, its conflict of least (earliest free-flow entry, index),
    # by a minimum per pair instead of sorting all C conflicts (same visits, same order).
    lo, hi = np.minimum(veh[rest, 0], veh[rest, 1]), np.maximum(veh[rest, 0], veh[rest, 1])
    pk = lo.astype(np.int64) * V + hi
    em = np.minimum(occ_entry[pocc[rest, 0]], occ_entry[pocc[rest, 1]])
    best = np.full(V * V, np.inf)
    np.minimum.at(best, pk, em)
    tie = np.flatnonzero(em == best[pk])
    pick = np.full(V * V, rest.size)
    np.minimum.at(pick, pk[tie], tie)  # the lowest index among equal entries
    pick = pick[pick < rest.size]
    pick = pick[np.lexsort((pick, em[pick]))]
    visit = np.concatenate((forced[np.sort(firsts)], rest[pick]))
    # Tie-break data, for the visited conflicts only.
    entry = occ_entry[pocc[visit]]  # (visits, 2) free-flow entry into the zone
    dist = np.concatenate(([0.0], problem.length_m.cumsum()))  # distance to the zone
    occ_seg = problem.occupancy_segments[pocc[visit], 0]
    vv = veh[visit]
    seg_start = dist[problem.offsets[vv] + occ_seg] - dist[problem.offsets[vv]]
    inside_v = inside[visit]
    for n, c in enumerate(visit.tolist()):
        a, b = int(veh[c, 0]), int(veh[c, 1])
        if inside_v[n, 0] or inside_v[n, 1]:
            win = a if inside_v[n, 0] else b
            lose = b if win == a else a
            if reach[lose, win]:
                # Two vehicles each standing in the other's zone: the order is forced per
                # zone, and a per-zone order need not be a vehicle DAG to be feasible (the
                # LP decides). Keep the graph acyclic by not adding this edge.
                continue
        elif reach[a, b]:
            win, lose = a, b
        elif reach[b, a]:
            win, lose = b, a
        else:
            key_a = (entry[n, 0], seg_start[n, 0], a)
            key_b = (entry[n, 1], seg_start[n, 1], b)
            win, lose = (a, b) if key_a <= key_b else (b, a)
        if not reach[win, lose]:
            anc = reach[:, win].copy()
            anc[win] = True
            desc = reach[lose].copy()
            desc[lose] = True
            reach[anc] |= desc  # only the ancestors' rows change (|anc| · V, not V²)
    # Forced conflicts: the vehicle inside; the others: the one the graph puts first.
    first[forced] = np.where(inside[forced, 0], veh[forced, 0], veh[forced, 1])
    a, b = veh[rest, 0], veh[rest, 1]
    first[rest] = np.where(reach[a, b], a, b)
    return first


@dataclass(frozen=True)
class ZoneSequences:
    """The crossing order of every zone as a sequence of its occupancies.

    Attributes
    ----------
    occupancies
        ``(O,)`` occupancy indices (into ``problem.occupancy_*``), zone by zone (the zones'
        slices are ``problem.zone_offsets``), each zone's in crossing order; a zone whose
        order is not a sequence keeps its occupancies in the problem's order.
    linear
        ``(Z,)`` whether the pairwise order of the zone is a sequence: a linear order of its
        occupancies in which a vehicle's own occupancies follow its path.
    links
        Pairwise-conflict indices of the consecutive occupancies of different vehicles in
        every linear zone, and of all pairs of every other zone: the rows a fixed-order LP
        needs (the other pairs of a linear zone follow by transitivity).
    """

    occupancies: np.ndarray
    linear: np.ndarray
    links: np.ndarray


def zone_sequences(problem: Problem, order_first: np.ndarray) -> ZoneSequences:
    """The sequence of every zone under a pairwise crossing order (one first vehicle per
    pairwise conflict, as :func:`heuristic_order` returns).

    A pairwise order is a sequence iff the tournament it defines on the zone's occupancies
    (a vehicle's earlier occupancy before its later one) is transitive, i.e. iff the
    numbers of occupancies each one precedes are exactly ``k-1, k-2, …, 0``. Sorting by that
    number gives the sequence in ``O(k log k)`` per zone after the ``O(C)`` count.

    Why consecutive rows suffice: along a sequence, every link between two vehicles is a row
    ``exit + clearance + margin ≤ entry`` and every link within one vehicle holds by its
    path (its occupancies of a zone do not overlap: exit of the earlier ≤ entry of the
    later), and an occupancy's entry precedes its exit; so any two occupancies of different
    vehicles are separated by at least one row's clearance and margin.
    """
    order_first = np.asarray(order_first, dtype=int)
    Z, O = problem.n_zones, problem.n_occupancies
    zone, veh = problem.occupancy_zone, problem.occupancy_vehicle
    pocc = problem.pair_occupancies
    pveh = problem.conflict_vehicles
    if order_first.shape != (problem.n_conflicts,):
        raise ValueError(f"order_first must have shape ({problem.n_conflicts},), "
                         f"got {order_first.shape}")
    side = np.where(pveh[:, 0] == order_first, 0, 1)
    if np.any(pveh[np.arange(side.size), side] != order_first):
        raise ValueError("order_first names a vehicle that is not in the conflict")
    score = np.bincount(pocc[np.arange(side.size), side], minlength=O)
    # A vehicle's own occupancies of a zone: each precedes its later ones (path order).
    o = np.lexsort((problem.occupancy_segments[:, 0], veh, zone))
    key = zone[o] * max(problem.n_vehicles, 1) + veh[o]
    grp = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    size = np.diff(np.r_[grp, O])
    rank = np.arange(O) - np.repeat(grp, size)
    score[o] += np.repeat(size, size) - rank - 1
    seq = np.lexsort((-score, zone))
    off = problem.zone_offsets
    k = np.diff(off)
    expect = k[zone[seq]] - 1 - (np.arange(O) - off[zone[seq]])
    wrong = np.zeros(Z, dtype=bool)
    wrong[zone[seq][score[seq] != expect]] = True
    linear = ~wrong
    seq = np.where(linear[zone], seq, np.arange(O))  # (a non-linear zone keeps its order)
    # Consecutive links between different vehicles, as pairwise-conflict indices.
    a, b = seq[:-1], seq[1:]
    link = (zone[a] == zone[b]) & linear[zone[a]] & (veh[a] != veh[b])
    lo, hi = np.minimum(a[link], b[link]), np.maximum(a[link], b[link])
    pair_key = pocc[:, 0].astype(np.int64) * max(O, 1) + pocc[:, 1]  # ascending by build
    links = np.searchsorted(pair_key, lo.astype(np.int64) * max(O, 1) + hi)
    rest = np.flatnonzero(~linear[problem.pair_zone])
    links = np.sort(np.concatenate((links, rest)))
    for arr in (seq, linear, links):
        arr.setflags(write=False)
    return ZoneSequences(seq, linear, links)


# encounters() per problem (problems are immutable and hash by identity): FCFS and the
# order search both need them, 3 s a call on 2 million pairs (jam, 200 AGVs).
_ENCOUNTERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def encounters(problem: Problem) -> np.ndarray:
    """The *encounter* of every conflict: a label per conflict, shape ``(C,)`` (read-only,
    computed once per problem).

    Zones of one pair of vehicles whose segment ranges overlap or touch on both vehicles form
    one encounter (e.g. the tiles of a shared stretch, or a zone and its dwell-extended
    neighbour): the same vehicle must cross all of them first, or the two would swap places
    within a stretch that neither can leave. Labels are ``0 .. E-1``.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    C = problem.n_conflicts
    if C == 0:
        return np.empty(0, dtype=int)
    known = _ENCOUNTERS.get(problem)
    if known is not None:
        return known
    veh = problem.conflict_vehicles
    seg = problem.conflict_segments
    # Candidate couples within a pair: two zones touch only if their a-ranges do, so with
    # the pair's zones sorted by first a-segment, zone i's candidates are the next zones
    # whose first a-segment is at most its last + 1 (a contiguous run, found by one
    # searchsorted): O(C log C + touching couples), not the square of a pair's zone count
    # (a pair sharing a corridor has one zone per tile).
    pair = (veh[:, 0] * problem.n_vehicles + veh[:, 1]).astype(np.int64)
    big = int(seg[:, 0, 1].max()) + 2  # above every key ps·big + a1 + 1 of a pair
    order = np.argsort(pair * big + seg[:, 0, 0], kind="stable")
    # Everything below reads the sorted copies (contiguous, not C random gathers per test).
    ps = pair[order]
    a0, a1, b0, b1 = seg.reshape(C, 4)[order].T  # one gather of whole rows
    ks = ps * big + a0
    n_cand = np.searchsorted(ks, ps * big + a1 + 1, side="right") - np.arange(C) - 1
    n_cand = np.maximum(n_cand, 0)

    def touch(i, j):
        return ((a0[i] <= a1[j] + 1) & (a0[j] <= a1[i] + 1)
                & (b0[i] <= b1[j] + 1) & (b0[j] <= b1[i] + 1))

    # Couples of sorted neighbours (almost all of them: the tiles along a shared stretch)
    # make runs by a cumulative sum; only the few farther couples need a graph, on runs.
    joined = np.zeros(C, dtype=bool)  # i touches i - 1 (shifted views, no gathers)
    joined[1:] = ((n_cand[:-1] > 0) & (a0[:-1] <= a1[1:] + 1) & (a0[1:] <= a1[:-1] + 1)
                  & (b0[:-1] <= b1[1:] + 1) & (b0[1:] <= b1[:-1] + 1))
    run = np.cumsum(~joined) - 1  # run label per sorted position
    far = np.flatnonzero(n_cand > 1)
    extra = n_cand[far] - 1
    i = np.repeat(far, extra)
    j = i + 2 + (np.arange(i.size) - np.repeat(np.cumsum(extra) - extra, extra))
    keep = touch(i, j)
    i, j = run[i[keep]], run[j[keep]]
    n_runs = int(run[-1]) + 1
    if i.size:
        graph = coo_matrix((np.ones(i.size), (i, j)), shape=(n_runs, n_runs))
        _, comp = connected_components(graph, directed=False)
        run = comp[run]
        n_runs = int(comp.max()) + 1
    label = np.empty(C, dtype=np.int64)
    label[order] = run
    # Labels in order of each encounter's first conflict (as a graph traversal from
    # conflict 0 numbers them).
    first = np.full(n_runs, C, dtype=np.int64)
    np.minimum.at(first, label, np.arange(C))
    rank = np.empty(n_runs, dtype=int)
    rank[np.argsort(first, kind="stable")] = np.arange(n_runs)
    root = rank[label]
    root.setflags(write=False)
    _ENCOUNTERS[problem] = root
    return root


def fcfs_order(problem: Problem) -> np.ndarray:
    """First-come-first-served crossing order, per encounter (see :func:`encounters`).

    In each encounter the vehicle with the earlier free-flow entry goes first, unless the
    other is inside one of its zones (range from segment 0), which then goes first. Unlike
    :func:`heuristic_order`, no vehicle-level graph carries one encounter's order to the
    next encounter of the same two vehicles.
    """
    C = problem.n_conflicts
    if C == 0:
        return np.empty(0, dtype=int)
    veh = problem.conflict_vehicles
    pocc = problem.pair_occupancies
    # Keys per occupancy (O), gathered per pair side; one 1-D minimum per side (a 2-D
    # ``minimum.at`` took seconds on millions of pairs).
    occ_inside = problem.occupancy_segments[:, 0] == 0
    occ_key = np.where(occ_inside,
                       -np.inf, problem.free_flow_times()[problem.occupancy_time_indices()[:, 0]])
    root = encounters(problem)
    E = int(root.max()) + 1
    best = []
    for j in (0, 1):
        b = np.full(E, np.inf)
        np.minimum.at(b, root, occ_key[pocc[:, j]])
        best.append(b[root])
    win = (best[1] < best[0]).astype(int)  # 0: the pair's first vehicle (also on a tie)
    in0, in1 = occ_inside[pocc[:, 0]], occ_inside[pocc[:, 1]]
    win = np.where(in0 != in1, np.where(in0, 0, 1), win)  # one inside: it goes first
    return np.where(win == 0, veh[:, 0], veh[:, 1])


def vehicle_order_graph(problem: Problem, order_first: np.ndarray):
    """The vehicle precedence graph of an order as a :class:`networkx.DiGraph`.

    Edge ``(i, j)`` carries ``conflicts``, the list of zones where i crosses before j.
    """
    import networkx as nx

    g = nx.DiGraph()
    g.add_nodes_from(range(problem.n_vehicles))
    for c, (a, b) in enumerate(problem.conflict_vehicles):
        win = int(order_first[c])
        lose = int(b if win == a else a)
        if g.has_edge(win, lose):
            g.edges[win, lose]["conflicts"].append(c)
        else:
            g.add_edge(win, lose, conflicts=[c])
    return g


def constructive_speeds(problem: Problem, order_first: np.ndarray) -> np.ndarray:
    """The constructive feasible schedule of Theorem 1's proof, as flat speeds.

    Vehicles are scheduled in a topological order of the precedence graph. Each drives at
    v_max except where it must wait for a vehicle before it to leave a zone (plus the
    clearance time); it waits by slowing down on the segments just before the zone entrance,
    latest segments first, down to v_min.

    Raises
    ------
    InfeasibleError
        If the order has a cycle between vehicles, or a vehicle cannot slow down enough
        (the message names the vehicle, the zone, the wait needed and the wait possible).
    """
    import networkx as nx

    g = vehicle_order_graph(problem, order_first)
    try:
        topo = list(nx.topological_sort(g))
    except nx.NetworkXUnfeasible:
        cycle = nx.find_cycle(g)
        ids = problem.vehicle_ids
        text = " → ".join(
            f"{ids[u]!r} before {ids[w]!r} "
            f"(zone {problem.pair_zone[g.edges[u, w]['conflicts'][0]]})"
            for u, w in cycle
        )
        raise InfeasibleError(
            f"precedence cycle: {text}",
            vehicles=[ids[u] for u, _ in cycle],
            conflicts=[g.edges[u, w]["conflicts"][0] for u, w in cycle],
        ) from None
    L = problem.length_m
    x = 1.0 / problem.v_max_mps.copy()
    x_max = 1.0 / problem.v_min_mps
    veh = problem.conflict_vehicles
    seg = problem.conflict_segments
    off = problem.offsets
    rel = problem.release_time_s
    ct = problem.clearance_time_s
    second_side = np.where(veh[:, 0] == order_first, 1, 0) if len(veh) else np.zeros(0, int)
    by_second: dict[int, list[int]] = {}
    for c in range(problem.n_conflicts):
        by_second.setdefault(int(veh[c, second_side[c]]), []).append(c)

    def tau(i: int, k: int) -> float:
        return rel[i] + float(L[off[i] : off[i] + k] @ x[off[i] : off[i] + k])

    for i in topo:
        waits = by_second.get(i, [])
        # Zones in path order, so an earlier wait is already in place for later ones.
        waits.sort(key=lambda c: seg[c, second_side[c], 0])
        for c in waits:
            q = second_side[c]
            p = 1 - q
            j = int(veh[c, p])
            ready = tau(j, int(seg[c, p, 1]) + 1) + ct
            f = int(seg[c, q, 0])
            need = ready - tau(i, f)
            if need <= 0:
                continue
            lo, hi = off[i], off[i] + f
            slack = L[lo:hi] * (x_max[lo:hi] - x[lo:hi])
            if slack.sum() < need * (1 - 1e-12):
                ids = problem.vehicle_ids
                raise InfeasibleError(
                    f"vehicle {ids[i]!r} cannot slow down enough for zone {problem.pair_zone[c]} "
                    f"(after {ids[j]!r}): it must wait {need:.3f} s before segment {f}, "
                    f"but driving at v_min on the segments before it gives at most "
                    f"{slack.sum():.3f} s of waiting",
                    vehicles=(ids[i], ids[j]),
                    conflicts=(c,),
                )
            # Take the wait from the latest segments first (queue at the entrance).
            rev = slack[::-1]
            taken = np.minimum(rev, np.maximum(need - (np.cumsum(rev) - rev), 0.0))[::-1]
            x[lo:hi] += taken / L[lo:hi]
            x[lo:hi] = np.minimum(x[lo:hi], x_max[lo:hi])
    return 1.0 / x
