"""Random problems with zones of k ≥ 2 occupancies, and their pairwise expansion (shared by
the k-zone tests of core, verification and formulations)."""

from __future__ import annotations

import itertools

import numpy as np

from traffic_opt.problem import Conflict, Problem, Vehicle


def random_zone_problem(
    seed: int,
    *,
    n_vehicles: int = 4,
    n_segments: int = 8,
    n_zones: int = 3,
    k_range: tuple[int, int] = (3, 5),
    repeat: bool = True,
    clearance_time_s: float = 0.3,
) -> Problem:
    """Vehicles with random segments (slow ``v_min``, so that waiting is mostly possible)
    and ``n_zones`` zones of ``k`` occupancies each (a vehicle may occur twice, on disjoint
    ranges, when ``repeat``); no range starts at segment 0 (nobody is inside a zone)."""
    rng = np.random.default_rng(seed)
    vehicles = []
    for i in range(n_vehicles):
        n = n_segments
        vehicles.append(
            Vehicle(
                f"v{i}",
                rng.uniform(1.0, 3.0, n),
                rng.uniform(0.05, 0.15, n),
                rng.uniform(1.0, 2.0, n),
                release_time_s=rng.uniform(0, 3),
            )
        )
    conflicts = []
    for _ in range(n_zones):
        k = int(rng.integers(k_range[0], k_range[1] + 1))
        while True:
            who = rng.choice(n_vehicles, size=k, replace=repeat)
            counts = np.bincount(who, minlength=n_vehicles)
            if np.count_nonzero(counts) >= 2 and counts.max() <= 2:
                break
        occ = []
        for i in np.flatnonzero(counts):
            # m disjoint ranges in segments 1 .. n-1: one inside each of m blocks.
            m = int(counts[i])
            edges = np.linspace(1, n_segments, m + 1).astype(int)
            for lo, hi in itertools.pairwise(edges):
                first = int(rng.integers(lo, hi))
                last = int(rng.integers(first, hi))
                occ.append((f"v{i}", (first, last)))
        rng.shuffle(occ)
        conflicts.append(Conflict(tuple(v for v, _ in occ), tuple(r for _, r in occ)))
    return Problem(tuple(vehicles), tuple(conflicts), clearance_time_s)


def pairwise_expansion(problem: Problem) -> Problem:
    """The same problem with every zone replaced by one two-vehicle conflict per pair of its
    occupancies of different vehicles (written from ``problem.conflicts`` alone)."""
    pairs = []
    for c in problem.conflicts:
        occ = list(zip(c.vehicles, c.segments))
        for i in range(len(occ)):
            for j in range(i + 1, len(occ)):
                if occ[i][0] != occ[j][0]:
                    pairs.append(Conflict((occ[i][0], occ[j][0]), (occ[i][1], occ[j][1])))
    return Problem(problem.vehicles, tuple(pairs), problem.clearance_time_s, problem.geometry)
