"""random_tasks checks each new vehicle against the nearby kept ones (issue 17).

The acceptance rule is the one before that change (the same cheap checks, and the conflict
detection's verdict on the vehicles' zones), only applied when a vehicle is drawn instead of
to the whole set once it is complete. Where the old draw's final check never rejected a
vehicle, the tasks are therefore the same draws, in the same order: the expected tuples
below were written by ``random_tasks`` before the change (commit 124ddcc). Elsewhere the
draw must still be well formed: the whole set's conflict detection accepts it.
"""

from __future__ import annotations

import pytest

from traffic_opt.geometry import random_tasks

OLD_12_4 = [
    ("a6.2", "g3"),
    ("a2.2", "a5.2"),
    ("a5.3", "a7.2"),
    ("a5.0", "a2.0"),
    ("a0.2", "g1"),
    ("a7.1", "g4"),
    ("g2", "a3.2"),
    ("a1.2", "a5.1"),
    ("a4.2", "a4.3"),
    ("a1.3", "a3.0"),
    ("a2.1", "g5"),
    ("a7.3", "a6.3"),
]
OLD_30_2 = [
    ("a8.0", "a26.0"),
    ("a9.1", "a13.0"),
    ("a2.3", "a14.0"),
    ("a18.3", "a25.2"),
    ("g4", "a5.3"),
    ("a17.2", "a1.2"),
    ("a20.2", "a6.1"),
    ("a23.1", "a13.2"),
    ("a29.3", "a20.3"),
    ("a6.3", "a19.3"),
    ("g0", "a27.1"),
    ("a12.1", "a11.3"),
    ("a18.0", "a16.0"),
    ("a27.3", "a27.2"),
    ("g2", "a10.0"),
    ("a7.0", "a28.3"),
    ("a17.3", "a21.3"),
    ("a15.0", "a3.1"),
    ("a15.2", "a26.3"),
    ("a18.2", "a16.1"),
    ("a13.3", "a6.2"),
    ("g1", "a24.2"),
    ("a11.1", "a12.2"),
    ("a5.2", "a24.3"),
    ("a3.2", "a4.3"),
    ("a19.1", "a19.2"),
    ("a3.0", "a17.1"),
    ("a0.1", "a2.2"),
    ("a8.3", "a21.1"),
    ("a0.0", "a18.1"),
]


@pytest.mark.parametrize(
    ("n", "seed", "params", "old"),
    [
        (12, 4, {"n_aisles": 8}, OLD_12_4),
        (30, 2, {}, OLD_30_2),
    ],
)
def test_same_draws_as_before_where_the_final_check_never_rejected(n, seed, params, old):
    sc = random_tasks(n, seed, **params)
    assert [(s, g) for _, s, g in sc.vehicles] == old


def test_a_draw_the_old_final_check_rejected_is_well_formed():
    """Seed 0 with 30 vehicles: the old final check dropped a vehicle that started in a
    zone with another (agv10, agv24) and drew again; now such a draw is refused at once."""
    sc = random_tasks(30, 0)
    p = sc.to_problem()  # raises InfeasibleError if two vehicles start in one zone
    assert p.n_vehicles == 30
    ends = [s for _, s, _ in sc.vehicles] + [g for _, _, g in sc.vehicles]
    assert len(set(ends)) == 60
