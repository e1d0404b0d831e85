"""Drawn lane shapes (polyline, Bézier, NURBS) against values derived by hand or by an
independent method, and their flow through the map/1 format and the segmentation."""

import math
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.interpolate import BSpline

import traffic_opt
from traffic_opt import verify
from traffic_opt.errors import ProblemError
from traffic_opt.geometry import Roadmap, Scenario, segment_route, shortest_route
from traffic_opt.geometry.curves import CurveLane

W = math.sqrt(2) / 2  # the middle weight of a rational quadratic quarter circle


def quarter_circle(r):
    return CurveLane.nurbs(
        "q", "a", "b", [[r, 0], [r, r], [0, r]], [1, W, 1], [0, 0, 0, 1, 1, 1], 2
    )


def test_straight_polyline_is_exact():
    """Legs (0,0)→(3,4) (length 5) and (3,4)→(3,10) (length 6): 11 m, a kink at s = 5."""
    lane = CurveLane.polyline("p", "a", "b", [[0, 0], [3, 4], [3, 10]])
    assert lane.length_m == pytest.approx(11.0, abs=1e-12)
    x, y, th, k = lane.evaluate([0.0, 2.5, 5.0, 8.0, 11.0])
    np.testing.assert_allclose(x, [0, 1.5, 3, 3, 3], atol=1e-12)
    np.testing.assert_allclose(y, [0, 2, 4, 7, 10], atol=1e-12)
    np.testing.assert_allclose(th[[0, 1, 3]], [math.atan2(4, 3)] * 2 + [math.pi / 2])
    np.testing.assert_array_equal(k, 0.0)
    np.testing.assert_allclose(lane.kinks_s, [5.0])
    np.testing.assert_allclose(lane.polyline_s(1e-3), [0, 5, 11])


@pytest.mark.parametrize("r", [0.5, 2.0, 7.0])
def test_rational_nurbs_quarter_circle(r):
    """The rational quadratic with weights (1, √2/2, 1) is exactly the arc of radius r:
    length r·π/2, |C| = r, heading π/2 + s/r, curvature 1/r."""
    lane = quarter_circle(r)
    assert lane.length_m == pytest.approx(r * math.pi / 2, abs=1e-9)
    s = np.linspace(0, lane.length_m, 11)
    x, y, th, k = lane.evaluate(s)
    np.testing.assert_allclose(np.hypot(x, y), r, rtol=1e-12)
    np.testing.assert_allclose(np.arctan2(y, x), s / r, atol=1e-9)  # arc-length parametrised
    np.testing.assert_allclose(th, math.pi / 2 + s / r, atol=1e-9)
    np.testing.assert_allclose(k, 1 / r, rtol=1e-9)
    assert lane.kinks_s.size == 0
    assert lane.max_abs_curvature_1pm == pytest.approx(1 / r, rel=1e-9)


def test_full_circle_with_double_knots_has_no_kink():
    """The 9-point rational circle (double interior knots): length 2πr, G1 at the knots."""
    r = 3.0
    pts = r * np.array(
        [[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1], [1, 0]]
    )
    w = [1, W, 1, W, 1, W, 1, W, 1]
    lane = CurveLane.nurbs("c", "a", "a", pts, w, [0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4], 2)
    assert lane.length_m == pytest.approx(2 * math.pi * r, abs=1e-9)
    assert lane.kinks_s.size == 0
    np.testing.assert_allclose(
        lane.evaluate(np.linspace(0, lane.length_m, 17))[3], 1 / r, rtol=1e-9
    )


def test_bezier_against_independent_sampling():
    """A cubic Bézier from its Bernstein form sampled at 2·10⁵ parameters: the chord length
    converges to the arc length (error ~ L h² / 24 κ², far below 1e-6 here), and the point
    at arc length s is where the cumulative chord reaches s."""
    p = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 2.5], [4.0, 0.0]])
    lane = CurveLane.bezier("b", "a", "b", p)
    u = np.linspace(0, 1, 200_001)[:, None]
    pts = (
        (1 - u) ** 3 * p[0] + 3 * u * (1 - u) ** 2 * p[1] + 3 * u**2 * (1 - u) * p[2] + u**3 * p[3]
    )
    chord = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))))
    assert lane.length_m == pytest.approx(chord[-1], abs=1e-6)
    s = np.linspace(0, lane.length_m, 9)
    x, y, th, k = lane.evaluate(s)
    np.testing.assert_allclose(x, np.interp(s, chord, pts[:, 0]), atol=1e-6)
    np.testing.assert_allclose(y, np.interp(s, chord, pts[:, 1]), atol=1e-6)
    # heading and curvature by finite differences of the sampled points
    j = np.clip(np.searchsorted(chord, s), 1, len(chord) - 2)
    d = pts[j + 1] - pts[j - 1]
    np.testing.assert_allclose(th, np.arctan2(d[:, 1], d[:, 0]), atol=1e-4)
    turn = np.gradient(np.unwrap(np.arctan2(*np.diff(pts, axis=0).T[::-1])), chord[1:])
    np.testing.assert_allclose(k[1:-1], np.interp(s[1:-1], chord[1:], turn), atol=1e-3)


