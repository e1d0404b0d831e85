"""VDA LIF import and export: the standard's 19 examples (from ../shared/interop/lif), hand
made documents with known geometry, schema validation by jsonschema itself, and the round
trip of a warehouse and of Demo-01."""

import copy
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from jsonschema import Draft7Validator

from traffic_opt.errors import ProblemError
from traffic_opt.geometry import LayoutWarning, Roadmap, build_warehouse, shipped_layout
from traffic_opt.geometry.curves import CurveLane

LIF_DIR = Path(__file__).resolve().parents[2] / ".." / "shared" / "interop" / "lif"
EXAMPLES = sorted((LIF_DIR / "examples").glob("example_*.lif.json"))
W = math.sqrt(2) / 2


@pytest.fixture(scope="module")
def schema():
    path = LIF_DIR / "LIF.schema"
    if not path.is_file():
        pytest.skip(f"{path} is absent (a user's clone has no ../shared)")
    return json.loads(path.read_text())


def _types(doc, layout=0):
    return sorted(
        {
            p["vehicleTypeId"]
            for e in doc["layouts"][layout]["edges"]
            for p in e["vehicleTypeEdgeProperties"]
        }
    )


def test_the_19_examples_import_or_are_refused_naming_the_element(schema):
    if len(EXAMPLES) != 19:
        pytest.skip(f"expected the 19 LIF examples in {LIF_DIR / 'examples'}")
    refused = {}
    for f in EXAMPLES:
        doc = json.loads(f.read_text())
        errors = list(Draft7Validator(schema).iter_errors(doc))
        assert errors, f"{f.name} passes the schema"  # all 19 fail their own schema
        ids = [lay["layoutId"] for lay in doc["layouts"]]
        for li, lid in enumerate(ids):
            for vt in _types(doc, li):
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", LayoutWarning)
                        rm = Roadmap.from_lif(f, vehicle_type=vt, layout=lid)
                except ProblemError as exc:
                    assert exc.path and exc.path.startswith(f"layouts[{li}].")
                    assert exc.file == str(f)
                    refused[f.name] = exc.path
                    continue
                rep = rm.import_report
                # schema errors are warnings, one each
                assert sum(w.startswith("schema: ") for w in rep.warnings) == len(errors)
                assert len(rm.lanes) >= 1
        if len(ids) > 1:  # examples 5 and 14: two floors, no silent choice
            with pytest.raises(ProblemError, match="2 layouts") as err:
                Roadmap.from_lif(f, warn=False)
            assert err.value.path == "layout" and all(lid in err.value.reason for lid in ids)
        elif len(_types(doc)) > 1:
            with pytest.raises(ProblemError, match="vehicle types") as err:
                Roadmap.from_lif(f, warn=False)
            assert err.value.path == "vehicle_type"
    # Example 17's degree-2 NURBS runs from (0, 0) to (3.6, 0); its nodes are at x = 5, 15.
    assert refused == {
        "example_17.lif.json": "layouts[0].edges[0].vehicleTypeEdgeProperties[0].trajectory"
    }


def test_example_geometry_by_hand():
    """Example 1: one edge N1 (0, 0) → N2 (11, 0), no trajectory: a straight 11 m lane.
    Example 9: its zero-length edge (a turn on the spot) is dropped, the rest imported."""
    if not EXAMPLES:
        pytest.skip("no LIF examples in ../shared")
    rm = Roadmap.from_lif(LIF_DIR / "examples" / "example_01.lif.json", warn=False)
    assert [(n.x_m, n.y_m) for n in rm.nodes] == [(0.0, 0.0), (11.0, 0.0)]
    assert rm.lanes[0].length_m == pytest.approx(11.0, abs=1e-12)
    ex9 = Roadmap.from_lif(LIF_DIR / "examples" / "example_09.lif.json", warn=False)
    assert ex9.import_report.dropped["zero-length edges"] == ("layouts[0].edges[1]",)
    with pytest.warns(LayoutWarning, match="schema: "):
        Roadmap.from_lif(LIF_DIR / "examples" / "example_09.lif.json")


def _arc_doc(dx=0.0):
    """N1 (2, 0) → N2 (0, 2) along the rational quarter circle of radius 2 (length π),
    its first control point moved by ``dx``; a station at N2; maxSpeed 0.8 m/s.

    The weights (√2, 1, √2) are (1, √2/2, 1) times √2 (a NURBS does not change when all
    its weights are scaled): LIF.schema wants weights >= 1, though LIF.md allows >= 0."""

    def node(i, x, y):
        return {
            "nodeId": i,
            "nodePosition": {"x": x, "y": y},
            "vehicleTypeNodeProperties": [{"vehicleTypeId": "T"}],
        }

    return {
        "metaInformation": {
            "projectIdentification": "arc",
            "creator": "test",
            "exportTimestamp": "2026-01-01T00:00:00Z",
            "lifVersion": "1.0.0",
        },
        "layouts": [
            {
                "layoutId": "L",
                "layoutVersion": "1",
                "nodes": [node("N1", 2.0, 0.0), node("N2", 0.0, 2.0)],
                "edges": [
                    {
                        "edgeId": "E",
                        "startNodeId": "N1",
                        "endNodeId": "N2",
                        "vehicleTypeEdgeProperties": [
                            {
                                "vehicleTypeId": "T",
                                "rotationAllowed": False,
                                "maxSpeed": 0.8,
                                "trajectory": {
                                    "degree": 2,
                                    "knotVector": [0, 0, 0, 1, 1, 1],
                                    "controlPoints": [
                                        {"x": 2.0 + dx, "y": 0.0, "weight": 2 * W},
                                        {"x": 2.0, "y": 2.0},
                                        {"x": 0.0, "y": 2.0, "weight": 2 * W},
                                    ],
                                },
                            }
                        ],
                    }
                ],
                "stations": [{"stationId": "dock", "interactionNodeIds": ["N2"]}],
            }
        ],
    }


