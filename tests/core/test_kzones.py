"""Zones with k ≥ 2 occupancies in the data model and in problem/1 (issue 17)."""

from __future__ import annotations

import numpy as np
import pytest

import traffic_opt as to
from tests.kzones import pairwise_expansion, random_zone_problem
from traffic_opt.errors import ProblemError
from traffic_opt.problem import Conflict, Problem, Vehicle


def _vehicles(n=3, segs=6):
    return tuple(
        Vehicle(f"agv{i + 1}", np.ones(segs), np.full(segs, 0.1), np.ones(segs)) for i in range(n)
    )


def _doc(conflicts):
    seg = {"length": 1.0, "v_min": 0.1, "v_max": 1.0}
    return {
        "format": "traffic_opt.problem/1",
        "vehicles": [{"id": f"agv{i + 1}", "segments": [seg] * 6} for i in range(3)],
        "conflicts": conflicts,
    }


def test_issue_example_loads_and_round_trips():
    """The issue's example zone: three occupancies, three pairs (agv1-agv2, agv1-agv7 →
    here agv3, agv2-agv3), in occupancy order."""
    doc = _doc([{"vehicles": ["agv1", "agv2", "agv3"], "segments": [[3, 5], [1, 2], [0, 2]]}])
    p = Problem.from_json(doc)
    assert p.n_zones == 1 and p.n_occupancies == 3 and p.n_conflicts == 3
    assert p.conflict_vehicles.tolist() == [[0, 1], [0, 2], [1, 2]]
    assert p.conflict_segments.tolist() == [[[3, 5], [1, 2]], [[3, 5], [0, 2]], [[1, 2], [0, 2]]]
    assert p.pair_zone.tolist() == [0, 0, 0]
    back = Problem.from_json(p.to_json())
    assert back.conflicts == p.conflicts


def test_a_vehicle_twice_never_excludes_itself():
    """agv1 at [0, 1] and [4, 5], agv2 at [2, 3]: two pairs, both with agv2."""
    p = Problem(_vehicles(), (Conflict(("agv1", "agv2", "agv1"), ((0, 1), (2, 3), (4, 5))),))
    assert p.conflict_vehicles.tolist() == [[0, 1], [1, 0]]
    assert p.pair_occupancies.tolist() == [[0, 1], [1, 2]]


def test_two_vehicle_conflicts_are_unchanged():
    cs = (
        Conflict(("agv1", "agv2"), ((0, 1), (2, 3))),
        Conflict(("agv3", "agv1"), ((3, 3), (0, 0))),
    )
    p = Problem(_vehicles(), cs)
    assert p.n_conflicts == p.n_zones == 2
    assert p.conflict_vehicles.tolist() == [[0, 1], [2, 0]]
    assert p.pair_zone.tolist() == [0, 1]


@pytest.mark.parametrize(
    "conflict, path, words",
    [
        ({"vehicles": ["agv1"], "segments": [[0, 1]]}, "conflicts[0].vehicles", "at least two"),
        (
            {"vehicles": ["agv1", "agv2", "agv3"], "segments": [[0, 1], [2, 3]]},
            "conflicts[0].segments",
            "expected 3 [first, last] ranges",
        ),
        (
            {"vehicles": ["agv1", "agv1", "agv1"], "segments": [[0, 0], [2, 3], [5, 5]]},
            "conflicts[0].vehicles",
            "in conflict with itself",
        ),
        (
            {"vehicles": ["agv1", "agv2", "agv1"], "segments": [[0, 2], [2, 3], [2, 4]]},
            "conflicts[0].segments[2]",
            "overlapping ranges [0, 2] (segments[0]) and [2, 4]",
        ),
        (
            {"vehicles": ["agv1", "agv2", "agv3"], "segments": [[0, 2], [2, 3], [4, 6]]},
            "conflicts[0].segments[2]",
            "out of bounds for vehicle 'agv3' with 6 segments",
        ),
        (
            {"vehicles": ["agv1", "agv2", "agv9"], "segments": [[0, 2], [2, 3], [4, 5]]},
            "conflicts[0].vehicles[2]",
            "unknown vehicle id 'agv9'",
        ),
    ],
)
def test_bad_zones_name_the_field(conflict, path, words):
    with pytest.raises(ProblemError) as e:
        Problem.from_json(_doc([conflict]))
    assert e.value.path == path and words in str(e.value)


def test_expansion_matches_a_hand_written_one():
    """The problem's pair arrays are those of the expansion written from the conflicts."""
    for seed in range(5):
        p = random_zone_problem(seed)
        e = pairwise_expansion(p)
        assert p.conflict_vehicles.tolist() == e.conflict_vehicles.tolist()
        assert p.conflict_segments.tolist() == e.conflict_segments.tolist()
        assert p.n_conflicts == e.n_zones
        assert np.array_equal(e.conflict_time_indices(), p.conflict_time_indices())


def test_plan_order_names_pairs_of_zones():
    p = Problem(_vehicles(), (Conflict(("agv1", "agv2", "agv3"), ((3, 5), (1, 2), (0, 2))),))
    s = to.solve(p, "lp")
    assert s.ok and len(s.order()) == 3


def test_plan_document_of_a_k_zone_round_trips():
    """A plan's order has one entry per pair; a first vehicle outside its pair is named."""
    p = Problem(
        _vehicles(),
        (
            Conflict(("agv1", "agv2", "agv3"), ((3, 5), (1, 2), (1, 3))),
            Conflict(("agv2", "agv3"), ((4, 4), (5, 5))),
        ),
    )
    plan = to.plan(p)
    assert plan.ok
    doc = plan.to_json()
    assert [e["conflict"] for e in doc["order"]] == [0, 1, 2, 3]
    back = to.Plan.from_json(doc, p)
    assert to.verify(p, back).ok
    doc["order"][3]["first"] = "agv1"  # pair 3 is zone 1, agv2 and agv3
    with pytest.raises(ProblemError) as e:
        to.Plan.from_json(doc, p)
    assert e.value.path == "order[3].first"
    assert "not in conflict 3 (a pair of zone 1) (between 'agv2' and 'agv3')" in str(e.value)