def test_bad_curves_name_the_field():
    with pytest.raises(ProblemError, match="weights"):
        CurveLane.nurbs("q", "a", "b", [[1, 0], [1, 1], [0, 1]], [1, -1, 1], [0, 0, 0, 1, 1, 1], 2)
    with pytest.raises(ProblemError, match="knots"):
        CurveLane.nurbs("q", "a", "b", [[1, 0], [1, 1], [0, 1]], [1, 1, 1], [0, 0, 1, 1], 2)
    with pytest.raises(ProblemError, match="zero length"):
        CurveLane.polyline("p", "a", "b", [[1, 1], [1, 1]])


def _doc(**lane_extra):
    return {
        "format": "traffic_opt.map/1",
        "nodes": [
            {"id": "a", "x": 0, "y": 0, "theta": 0},
            {"id": "b", "x": 4, "y": 0, "theta": 0},
            {"id": "c", "x": 6, "y": 2, "theta": 0},
        ],
        "lanes": [
            {
                "id": "ab",
                "from": "a",
                "to": "b",
                "shape": "polyline",
                "points": [[0, 0], [2, 1], [4, 0]],
                "v_max": 0.5,
            },
            {
                "id": "bc",
                "from": "b",
                "to": "c",
                "shape": "nurbs",
                "points": [[4, 0], [6, 0], [6, 2]],
                "weights": [1, W, 1],
                "knots": [0, 0, 0, 1, 1, 1],
                "degree": 2,
                **lane_extra,
            },
        ],
        "blocks": {"B": ["ab", "bc"]},
    }


def test_map_round_trip_and_errors():
    rm = Roadmap.from_json(_doc())
    assert rm.lanes[1].length_m == pytest.approx(math.pi, abs=1e-9)  # quarter circle r = 2
    again = Roadmap.from_json(rm.to_json())
    assert again.to_json() == rm.to_json() and again.blocks == {"B": ("ab", "bc")}
    with pytest.raises(ProblemError, match=r"lanes\[1\].kappa_from"):
        Roadmap.from_json(_doc(kappa_from=0.1))
    bad = _doc()
    bad["lanes"][1]["points"][0] = [4, 0.01]
    with pytest.raises(ProblemError, match=r"lanes\[1\].from: .*misses"):
        Roadmap.from_json(bad)
    bad = _doc()
    bad["blocks"]["B"].append("zz")
    with pytest.raises(ProblemError, match=r"blocks.B\[2\]"):
        Roadmap.from_json(bad)


