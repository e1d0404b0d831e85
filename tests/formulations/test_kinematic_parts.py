"""``kinematic_constraints(parts=...)``: each row family alone, derived by hand (issue 21's
``benchmarks.drivability --decompose`` measures what each costs)."""

from __future__ import annotations

import numpy as np
import pytest

from formulations.kinematic_rows import (
    KINEMATIC_PARTS,
    MIN_JERK_ACCEL_SHARE,
    kinematic_constraints,
)
from traffic_opt.problem import Problem, Vehicle


def _three_metres():
    """One vehicle, three 1 m segments at v_max = 1.5 m/s, a_max = 1 m/s², no jerk limit."""
    v = Vehicle("a", np.ones(3), np.full(3, 0.05), np.full(3, 1.5), a_max_mps2=1.0)
    return Problem((v,))


def test_ratio_rows_alone_are_the_four_hand_ratios():
    # ρ = 1/sqrt(1 − 2 a ℓ / v_max²), a = share·a_max, ℓ = 1, v_max = 1.5; rows
    # x_k − ρ x_{k+1} ≤ 0 and x_{k+1} − ρ x_k ≤ 0 on the two boundaries
    rho = 1 / np.sqrt(1 - 2 * MIN_JERK_ACCEL_SHARE / 2.25)
    a, b = kinematic_constraints(_three_metres(), parts=("ratio",))
    want = {(1.0, -rho, 0.0), (-rho, 1.0, 0.0), (0.0, 1.0, -rho), (0.0, -rho, 1.0)}
    got = {tuple(np.round(r, 12)) for r in a.toarray()}
    assert got == {tuple(np.round(w, 12)) for w in want}
    assert np.all(b == 0)


def test_notch_row_alone_is_the_hand_depth():
    # c = a ℓ / (4 v²) = 1/9; r₁ = (1 − sqrt(1 − 4c)) / (2c); row 2 x_1 − r₁ (x_0 + x_2) ≤ 0
    c = 1 / 9
    r1 = (1 - np.sqrt(1 - 4 * c)) / (2 * c)
    a, b = kinematic_constraints(_three_metres(), parts=("notch",))
    np.testing.assert_allclose(a.toarray(), [[-r1, 2.0, -r1]], rtol=1e-12)
    np.testing.assert_array_equal(b, [0.0])


def test_parts_together_are_the_default_and_unknown_parts_fail():
    p = _three_metres()
    a, _ = kinematic_constraints(p)
    pieces = [kinematic_constraints(p, parts=(name,)) for name in KINEMATIC_PARTS]
    assert a.shape[0] == sum(x.shape[0] for x, _ in pieces)
    ends, _ = kinematic_constraints(p, parts=("ends",))
    # from rest to the end of segment 0 and from segment 2 to rest at share·a_max: both
    # bind beyond v_max (1 m needs 1.70 s from rest against 0.67 s at 1.5 m/s)
    assert ends.shape[0] >= 2
    with pytest.raises(ValueError, match="parts"):
        kinematic_constraints(p, parts=("ratios",))
