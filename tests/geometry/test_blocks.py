"""Blocks as one k-vehicle zone (``follow_zones="place"``) and as pairs (``"pair"``, the TMS).

Three parallel roads 10 m apart (never near each other): road i runs a_i (0, 10 i) → b_i
(5, 10 i) → c_i (10, 10 i), and the lanes b_i → c_i form one block. Vehicle i drives a_i →
c_i in two segments of 5 m at v_max = 1 m/s, without drivability limits.
"""

import numpy as np
import pytest

import traffic_opt
from traffic_opt.errors import InfeasibleError
from traffic_opt.geometry import Roadmap, Scenario, find_conflicts


def _map():
    nodes, lanes = [], []
    for i in range(3):
        for name, x in (("a", 0), ("b", 5), ("c", 10)):
            nodes.append({"id": f"{name}{i}", "x": x, "y": 10 * i, "theta": 0})
        lanes += [
            {"id": f"ab{i}", "from": f"a{i}", "to": f"b{i}"},
            {"id": f"bc{i}", "from": f"b{i}", "to": f"c{i}"},
        ]
    return Roadmap.from_json(
        {
            "format": "traffic_opt.map/1",
            "nodes": nodes,
            "lanes": lanes,
            "blocks": {"B": ["bc0", "bc1", "bc2"]},
        }
    )


def _scenario(starts=("a0", "a1", "a2")):
    return Scenario(
        _map(),
        tuple((f"v{i}", s, f"c{i}") for i, s in enumerate(starts)),
        segment_length_m=5.0,
        v_max_mps=1.0,
        a_max_mps2=None,
        j_max_mps3=None,
    )


def test_a_block_is_one_zone_of_every_vehicle_that_uses_it():
    """One zone, three occupancies of segment 1 (the block lane). One vehicle at a time in
    it: free flow puts each inside during [5, 10] s, so the second enters at 10 s and the
    third at 15 s; the arrivals are 10, 15, 20 s, mean 15 s, whatever the order."""
    sc = _scenario()
    problem = sc.to_problem()
    assert len(problem.conflicts) == 1
    (zone,) = problem.conflicts
    assert zone.vehicles == ("v0", "v1", "v2") and zone.segments == ((1, 1),) * 3
    plan = traffic_opt.plan(problem)
    assert traffic_opt.verify(problem, plan).ok
    arrivals = sorted(plan.schedule.vehicle_times(i)[-1] for i in range(3))
    np.testing.assert_allclose(arrivals, [10.0, 15.0, 20.0], atol=1e-4)
    # pairwise, as the TMS asks for them: the same place as three two-vehicle zones
    zones = find_conflicts(sc.paths, sc.ids, sc.proximity, sc.roadmap, follow_zones="pair")
    assert sorted((c.vehicles, c.segments) for c in zones) == [
        (("v0", "v1"), ((1, 1), (1, 1))),
        (("v0", "v2"), ((1, 1), (1, 1))),
        (("v1", "v2"), ((1, 1), (1, 1))),
    ]


def test_two_vehicles_starting_inside_one_block_are_refused_naming_it():
    with pytest.raises(InfeasibleError, match="'v0' and 'v1' both start inside block 'B'"):
        _scenario(starts=("b0", "b1", "a2")).to_problem()
