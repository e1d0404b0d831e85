"""openTCS plant models: Demo-01 (the copy shipped with the package, checked against
../shared/interop) against an independent reading of its XML, blocks as zones, and a plan
on it that passes the verifier's plane check."""

import math
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import traffic_opt
from traffic_opt.errors import ProblemError
from traffic_opt.geometry import (
    LayoutWarning,
    Roadmap,
    Scenario,
    make_scenario,
    roadmap_from_spec,
    shipped_layout,
)
from traffic_opt.verification import verify

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "interop" / "opentcs"
DEMO = shipped_layout("Demo-01.xml")
MM = 1e-3


@pytest.fixture(scope="module")
def demo():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LayoutWarning)
        return Roadmap.from_opentcs(DEMO)


@pytest.fixture(scope="module")
def xml():
    return ET.parse(DEMO).getroot()


def test_shipped_copy_is_the_original():
    original = SHARED / "Demo-01.xml"
    if not original.is_file():
        pytest.skip(f"{original} is absent (a user's clone has no ../shared)")
    assert DEMO.read_bytes() == original.read_bytes()


def test_demo_counts_positions_and_speeds(demo, xml):
    assert len(demo.nodes) == 59 and len(demo.lanes) == 75
    for p in xml.findall("point"):  # positions in mm
        n = demo.node(p.get("name"))
        assert (n.x_m, n.y_m) == (
            float(p.get("positionX")) / 1000,
            float(p.get("positionY")) / 1000,
        )
    for el in xml.findall("path"):
        lane = demo.lanes[demo.lane_index[el.get("name")]]
        assert lane.v_max_mps == pytest.approx(float(el.get("maxVelocity")) * MM)
    assert demo.import_report.counts == {"nodes": 59, "lanes": 75, "locations": 15, "blocks": 2}


def _bezier_length(pts, n=100_001):
    u = np.linspace(0, 1, n)[:, None]
    c = (
        (1 - u) ** 3 * pts[0]
        + 3 * u * (1 - u) ** 2 * pts[1]
        + 3 * u**2 * (1 - u) * pts[2]
        + u**3 * pts[3]
    )
    return float(np.sum(np.hypot(*np.diff(c, axis=0).T)))


def test_every_length_matches_its_declared_one_or_is_warned(demo, xml):
    """Drawn lengths from the XML by hand: a straight path is the distance between its
    points; a Bézier's inner control points are in layout units (50 mm, y flipped), its
    length is the chord length of 10⁵ Bernstein samples. Each path within 10 % of its
    declared ``length`` is silent, every other one is warned about by name."""
    pos = {
        p.get("name"): np.array([float(p.get("positionX")), float(p.get("positionY"))]) * MM
        for p in xml.findall("point")
    }
    expected_warned = set()
    for el in xml.findall("path"):
        a, b = pos[el.get("sourcePoint")], pos[el.get("destinationPoint")]
        lay = el.find("pathLayout")
        if lay.get("connectionType") == "DIRECT":
            drawn = float(np.hypot(*(b - a)))
        else:
            inner = [
                np.array([float(c.get("x")), -float(c.get("y"))]) * 50 * MM
                for c in lay.findall("controlPoint")
            ]
            drawn = _bezier_length(np.array([a, *inner, b]))
        lane = demo.lanes[demo.lane_index[el.get("name")]]
        assert lane.length_m == pytest.approx(drawn, abs=1e-6)
        declared = float(el.get("length")) / 1000
        assert demo.import_report.declared_length_m[el.get("name")] == declared
        if abs(drawn - declared) > 0.1 * declared:
            expected_warned.add(el.get("name"))
    warned = {w.split("'")[1] for w in demo.import_report.warnings if w.startswith("path[")}
    assert warned == expected_warned and len(warned) == 8  # 8 of 75 measured on Demo-01
    with pytest.warns(LayoutWarning, match="differs from the declared length"):
        Roadmap.from_opentcs(DEMO)


def test_dropped_items_and_places(demo):
    rep = demo.import_report
    assert rep.dropped["unlinked locations"] == ("location[name='Fire door 01']",)
    assert "envelopes" in rep.dropped and "actions" in rep.dropped
    assert demo.locations["Recharge 01"] == ("Point-0002",)
    assert demo.blocks["Block-0002"] == ("Point-0037 --- Point-0028", "Point-0039 --- Point-0040")
    assert rep.kinks == demo.kinks(rep.kink_tolerance_rad) > 0
    assert "75 lanes" in rep.summary()


def test_bad_model_names_the_element(tmp_path):
    text = DEMO.read_text().replace(
        'destinationPoint="Point-0002"', 'destinationPoint="Nowhere"', 1
    )
    bad = tmp_path / "bad.xml"
    bad.write_text(text)
    with pytest.raises(
        ProblemError,
        match=r"path\[name='Point-0001 --- Point-0002'\]"
        r"\.destinationPoint: unknown point 'Nowhere'",
    ):
        Roadmap.from_opentcs(bad, warn=False)
    bad.write_text("<plant/>")
    with pytest.raises(ProblemError, match="expected an openTCS <model>"):
        Roadmap.from_opentcs(bad)