def test_rational_trajectory_speed_and_station(schema):
    doc = _arc_doc()
    assert not list(Draft7Validator(schema).iter_errors(doc))
    rm = Roadmap.from_lif(doc)
    lane = rm.lanes[0]
    assert isinstance(lane, CurveLane) and lane.length_m == pytest.approx(math.pi, abs=1e-9)
    assert lane.v_max_mps == 0.8 and rm.locations == {"dock": ("N2",)}
    assert rm.import_report.warnings == ()


def test_trajectory_ends_within_the_tolerance_are_moved_beyond_it_refused():
    with pytest.warns(LayoutWarning, match="moved onto the nodes by 0.0005 m"):
        rm = Roadmap.from_lif(_arc_doc(dx=5e-4))
    assert rm.lanes[0].points_m[0].tolist() == [2.0, 0.0]
    with pytest.raises(ProblemError, match="missing its nodes") as err:
        Roadmap.from_lif(_arc_doc(dx=2e-3))
    assert err.value.path == "layouts[0].edges[0].vehicleTypeEdgeProperties[0].trajectory"
    bad = _arc_doc()
    bad["layouts"][0]["edges"][0]["vehicleTypeEdgeProperties"][0]["trajectory"]["knotVector"] = [
        0,
        0,
        1,
        1,
    ]
    with pytest.raises(ProblemError, match="knots") as err:
        Roadmap.from_lif(bad)
    assert err.value.path.endswith("trajectory")


def _round_trip(rm, schema):
    doc = rm.to_lif()
    assert not list(Draft7Validator(schema).iter_errors(doc))  # the export passes its schema
    back = Roadmap.from_lif(json.loads(json.dumps(doc)))
    assert back.import_report.warnings == ()
    assert [(n.id, n.x_m, n.y_m) for n in back.nodes] == [(n.id, n.x_m, n.y_m) for n in rm.nodes]
    assert [(ln.id, ln.start, ln.end, ln.v_max_mps) for ln in back.lanes] == [
        (ln.id, ln.start, ln.end, ln.v_max_mps) for ln in rm.lanes
    ]
    assert back.locations == rm.locations
    return back


def test_warehouse_round_trip(schema):
    """Clothoids are exported as cubic B-splines within 1e-4 m: the re-imported lanes
    follow them within that (plus the arc-length drift of the fit)."""
    rm = build_warehouse(n_aisles=3).roadmap
    back = _round_trip(rm, schema)
    for a, b in zip(rm.lanes, back.lanes):
        assert b.length_m == pytest.approx(a.length_m, abs=1e-3)
        s = np.linspace(0, 1, 9)
        xa, ya, _, _ = a.evaluate(s * a.length_m)
        xb, yb, _, _ = b.evaluate(s * b.length_m)
        assert np.max(np.hypot(xa - xb, ya - yb)) < 2e-3
    assert back.import_report.kinks == 0 == rm.kinks(back.import_report.kink_tolerance_rad)


def test_demo_round_trip_is_exact(schema):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LayoutWarning)
        rm = Roadmap.from_opentcs(shipped_layout())
    back = _round_trip(rm, schema)
    for a, b in zip(rm.lanes, back.lanes):
        np.testing.assert_array_equal(a.points_m, b.points_m)
        assert b.length_m == pytest.approx(a.length_m, abs=1e-9)
    assert back.import_report.kinks == rm.import_report.kinks
    # the blocks are not part of LIF: a second export of the import is the same document
    again = copy.deepcopy(back.to_lif())
    first = rm.to_lif()
    for d in (again, first):
        d["metaInformation"].pop("exportTimestamp")
    assert again == first


def test_a_layout_is_chosen_by_id_and_never_silently():
    """Two copies of the arc layout, the second one shifted by 10 m in x and named "U":
    ``layout="U"`` imports the shifted nodes (U1 at x = 12); without a layout id the
    document is refused, naming both ids; an unknown id is refused naming the ids too."""
    doc = _arc_doc()
    upper = json.loads(json.dumps(doc["layouts"][0]))
    upper["layoutId"] = "U"
    for n in upper["nodes"]:  # (node ids are unique across a document's layouts)
        n["nodeId"] = n["nodeId"].replace("N", "U")
        n["nodePosition"]["x"] += 10.0
    edge = upper["edges"][0]
    edge["startNodeId"], edge["endNodeId"] = "U1", "U2"
    upper["stations"][0]["interactionNodeIds"] = ["U2"]
    for cp in upper["edges"][0]["vehicleTypeEdgeProperties"][0]["trajectory"]["controlPoints"]:
        cp["x"] += 10.0
    doc["layouts"].append(upper)
    rm = Roadmap.from_lif(doc, layout="U", warn=False)
    assert [(n.id, n.x_m, n.y_m) for n in rm.nodes] == [("U1", 12.0, 0.0), ("U2", 10.0, 2.0)]
    assert rm.lanes[0].length_m == pytest.approx(math.pi, abs=1e-9)
    assert rm.import_report.dropped["other layouts"] == ("layouts[0] ('L')",)
    assert Roadmap.from_lif(doc, layout="L", warn=False).nodes[0].x_m == 2.0
    with pytest.raises(ProblemError, match=r"2 layouts \['L', 'U'\]: choose one") as err:
        Roadmap.from_lif(doc, warn=False)
    assert err.value.path == "layout"
    with pytest.raises(ProblemError, match=r"no layout 'X' \(layouts: \['L', 'U'\]\)"):
        Roadmap.from_lif(doc, layout="X", warn=False)
