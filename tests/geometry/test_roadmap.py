"""Roadmap: clothoid lanes, limits, JSON format and its validation."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from scipy.integrate import quad

from traffic_opt.errors import ProblemError
from traffic_opt.geometry import Lane, Node, Roadmap, build_warehouse, load_roadmap
from traffic_opt.geometry.roadmap import roadmap_from_spec

RNG = np.random.default_rng(7)
POSE_PAIRS = [
    ((0.0, 0.0, 0.0), (10.0, 0.0, 0.0)),  # straight
    ((0.0, 0.0, 0.0), (4.0, 4.0, math.pi / 2)),  # quarter circle
    ((1.0, -2.0, 0.3), (6.0, 3.0, 1.9)),
    ((-3.0, 2.0, -2.5), (2.0, -1.0, 0.4)),
    *[(tuple(RNG.uniform(-5, 5, 2)) + (RNG.uniform(-3, 3),),
       tuple(RNG.uniform(-5, 5, 2)) + (RNG.uniform(-3, 3),)) for _ in range(4)],
]


def _integrate_piece(x0, y0, th0, k0, dk, length):
    """End point of a clothoid piece by quadrature of its heading θ(s) = θ0 + κ0 s + dκ s²/2."""
    def theta(s):
        return th0 + k0 * s + 0.5 * dk * s * s

    x = x0 + quad(lambda s: math.cos(theta(s)), 0, length, epsabs=1e-13, epsrel=1e-13,
                  limit=200)[0]
    y = y0 + quad(lambda s: math.sin(theta(s)), 0, length, epsabs=1e-13, epsrel=1e-13,
                  limit=200)[0]
    return x, y, theta(length)


@pytest.mark.parametrize("shape", ["g1", "g2"])
@pytest.mark.parametrize(("pa", "pb"), POSE_PAIRS)
def test_lane_hits_end_poses_and_integrates_to_its_length(shape, pa, pb):
    a, b = Node("a", *pa), Node("b", *pb)
    try:
        lane = Lane.between("l", a, b, shape)
    except ProblemError:
        pytest.skip("no clothoid of this shape for this pose pair")
    x, y, th, _ = lane.evaluate([0.0, lane.length_m])
    assert abs(x[0] - a.x_m) < 1e-9 and abs(y[0] - a.y_m) < 1e-9
    assert abs(x[1] - b.x_m) < 1e-9 and abs(y[1] - b.y_m) < 1e-9
    assert abs((th[1] - b.theta_rad + math.pi) % (2 * math.pi) - math.pi) < 1e-9
    # Quadrature of the heading over the stated lengths lands on the end pose, piece by
    # piece, and the pieces join: the lengths are right.
    px, py, _pth = a.x_m, a.y_m, a.theta_rad
    for x0, y0, th0, k0, dk, ln in lane.pieces:
        assert math.hypot(x0 - px, y0 - py) < 1e-8
        px, py, _pth = _integrate_piece(x0, y0, th0, k0, dk, ln)
    assert math.hypot(px - b.x_m, py - b.y_m) < 1e-8
    # The polyline length converges to the arc length from below.
    s = np.linspace(0.0, lane.length_m, 20001)
    xs, ys, _, _ = lane.evaluate(s)
    chord = np.hypot(np.diff(xs), np.diff(ys)).sum()
    assert chord <= lane.length_m + 1e-9
    assert lane.length_m - chord < 1e-6


def test_evaluate_closed_form_matches_library():
    lane = Lane.between("l", Node("a", 0, 0, 0), Node("b", 3, 3, math.pi / 2), "g2")
    arc = Lane.between("m", Node("a", 0, 0, 0), Node("b", 4, 4, math.pi / 2), "g1")
    for ln in (lane, arc):
        s = np.linspace(0, ln.length_m, 37)
        x, y, th, _ = ln.evaluate(s)
        for sj, xj, yj, tj in zip(s, x, y, th):
            k = min(np.searchsorted(ln.piece_start_m, sj, side="right") - 1, len(ln.pieces) - 1)
            c, u = ln.clothoids[k], sj - ln.piece_start_m[k]
            assert abs(c.X(u) - xj) < 1e-12 and abs(c.Y(u) - yj) < 1e-12
            assert abs(c.Theta(u) - tj) < 1e-12


def test_warehouse_lanes_respect_curvature_and_sharpness():
    w = build_warehouse()
    p = w.params
    for lane in w.roadmap.lanes:
        # Independent check: curvature from finite differences of the library's heading.
        s = np.linspace(0, lane.length_m, 200)
        h = 1e-5
        kap = []
        for c, s0, s1 in zip(lane.clothoids, lane.piece_start_m[:-1], lane.piece_start_m[1:]):
            for u in s[(s >= s0) & (s <= s1)] - s0:
                u = min(max(u, h), c.length - h)
                kap.append((c.Theta(u + h) - c.Theta(u - h)) / (2 * h))
        if kap:
            assert max(abs(k) for k in kap) <= 1 / p.min_turn_radius_m + 1e-6, lane.id
        assert lane.max_abs_sharpness_1pm2 <= p.max_sharpness_1pm2 * (1 + 1e-9)
        if lane.shape == "g2":  # turns join straight lanes curvature-continuously
            assert abs(lane.pieces[0, 3]) < 1e-9
            last = lane.pieces[-1]
            assert abs(last[3] + last[4] * last[5]) < 1e-7


def _small_map_doc():
    return {
        "format": "traffic_opt.map/1",
        "limits": {"min_turn_radius": 1.5, "max_sharpness": 0.5},
        "nodes": [
            {"id": "n0", "x": 0.0, "y": 0.0, "theta": 0.0},
            {"id": "n1", "x": 10.0, "y": 0.0, "theta": 0.0},
            {"id": "n2", "x": 12.5, "y": 2.5, "theta": math.pi / 2},
            {"id": "n3", "x": 12.5, "y": 10.0, "theta": math.pi / 2},
        ],
        "lanes": [
            {"id": "straight", "from": "n0", "to": "n1", "shape": "g1"},
            {"id": "turn", "from": "n1", "to": "n2", "shape": "g2",
             "kappa_from": 0.0, "kappa_to": 0.0},
            {"id": "up", "from": "n2", "to": "n3"},
        ],
        "locations": {"start": ["n0"], "end": ["n3"]},
        "racks": [[1.0, 1.0, 9.0, 2.0]],
        "gates": ["end"],
    }


def test_map_json_round_trip(tmp_path):
    rm = Roadmap.from_json(_small_map_doc())
    doc = rm.to_json(tmp_path / "map.json")
    again = load_roadmap(tmp_path / "map.json")
    assert again.to_json() == doc
    for a, b in zip(rm.lanes, again.lanes):
        np.testing.assert_array_equal(a.pieces, b.pieces)
    w = build_warehouse(n_aisles=4)
    doc = w.roadmap.to_json()
    back = Roadmap.from_json(doc)
    assert back.to_json() == doc
    assert len(back.lanes) == len(w.roadmap.lanes)
    np.testing.assert_allclose(back.lane_length_m, w.roadmap.lane_length_m, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("edit", "path", "words"),
    [
        (lambda d: d.update(format="traffic_opt.map/2"), "format", "unknown format"),
        (lambda d: d["lanes"][2].update(to="nowhere"), "lanes[2].to", "unknown node"),
        (lambda d: d["lanes"][0].pop("from"), "lanes[0].from", "missing"),
        (lambda d: d["lanes"][1].update(shape="spiral"), "lanes[1].shape", "unknown lane shape"),
        (lambda d: d["nodes"][1].update(x="ten"), "nodes[1].x", "expected a number"),
        (lambda d: d["nodes"][2].update(id="n0"), "nodes[2].id", "duplicate node id"),
        (lambda d: d["lanes"][2].update(id="turn"), "lanes[2].id", "duplicate lane id"),
        (lambda d: d["locations"].update(start=["n9"]), "locations.start[0]", "unknown node"),
        (lambda d: d.update(racks=[[0, 1, 2]]), "racks[0]", "x0, y0, x1, y1"),
        (lambda d: d["limits"].update(min_turn_radius=3.0), "lanes[1]", "turning radius"),
        (lambda d: d["limits"].update(max_sharpness=0.1), "lanes[1]", "sharpness"),
        (lambda d: d["limits"].update(min_turn_radius=-1.0), "limits.min_turn_radius", "> 0"),
    ],
)
def test_map_validation_errors_name_the_field(edit, path, words):
    doc = copy.deepcopy(_small_map_doc())
    edit(doc)
    with pytest.raises(ProblemError) as err:
        Roadmap.from_json(doc)
    assert err.value.path == path
    assert words in str(err.value)


def test_limit_error_names_the_lane():
    with pytest.raises(ProblemError, match=r"lane 'turn' turns with radius 1\.809 m"):
        roadmap_from_spec(
            [("a", 0, 0, 0), ("b", 2.5, 2.5, math.pi / 2)], [("turn", "a", "b", "g2")],
            min_turn_radius_m=2.0,
        )


def test_lane_must_meet_its_nodes():
    a, b, c = Node("a", 0, 0, 0), Node("b", 5, 0, 0), Node("c", 6, 0, 0)
    lane = Lane.between("ab", a, b)
    with pytest.raises(ProblemError) as err:
        Roadmap((a, c, Node("b", 6, 0, 0)), (lane,))
    assert err.value.path == "lanes[0].to"
    assert "does not meet the pose" in str(err.value)


# ---- strict reading (issue 16): unknown keys, x- extensions, file names ---------------------


def _rename(d, old, new):
    d[new] = d.pop(old)


@pytest.mark.parametrize(
    ("edit", "path", "reason"),
    [
        (lambda d: _rename(d, "locations", "location"), "location",
         "unknown field; did you mean locations?"),
        (lambda d: d.update(colour="grey"), "colour", "unknown field"),
        (lambda d: _rename(d["limits"], "min_turn_radius", "min_turn_raduis"),
         "limits.min_turn_raduis", "unknown field; did you mean min_turn_radius?"),
        (lambda d: _rename(d["nodes"][2], "theta", "thetha"), "nodes[2].thetha",
         "unknown field; did you mean theta?"),
        (lambda d: d["nodes"][1].update(heading=0.0), "nodes[1].heading", "unknown field"),
        (lambda d: _rename(d["lanes"][1], "kappa_from", "kappa_form"), "lanes[1].kappa_form",
         "unknown field; did you mean kappa_from?"),
        (lambda d: d["lanes"][0].update(id=""), "lanes[0].id", "must be a non-empty string"),
    ],
)
def test_map_unknown_keys_are_errors_with_the_nearest_name(edit, path, reason):
    doc = copy.deepcopy(_small_map_doc())
    edit(doc)
    with pytest.raises(ProblemError) as err:
        Roadmap.from_json(doc)
    assert (err.value.path, err.value.reason) == (path, reason)


@pytest.mark.parametrize(("at", "where"), [((), ""), (("limits",), "limits"),
                                           (("nodes", 2), "nodes[2]"),
                                           (("lanes", 1), "lanes[1]")])
def test_map_x_keys_are_extensions_accepted_and_dropped_where_other_keys_fail(at, where):
    doc = copy.deepcopy(_small_map_doc())
    node = doc
    for key in at:
        node = node[key]
    node["x-note"] = {"surveyed": "2024-05"}
    assert Roadmap.from_json(doc).to_json() == Roadmap.from_json(_small_map_doc()).to_json()
    node["note"] = node.pop("x-note")
    with pytest.raises(ProblemError) as err:
        Roadmap.from_json(doc)
    assert err.value.path == (f"{where}.note" if where else "note")


def test_map_locations_keys_are_all_names():
    # locations maps names to nodes: an x- key there is a location like any other
    doc = copy.deepcopy(_small_map_doc())
    doc["locations"]["x-note"] = "by the door"
    with pytest.raises(ProblemError) as err:
        Roadmap.from_json(doc)
    assert err.value.path == "locations.x-note"


def test_map_file_errors_start_with_the_file_name(tmp_path):
    doc = copy.deepcopy(_small_map_doc())
    doc["lanes"][2]["to"] = "nowhere"
    path = tmp_path / "map.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ProblemError) as err:
        load_roadmap(path)
    assert str(err.value) == f"{path}: lanes[2].to: unknown node 'nowhere'"
    assert (err.value.file, err.value.path) == (str(path), "lanes[2].to")


def test_map_key_repeated_in_the_json_text_is_an_error():
    text = json.dumps(_small_map_doc()).replace('"start": ', '"start": ["n3"], "start": ', 1)
    with pytest.raises(ProblemError) as err:
        Roadmap.from_json(text)
    assert str(err.value) == "locations.start: duplicate key (the JSON text gives it twice)"