def test_a_block_makes_far_lanes_conflict():
    """Two parallel roads 10 m apart never come near each other; with their second lanes
    (10 m each, 1 m segments) in one block, the two vehicles share one zone: segments
    10-19 of each."""
    nodes = [
        ("a", 0, 0, 0),
        ("b", 10, 0, 0),
        ("c", 20, 0, 0),
        ("d", 0, 10, 0),
        ("e", 10, 10, 0),
        ("f", 20, 10, 0),
    ]
    lanes = [("ab", "a", "b"), ("bc", "b", "c"), ("de", "d", "e"), ("ef", "e", "f")]
    free = roadmap_from_spec(nodes, lanes)
    blocked = roadmap_from_spec(nodes, lanes, blocks={"B": ["bc", "ef"]})
    tasks = [("v0", "a", "c"), ("v1", "d", "f")]
    assert Scenario(free, tasks).to_problem().n_conflicts == 0
    p = Scenario(blocked, tasks, follow_tile_m=None).to_problem()
    assert [c.segments for c in p.conflicts] == [((10, 19), (10, 19))]
    plan = traffic_opt.plan(p)
    assert verify(p, plan).ok


def test_plan_on_demo_passes_the_plane_check(demo):
    sc = make_scenario("random", 4, seed=1, roadmap=demo)
    assert all(place in demo.locations for _, s, g in sc.vehicles for place in (s, g))
    problem = sc.to_problem()
    plan = traffic_opt.plan(problem)
    report = verify(problem, plan)
    assert report.ok and "distance" in report.checks
    assert report.figures["min_distance_m"] >= sc.clearance_m - 0.01
    # every kink inside a path is a rest node of its vehicle, and the plan stops there
    for i, path in enumerate(sc.paths):
        inner = path.kinks_m[(path.kinks_m > 1e-6) & (path.kinks_m < path.path_length_m - 1e-6)]
        np.testing.assert_allclose(path.bounds_m[path.stop_boundaries], inner, atol=1e-9)
        assert problem.vehicles[i].stop_boundaries.tolist() == path.stop_boundaries.tolist()
        tr = plan.trajectories[i]
        for t in plan.schedule.vehicle_times(i)[path.stop_boundaries]:
            assert abs(float(tr(t, 1))) < 1e-7
    assert math.isclose(max(p.v_max_mps.max() for p in sc.paths), 1.0)  # maxVelocity 1 m/s


SMALL = """<?xml version="1.0" encoding="UTF-8"?>
<model version="7.0.0" name="small">
  <point name="A" positionX="0" positionY="0"/>
  <point name="B" positionX="3000" positionY="4000"/>
  <point name="C" positionX="3000" positionY="10000"/>
  <path name="A-B" sourcePoint="A" destinationPoint="B" length="5000" maxVelocity="800"
        maxReverseVelocity="300" locked="false"><pathLayout connectionType="DIRECT"/></path>
  <path name="B-C" sourcePoint="B" destinationPoint="C" length="8000" maxVelocity="1000"
        maxReverseVelocity="0" locked="false">
    <pathLayout connectionType="POLYPATH"><controlPoint x="100" y="-80"/></pathLayout>
  </path>
  <path name="C-A" sourcePoint="C" destinationPoint="A" length="1" maxVelocity="1000"
        locked="true"><pathLayout connectionType="DIRECT"/></path>
  <path name="C-B" sourcePoint="C" destinationPoint="B" length="6000" maxVelocity="0"
        locked="false"><pathLayout connectionType="DIRECT"/></path>
  <location name="dock" positionX="3000" positionY="10000" type="T"><link point="C"/></location>
  <block name="S" type="SINGLE_VEHICLE_ONLY"><member name="B"/></block>
  <block name="D" type="SAME_DIRECTION_ONLY"><member name="A-B"/><member name="B-C"/></block>
  <visualLayout name="V" scaleX="50.0" scaleY="50.0"/>
</model>
"""


def test_small_model_by_hand(tmp_path):
    """B-C is a polyline through (5, 4) m (control point (100, -80) × 50 mm, y flipped):
    legs of 2 m and √(4 + 36) m. A-B is straight, 5 m, declared 5 m (no warning); B-C is
    declared 8 m, drawn 2 + √40 = 8.325 m (4.1 %, within 10 %)."""
    f = tmp_path / "small.xml"
    f.write_text(SMALL)
    rm = Roadmap.from_opentcs(f)
    rep = rm.import_report
    assert [ln.id for ln in rm.lanes] == ["A-B", "B-C"]
    ab, bc = rm.lanes
    assert ab.length_m == pytest.approx(5.0, abs=1e-12) and ab.v_max_mps == 0.8
    assert bc.length_m == pytest.approx(2 + math.sqrt(40), abs=1e-12)
    np.testing.assert_allclose(bc.points_m[1], [5.0, 4.0])
    np.testing.assert_allclose(bc.kinks_s, [2.0])  # the vertex turns by more than 5°
    assert rep.warnings == ()
    assert rep.dropped["locked paths"] == ("path[name='C-A']",)
    assert rep.dropped["paths without forward travel"] == ("path[name='C-B']",)
    assert rep.dropped["reverse travel"] == ("path[name='A-B']",)
    assert rep.dropped["SAME_DIRECTION_ONLY blocks"] == ("block[name='D']",)
    assert rm.blocks == {"S": ("A-B", "B-C")}  # a point member: the lanes at the point
    assert rm.locations == {"dock": ("C",)}
    # the arrival at B turns from atan2(4, 3) to 0 (53°), the vertex by atan2(6, -2) (108°)
    assert rep.kinks == 2