def test_lane_speed_limit_and_kinks_in_the_segments():
    """ab: two legs of √5 m (v_max 0.5, a vertex kink at √5); at b the heading jumps from
    −atan(1/2) to 0 (26.6° > 5°: a kink at 2√5); bc: the quarter circle of r = 2, whose
    curvature caps v at sqrt(0.5 / 0.5) = 1 m/s."""
    rm = Roadmap.from_json(_doc())
    assert rm.kinks(math.radians(5)) == 2
    sp = segment_route(rm, shortest_route(rm, "a", "c"), segment_length_m=0.5)
    np.testing.assert_allclose(sp.kinks_m, [math.sqrt(5), 2 * math.sqrt(5)])
    b = sp.bounds_m
    # the kinks are boundaries and rest nodes; √5 m in 0.5 m segments: 4 of √5/4 m each
    np.testing.assert_allclose(b[sp.stop_boundaries], sp.kinks_m, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(sp.stop_boundaries, [4, 8])
    np.testing.assert_allclose(np.diff(b)[:8], math.sqrt(5) / 4)
    on_ab = b[1:] <= 2 * math.sqrt(5) + 1e-9
    np.testing.assert_allclose(sp.v_max_mps[on_ab], 0.5)
    np.testing.assert_allclose(sp.v_max_mps[b[:-1] >= 2 * math.sqrt(5) - 1e-9], 1.0)


def test_clothoid_lane_speed_limit_round_trips():
    """A straight g1 lane of 10 m with v_max 0.3 m/s: every segment capped at 0.3 m/s."""
    doc = {
        "format": "traffic_opt.map/1",
        "nodes": [
            {"id": "a", "x": 0, "y": 0, "theta": 0},
            {"id": "b", "x": 10, "y": 0, "theta": 0},
        ],
        "lanes": [{"id": "ab", "from": "a", "to": "b", "v_max": 0.3}],
    }
    rm = Roadmap.from_json(doc)
    assert rm.to_json()["lanes"][0]["v_max"] == 0.3
    sp = segment_route(rm, shortest_route(rm, "a", "b"))
    np.testing.assert_array_equal(sp.v_max_mps, 0.3)
    doc["lanes"][0]["v_max"] = -1
    with pytest.raises(ProblemError, match=r"lanes\[0\].v_max"):
        Roadmap.from_json(doc)


@settings(max_examples=25, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20)), min_size=4, max_size=6).filter(
        lambda p: math.dist(p[0], p[-1]) > 0.5
    ),
    w=st.lists(st.floats(0.3, 3.0), min_size=6, max_size=6),
)
# found by hypothesis: the curve runs back and forth on a line (cusps, speed 0 inside a
# span), where one agreement of two quadrature levels was a coincidence 8e-7 m off
@example(
    pts=[(1.0, 0.0), (0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (0.0, 0.0)],
    w=[1.8984375, 1.0, 0.5, 1.875, 1.0, 1.0],
)
# found by hypothesis: a cusp between a sample and the end of its chord
@example(
    pts=[(-19.3125, 0.0), (0.5, 0.0), (0.0, 11.3125), (0.5, 1.8984375), (0.0, 11.3125)],
    w=[2.375, 0.30078125, 0.30078125, 0.30078125, 1.671875, 1.0],
)
def test_random_nurbs_against_scipy_quad(pts, w):
    """Any cubic NURBS (random points and weights): the arc length agrees with
    ``scipy.integrate.quad`` of the speed of an independently built rational curve, and
    ``evaluate`` is an arc-length parametrisation (chords of 1e-4 of the length have the
    length of their arc to second order)."""
    n = len(pts)
    knots = np.concatenate([[0.0] * 4, np.linspace(0, 1, n - 2)[1:-1], [1.0] * 4])
    lane = CurveLane.nurbs("r", "a", "b", pts, w[:n], knots, 3)
    p, wt = np.array(pts), np.array(w[:n])
    num = BSpline(knots, p * wt[:, None], 3)
    den = BSpline(knots, wt, 3)

    def speed(u):  # d/du (num / den), by the quotient rule
        c1 = (num.derivative()(u) * den(u) - num(u) * den.derivative()(u)) / den(u) ** 2
        return float(np.hypot(*c1))

    spans = np.unique(knots)
    ref = sum(quad(speed, a, b, epsabs=1e-11, limit=200)[0] for a, b in pairwise(spans))
    assert lane.length_m == pytest.approx(ref, rel=1e-8, abs=1e-8)
    s = np.linspace(0, lane.length_m, 6)[1:-1]
    h = 1e-4 * lane.length_m
    x0, y0, th0, k = lane.evaluate(s)
    x1, y1, th1, _ = lane.evaluate(s + h)
    chord = np.hypot(x1 - x0, y1 - y0)
    # (a chord across a cusp, where the curve turns back, is shorter than its arc at any
    # order: the heading flips there, and such chords are left out)
    smooth = np.abs(np.angle(np.exp(1j * (th1 - th0)))) < math.pi / 2
    np.testing.assert_allclose(chord[smooth], h, rtol=1e-6 + np.max(np.abs(k)) ** 2 * h**2)


def test_plan_through_a_kink_stops_there_and_passes_verify():
    """A vehicle on the layout above, a → c through both kinks (the map is one way: a
    second vehicle's goal would lie on its path). The kinks at √5 and 2√5 are its rest
    nodes: every smoother has v = 0 there (at the Step-1 entry times of those
    boundaries), and the plan passes the verifier, plane check included (which checks the
    rest nodes as well); the spline's plan keeps within a_max and j_max."""
    rm = Roadmap.from_json(_doc())
    sc = Scenario(rm, (("v1", "a", "c"),))
    problem = sc.to_problem()
    v1 = problem.vehicles[0]
    assert v1.stop_boundaries.tolist() == sc.paths[0].stop_boundaries.tolist()
    np.testing.assert_allclose(v1.segment_start_m[v1.stop_boundaries],
                               [math.sqrt(5), 2 * math.sqrt(5)], atol=1e-9)
    for smoother in ("spline", "paper", "none"):
        plan = traffic_opt.plan(problem, smoother=smoother)
        report = verify(problem, plan)
        assert report.ok, report.violations
        assert "distance" in report.checks and "rest_nodes" in report.checks
        tau = plan.schedule.vehicle_times(0)[v1.stop_boundaries]
        tr = plan.trajectories[0]
        for t in tau:  # both sides of the node
            assert abs(float(tr(t - 1e-9, 1))) < 1e-6 and abs(float(tr(t, 1))) < 1e-7
        if smoother == "spline":  # (the paper's fixed boundary states are not drivable)
            assert report.limits_ok, report.limit_violations
