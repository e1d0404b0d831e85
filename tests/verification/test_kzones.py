"""The verifier's sorted-interval check of zones with k ≥ 3 occupancies against a pairwise
check written here from the problem's conflicts alone (issue 17)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.kzones import random_zone_problem
from traffic_opt.problem import Conflict, Problem, Vehicle
from traffic_opt.verification.schedule import check_zones, vehicle_times


def _pairwise(problem, speed):
    """Zones with an overlap and the smallest pairwise gap minus the clearance, by brute
    force over every two occupancies of different vehicles."""
    times = {}
    k = 0
    for v in problem.vehicles:
        sp = speed[k : k + v.n_segments]
        k += v.n_segments
        times[v.id] = v.release_time_s + np.concatenate(([0.0], np.cumsum(v.length_m / sp)))
    bad, gaps = set(), []
    ct = problem.clearance_time_s
    for z, c in enumerate(problem.conflicts):
        occ = [
            (vid, times[vid][f], times[vid][last + 1])
            for vid, (f, last) in zip(c.vehicles, c.segments)
        ]
        for i in range(len(occ)):
            for j in range(i + 1, len(occ)):
                (vi, ei, xi), (vj, ej, xj) = occ[i], occ[j]
                if vi == vj:
                    continue
                gap = max(ej - xi, ei - xj)
                gaps.append(gap - ct)
                if gap < ct - 1e-9:
                    bad.add(z)
    return bad, min(gaps)


@pytest.mark.parametrize("seed", range(40))
def test_sorted_check_agrees_with_pairwise(seed):
    rng = np.random.default_rng(1000 + seed)
    p = random_zone_problem(seed, n_vehicles=5, n_zones=4, k_range=(2, 6))
    # Spread the vehicles out a little on some seeds so that valid zones occur too.
    speed = rng.uniform(p.v_min_mps, p.v_max_mps)
    out, checks, figures = [], [], {}
    check_zones(p, vehicle_times(p, speed), None, out, checks, figures)
    bad, min_gap = _pairwise(p, speed)
    assert {v.conflict for v in out if v.kind == "overlap"} == bad
    if not bad:
        assert figures["min_zone_gap_s"] == pytest.approx(min_gap, abs=1e-12)


def test_valid_sequence_in_a_corridor():
    """Three vehicles through one zone (segment 1 of 3, each 1 m at 1 m/s), released 2 s
    apart: intervals [1, 2], [3, 4], [5, 6]; gaps 1 s ≥ clearance 0.5 s. With releases
    1 s apart the intervals touch ([1, 2], [2, 3]): overlaps with the clearance."""

    def problem(dt):
        vs = tuple(
            Vehicle(f"a{i}", np.ones(3), np.full(3, 0.1), np.ones(3), release_time_s=dt * i)
            for i in range(3)
        )
        return Problem(vs, (Conflict(("a0", "a1", "a2"), ((1, 1),) * 3),), 0.5)

    for dt, n_bad in ((2.0, 0), (1.0, 1)):
        p = problem(dt)
        out, checks, figures = [], [], {}
        check_zones(p, vehicle_times(p, np.ones(9)), None, out, checks, figures)
        assert len(out) == n_bad
        if not n_bad:
            assert figures["min_zone_gap_s"] == pytest.approx(0.5)


def test_a_returning_vehicle_does_not_exclude_itself():
    """a0 passes the zone at segments 1 and 3 (intervals [1, 2] and [3, 4] at 1 m/s); a1,
    released at 6 s, at segment 1 ([7, 8]). Clearance 2 s: a0's two visits are 1 s apart,
    which is fine (itself); a1 enters 3 s after a0's second exit."""
    vs = (
        Vehicle("a0", np.ones(5), np.full(5, 0.1), np.ones(5)),
        Vehicle("a1", np.ones(5), np.full(5, 0.1), np.ones(5), release_time_s=6.0),
    )
    p = Problem(vs, (Conflict(("a0", "a1", "a0"), ((1, 1), (1, 1), (3, 3))),), 2.0)
    out, checks, figures = [], [], {}
    check_zones(p, vehicle_times(p, np.ones(10)), None, out, checks, figures)
    assert out == [] and figures["min_zone_gap_s"] == pytest.approx(1.0)


def test_the_vehicle_inside_must_cross_first():
    """a0 is inside (range from 0), a1 and a2 enter after 1 s and 3 s; a0 at 0.2 m/s on its
    first 1-m segment leaves at 5 s, so a1 (interval [1, 2]) crosses before it."""
    vs = tuple(
        Vehicle(f"a{i}", np.ones(3), np.full(3, 0.1), np.ones(3), release_time_s=float(i))
        for i in range(3)
    )
    p = Problem(vs, (Conflict(("a0", "a1", "a2"), ((0, 0), (1, 1), (1, 1))),), 0.0)
    speed = np.ones(9)
    speed[0] = 0.2
    out, checks, figures = [], [], {}
    check_zones(p, vehicle_times(p, speed), None, out, checks, figures)
    assert [v.kind for v in out] == ["overlap"]
    assert "'a0' occupies [0.000000, 5.000000]" in out[0].message


@pytest.mark.parametrize("seed", range(12))
def test_agrees_on_solved_and_perturbed_schedules(seed):
    """Near the boundary: the LP's schedule (zones separated by the clearance plus 1e-6 s)
    and the same with one segment of one vehicle 3 % slower or faster."""
    import traffic_opt as to

    p = random_zone_problem(seed, n_vehicles=4, n_zones=3, k_range=(3, 5))
    try:
        s = to.solve(p, "lp", ordering="heuristic", kinematic=False, fallback=False)
    except to.InfeasibleError as e:
        pytest.skip(f"no schedule for the heuristic's order: {e}")
    rng = np.random.default_rng(seed)
    for factor in (1.0, 0.97, 1.03):
        speed = s.speed_mps.copy()
        k = int(rng.integers(p.n_segments))
        speed[k] = np.clip(speed[k] * factor, p.v_min_mps[k], p.v_max_mps[k])
        out, checks, figures = [], [], {}
        check_zones(p, vehicle_times(p, speed), None, out, checks, figures)
        bad, min_gap = _pairwise(p, speed)
        assert {v.conflict for v in out if v.kind == "overlap"} == bad
        if factor == 1.0:
            assert not bad
        if not bad:
            assert figures["min_zone_gap_s"] == pytest.approx(min_gap, abs=1e-12)
