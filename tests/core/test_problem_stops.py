"""The rest nodes of a vehicle (``stops`` in problem/1, ``Vehicle.stop_boundaries``): the
round trip, strict reading with errors that name the field, and the verifier's check."""

import json

import numpy as np
import pytest

import traffic_opt as to
from traffic_opt.errors import ProblemError
from traffic_opt.problem import Problem, Vehicle


def _doc(stops):
    return {
        "format": "traffic_opt.problem/1",
        "vehicles": [
            {
                "id": "agv1",
                "stops": stops,
                "segments": [{"length": 2.0, "v_min": 0.1, "v_max": 1.0} for _ in range(3)],
            }
        ],
    }


def test_round_trip_keeps_the_stops_and_writes_them_only_when_present():
    p = Problem.from_json(json.dumps(_doc([{"boundary": 1}, {"boundary": 2}])))
    v = p.vehicles[0]
    assert v.stop_boundaries.tolist() == [1, 2] and v.stop_boundaries.dtype.kind == "i"
    assert p.stop_slots.tolist() == [1, 2]  # one vehicle: its times start at slot 0
    doc = p.to_json()
    assert doc["vehicles"][0]["stops"] == [{"boundary": 1}, {"boundary": 2}]
    assert Problem.from_json(doc).vehicles[0].stop_boundaries.tolist() == [1, 2]
    assert "stops" not in Problem.from_json(_doc([])).to_json()["vehicles"][0]


def test_stop_slots_index_the_flat_time_arrays():
    """Two vehicles of 3 and 2 segments: times at slots 0-3 and 4-6, so a stop at the
    second vehicle's boundary 1 is slot 5."""
    a = Vehicle("a", [1.0] * 3, [0.1] * 3, [1.0] * 3, stop_boundaries=[2])
    b = Vehicle("b", [1.0] * 2, [0.1] * 2, [1.0] * 2, stop_boundaries=[1])
    p = Problem((a, b))
    assert p.stop_slots.tolist() == [2, 5]
    assert p.stop_segments.tolist() == [2, 4]


@pytest.mark.parametrize(
    ("stops", "path", "reason"),
    [
        ({"boundary": 1}, "vehicles[0].stops", "expected a list, got dict"),
        ([1], "vehicles[0].stops[0]", "expected an object, got int"),
        ([{}], "vehicles[0].stops[0].boundary", "missing field"),
        ([{"boundary": 1.0}], "vehicles[0].stops[0].boundary", "expected an integer, got float"),
        ([{"boundary": True}], "vehicles[0].stops[0].boundary", "expected an integer, got bool"),
        ([{"boundary": 0}], "vehicles[0].stops[0].boundary", "1 <= boundary <= 2"),
        ([{"boundary": 3}], "vehicles[0].stops[0].boundary", "1 <= boundary <= 2"),
        (
            [{"boundary": 2}, {"boundary": 2}],
            "vehicles[0].stops[1].boundary",
            "greater than the previous stop's boundary \\(2\\)",
        ),
        ([{"boundry": 1}], "vehicles[0].stops[0].boundry", "did you mean boundary"),
    ],
)
def test_bad_stops_name_the_field(stops, path, reason):
    with pytest.raises(ProblemError, match=reason) as exc:
        Problem.from_json(_doc(stops))
    assert exc.value.path == path


def test_python_construction_is_checked_too():
    with pytest.raises(ProblemError, match="expected an integer, got float") as exc:
        Vehicle("a", [1.0, 1.0], [0.1] * 2, [1.0] * 2, stop_boundaries=[1.0])
    assert exc.value.path == "vehicles['a'].stops[0].boundary"
    with pytest.raises(ProblemError, match="1 <= boundary <= 1"):
        Vehicle("a", [1.0, 1.0], [0.1] * 2, [1.0] * 2, stop_boundaries=np.array([2]))


def test_the_verifier_names_the_vehicle_and_boundary_of_a_missed_stop():
    """A plan made without the rest node drives through boundary 1 at 1 m/s (paper
    smoother, constant v_max on both segments: v(τ_1) = 1); against the problem with the
    rest node it is a safety violation at τ_1 = 2 s."""
    free = Problem((Vehicle("agv1", [2.0, 2.0], [0.1] * 2, [1.0] * 2),))
    stop = Problem((Vehicle("agv1", [2.0, 2.0], [0.1] * 2, [1.0] * 2, stop_boundaries=[1]),))
    plan = to.plan(free, smoother="paper")
    assert to.verify(free, plan).ok
    report = to.verify(stop, plan)
    assert not report.ok
    (bad,) = [v for v in report.violations if v.kind == "rest_node"]
    assert bad.vehicle == "agv1" and bad.segment == 1
    assert bad.value == pytest.approx(1.0)
    assert "boundary 1 (τ_1 = 2.000000 s)" in bad.message
