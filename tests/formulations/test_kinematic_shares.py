"""The ratio rows' share of a_max (``ratio_share``, per vehicle, and ``rigid_share`` at the
rigid boundaries), with the expected rows derived by hand."""

from __future__ import annotations

import numpy as np
import pytest

import traffic_opt as to
from formulations.kinematic_rows import (
    MIN_JERK_ACCEL_SHARE,
    kinematic_constraints,
    rigid_boundaries,
    speed_ratio,
    zone_entry_mask,
)
from traffic_opt import Conflict, Problem, Vehicle


def test_speed_ratio_at_the_whole_a_max():
    # ρ = 1 / sqrt(1 − 2 a ℓ / v²): a = 1, ℓ = 1, v = 1.5 gives 1 / sqrt(1/9) = 3
    assert speed_ratio(1.0, np.array([1.5]), np.array([1.0]), 1.0)[0] == pytest.approx(3.0)
    s = MIN_JERK_ACCEL_SHARE  # 4 / (10 / √3) ≈ 0.6928
    expected = 1.0 / np.sqrt(1.0 - 2.0 * s / 2.25)
    assert speed_ratio(1.0, np.array([1.5]), np.array([1.0]))[0] == pytest.approx(expected)


def _line(n=3, vehicles=("a",), conflicts=()) -> Problem:
    vs = tuple(
        Vehicle(v, np.ones(n), np.full(n, 0.05), np.full(n, 1.5), a_max_mps2=1.0) for v in vehicles
    )
    return Problem(vs, conflicts)


def _rows(a, b):
    return sorted(tuple(r) for r in np.round(a.toarray(), 12).tolist()), b.tolist()


def test_ratio_rows_with_the_whole_a_max():
    # three unit segments: x_k − 3 x_{k+1} ≤ 0 and x_{k+1} − 3 x_k ≤ 0 at boundaries 1, 2
    a, b = kinematic_constraints(_line(), parts=("ratio",), ratio_share=1.0)
    rows, rhs = _rows(a, b)
    assert rows == sorted([(1, -3, 0), (0, 1, -3), (-3, 1, 0), (0, -3, 1)])
    assert rhs == [0.0] * 4


def test_ratio_share_per_vehicle():
    p = _line(2, ("a", "b"))
    a, _ = kinematic_constraints(p, parts=("ratio",), ratio_share=(1.0, MIN_JERK_ACCEL_SHARE))
    rho_b = 1.0 / np.sqrt(1.0 - 2.0 * MIN_JERK_ACCEL_SHARE / 2.25)
    d = a.toarray()
    assert sorted(np.round(-d[:, :2].min(axis=1)[:2], 9)) == [3.0, 3.0]  # vehicle a's rows
    np.testing.assert_allclose(-d[2:, 2:].min(axis=1), [rho_b, rho_b])  # vehicle b's


def _zones() -> Problem:
    # a and b (6 segments each) share zone 1 on segment 1 and zone 2 on segments 4–5
    return _line(
        6,
        ("a", "b"),
        (Conflict(("a", "b"), ((1, 1), (1, 1))), Conflict(("a", "b"), ((4, 5), (4, 5)))),
    )


def test_zone_entries_and_rigid_boundaries_by_hand():
    p = _zones()
    # a's kept entries: 0 (path start), 1 and 2 (zone 1), 4 (zone 2); its exit 6 is the end
    z = zone_entry_mask(p)
    assert np.flatnonzero(z[:6]).tolist() == [0, 1, 2, 4]
    # rigid: a zone boundary next to another kept one: 1 (0 and 2), 2 (1); 4 is not (3 and 5
    # are free); 0 is a path start
    assert np.flatnonzero(rigid_boundaries(p)[:6]).tolist() == [0, 1, 2]


def test_rigid_share_replaces_the_share_at_rigid_boundaries():
    p = _zones()
    a, _ = kinematic_constraints(
        p, parts=("ratio",), ratio_share=1.0, rigid_share=MIN_JERK_ACCEL_SHARE
    )
    d = a.toarray()[:, :6]  # vehicle a's columns
    rho = 1.0 / np.sqrt(1.0 - 2.0 * MIN_JERK_ACCEL_SHARE / 2.25)
    for k in range(5):  # the two rows at the boundary between segments k and k + 1
        at = np.flatnonzero((d[:, k] != 0) & (d[:, k + 1] != 0))
        assert at.size == 2
        want = rho if k + 1 in (1, 2) else 3.0
        np.testing.assert_allclose(-d[at][:, [k, k + 1]].min(axis=1), [want, want])


def test_lp_takes_the_shares():
    p = _zones()
    s = to.solve(p, "lp", ordering="heuristic", ratio_share=1.0)
    v = s.speed_mps
    # the rows hold: consecutive speeds within the ratio 3 (a, b)
    same = np.flatnonzero(p.segment_vehicle[1:] == p.segment_vehicle[:-1])
    assert np.all(np.maximum(v[same] / v[same + 1], v[same + 1] / v[same]) <= 3 + 1e-9)


@pytest.mark.parametrize("share", [1.0, 0.5])
def test_ends_share_by_hand(share):
    # one vehicle from rest, four unit segments, v_max high enough that only a binds:
    # reaching the end of segment k takes at least sqrt(2 (k + 1) / a) with a = share·a_max,
    # and from the entry of segment k the stop at the goal 4 − k away sqrt(2 (4 − k) / a)
    n = 4
    p = Problem((Vehicle("a", np.ones(n), np.full(n, 0.05), np.full(n, 10.0), a_max_mps2=1.0),))
    a, b = kinematic_constraints(p, parts=("ends",), ends_share=share)
    d = a.toarray()
    start = [-np.sqrt(2.0 * (k + 1) / share) for k in range(n)]
    end = [-np.sqrt(2.0 * (n - k) / share) for k in range(n)]
    np.testing.assert_allclose(sorted(b), sorted(start + end))
    for row, rhs in zip(d, b):  # every row is −Σ ℓ_j x_j over a run from a path end
        assert set(np.round(row, 12)) <= {0.0, -1.0}
        run = np.flatnonzero(row)
        assert np.all(np.diff(run) == 1) and (run[0] == 0 or run[-1] == n - 1)
        # its distance is the run's length (unit segments): from rest or to rest
        assert rhs == pytest.approx(-np.sqrt(2.0 * run.size / share))


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("ratio_share", -1.0),
        ("ratio_share", 1.5),
        ("rigid_share", 0.0),
        ("ends_share", (1.0, 1.0, 1.0)),
        ("ends_share", "x"),
    ],
)
def test_bad_shares_name_the_option(option, value):
    p = _line(3, ("a", "b"))
    with pytest.raises(to.ProblemError, match=option) as err:
        to.solve(p, "lp", **{option: value})
    assert err.value.path == option
