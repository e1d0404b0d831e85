"""``traffic_opt.verify`` on hand-made schedules and plans, against hand-derived findings.

Every problem below uses 1 m segments (``unit_vehicle``), so a segment driven at speed v
takes 1/v s and the entry times can be added up by hand. The violation kinds and the check
names are those of ``traffic_opt/verification/report.py`` and its check modules.
"""

from __future__ import annotations

import numpy as np
import pytest

import traffic_opt as to
from traffic_opt import (
    Conflict,
    Geometry,
    PathGeometry,
    Plan,
    Problem,
    Report,
    Schedule,
    Vehicle,
    Violation,
)
from traffic_opt.testing.catalogue import crossing, unit_vehicle
from traffic_opt.trajectory import Trajectory

SCHEDULE_CHECKS = ("speed_bounds", "zones")
TRAJECTORY_CHECKS = ("coverage", "kept_times", "v_nonnegative", "rest_nodes", "continuity",
                     "boundary", "limits")


def schedule(problem: Problem, speeds, order=None) -> Schedule:
    return Schedule(problem, "optimal", speed_mps=np.asarray(speeds, float), order_first=order)


def linear_plan(sched: Schedule, smoother: str = "none") -> Plan:
    """The piecewise-linear s(t) of the speeds, built here (one piece per segment)."""
    trajs = []
    for i, v in enumerate(sched.problem.vehicles):
        c = np.zeros((v.n_segments, 6))
        c[:, 0] = np.concatenate(([0.0], np.cumsum(v.length_m)))[:-1]
        c[:, 1] = sched.vehicle_speeds(i)
        trajs.append(Trajectory(sched.vehicle_times(i), c))
    return Plan(sched, trajs, smoother=smoother, continuous=False)


def kinds(report: Report) -> list[str]:
    return [v.kind for v in report.violations]


# ---- zones ----------------------------------------------------------------------------------


def test_full_speed_crossing_is_a_zone_overlap_naming_conflict_and_vehicles():
    # crossing(): zone = segment 2 of both. At 1 m/s both occupy it during [2, 3] s.
    # Slow b's segment 1 to 2/3 m/s (1.5 s): b occupies [2.5, 3.5] s, a [2, 3] s.
    # Gap if a first: 2.5 - 3 = -0.5 s; if b first: 2 - 3.5 = -1.5 s; the better: -0.5 s.
    p = crossing()
    report = to.verify(p, schedule(p, [1, 1, 1, 1, 1, 2 / 3, 1, 1]))
    assert not report.ok
    assert kinds(report) == ["overlap"]
    v = report.violations[0]
    assert v.conflict == 0
    assert v.value == pytest.approx(-0.5, abs=1e-12)
    assert v.limit == 0.0
    assert "zone 0" in v.message and "'a'" in v.message and "'b'" in v.message
    # a occupies [2, 3], b [2.5, 3.5] in the message
    assert "[2.000000, 3.000000]" in v.message and "[2.500000, 3.500000]" in v.message
    assert report.figures["min_zone_gap_s"] == pytest.approx(-0.5, abs=1e-12)
    assert report.checks == SCHEDULE_CHECKS


def test_one_vehicle_waiting_a_full_segment_clears_the_zone():
    # b at 0.5 m/s on segment 1 enters the zone at 1 + 2 = 3 s, when a leaves it: gap 0.
    p = crossing()
    report = to.verify(p, schedule(p, [1, 1, 1, 1, 1, 0.5, 1, 1], order=[0]))
    assert report.ok and report.limits_ok
    assert report.violations == ()
    assert report.figures["min_zone_gap_s"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    ("b_segment_1_s", "ok"),
    [
        (2.5, True),  # b enters at 1 + 2.5 = 3.5 s = a's exit 3 s + clearance 0.5 s: exactly
        (2.499, False),  # 1 ms earlier: the gap is 0.499 s < 0.5 s
        (2.6, True),  # 0.1 s to spare
    ],
)
def test_clearance_time_is_honoured_to_the_millisecond(b_segment_1_s, ok):
    p = crossing(clearance=0.5)
    report = to.verify(p, schedule(p, [1, 1, 1, 1, 1, 1 / b_segment_1_s, 1, 1]))
    assert report.ok is ok
    gap = b_segment_1_s + 1 - 3  # b's entry (1 + t) minus a's exit (3 s)
    assert report.figures["min_zone_gap_s"] == pytest.approx(gap - 0.5, abs=1e-9)
    if not ok:
        (v,) = report.violations
        assert v.kind == "overlap" and v.conflict == 0
        assert v.value == pytest.approx(0.499, abs=1e-9) and v.limit == 0.5
        assert "clearance time 0.5 s" in v.message


def test_stated_order_must_match_the_times():
    # b waits (enters at 3 s), so a crosses first; stating b first is an order violation.
    p = crossing()
    report = to.verify(p, schedule(p, [1, 1, 1, 1, 1, 0.5, 1, 1], order=[1]))
    assert kinds(report) == ["order"]
    assert report.violations[0].conflict == 0
    msg = report.violations[0].message
    assert "stated order has 'b' first, but the times have 'a' first" in msg


def test_a_vehicle_inside_a_zone_at_the_start_must_cross_first():
    # a stands in the zone (segments 0-1): it occupies [0, 2] s at full speed. b (zone on its
    # segment 2) would pass first if it cleared it before a starts, which needs a release
    # later than b's exit: a released at 5 s occupies [5, 7] s; b occupies [2, 3] s. The
    # times put b first, the zone's occupant second: an order violation, not an overlap.
    p = Problem(
        (unit_vehicle("a", 4, release=5.0), unit_vehicle("b", 4)),
        (Conflict(("a", "b"), ((0, 1), (2, 2))),),
    )
    report = to.verify(p, schedule(p, [1] * 8))
    assert kinds(report) == ["order"]
    assert report.violations[0].vehicle == "a"
    assert "starts inside the zone but crosses second" in report.violations[0].message


def test_two_vehicles_inside_one_zone_at_the_start():
    # Both ranges start at segment 0; a leaves at 2 s, b is released at 3 s so the times
    # separate them (gap 1 s), but both stood inside it at the start.
    p = Problem(
        (unit_vehicle("a", 4), unit_vehicle("b", 4, release=3.0)),
        (Conflict(("a", "b"), ((0, 1), (0, 1))),),
    )
    report = to.verify(p, schedule(p, [1] * 8))
    assert kinds(report) == ["overlap"]
    assert report.violations[0].message == "zone 0: both vehicles start inside it"


# ---- speeds ---------------------------------------------------------------------------------


def test_speeds_outside_their_bounds():
    # unit vehicles: v in [0.1, 1]. a's segment 1 at 1.2 m/s (above), b's segment 3 at
    # 0.05 m/s (below); a speed 1e-10 relative above v_max is within the tolerance.
    p = Problem((unit_vehicle("a", 3), unit_vehicle("b", 4)))
    report = to.verify(p, schedule(p, [1, 1.2, 1 + 1e-10, 1, 1, 1, 0.05]))
    assert kinds(report) == ["speed_bound", "speed_bound"]
    hi, lo = report.violations
    assert (hi.vehicle, hi.segment, hi.value) == ("a", 1, 1.2)
    assert (lo.vehicle, lo.segment, lo.value) == ("b", 3, 0.05)
    assert "outside [0.1, 1]" in hi.message and "outside [0.1, 1]" in lo.message


def test_non_finite_or_missing_speeds_are_a_format_violation():
    p = Problem((unit_vehicle("a", 2),))
    report = to.verify(p, schedule(p, [1.0, np.nan]))
    assert kinds(report) == ["format"]
    report = to.verify(p, Schedule(p, "error", message="no speeds"))
    assert kinds(report) == ["format"] and "status error" in report.violations[0].message
    with pytest.raises(TypeError, match="Schedule or a Plan"):
        to.verify(p, [1.0, 1.0])


# ---- trajectories ---------------------------------------------------------------------------


def one_segment(length: float, duration: float, **limits) -> Schedule:
    p = Problem((Vehicle("a", [length], [0.1], [1.0], **limits),))
    return schedule(p, [length / duration])


def test_a_dip_below_zero_speed_between_the_knots_is_caught():
    # v(t) = (t - 1)^2 - 1/12 on [0, 2]: v(0) = v(2) = 11/12 > 0, min v(1) = -1/12 < 0.
    # s(t) = t^3/3 - t^2 + 11/12 t, s(2) = 8/3 - 4 + 11/6 = 1/2: a 0.5 m segment in 2 s.
    sched = one_segment(0.5, 2.0)
    traj = Trajectory([0.0, 2.0], [[0.0, 11 / 12, -1.0, 1 / 3, 0.0, 0.0]])
    report = to.verify(sched.problem, Plan(sched, [traj], smoother="none", continuous=False))
    assert kinds(report) == ["negative_speed"]
    v = report.violations[0]
    assert v.vehicle == "a" and v.value == pytest.approx(-1 / 12, rel=1e-9)
    assert report.figures["min_speed_mps"] == pytest.approx(-1 / 12, rel=1e-9)
    assert report.figures["peak_speed_mps"]["a"] == pytest.approx(11 / 12, rel=1e-12)


def test_a_speed_that_only_touches_zero_passes():
    # v(t) = (t - 1)^2 >= 0, zero at t = 1; s(2) = 8/3 - 4 + 2 = 2/3.
    sched = one_segment(2 / 3, 2.0)
    traj = Trajectory([0.0, 2.0], [[0.0, 1.0, -1.0, 1 / 3, 0.0, 0.0]])
    report = to.verify(sched.problem, Plan(sched, [traj], smoother="none", continuous=False))
    assert report.ok, report.summary()
    assert report.figures["min_speed_mps"] == pytest.approx(0.0, abs=1e-12)


def two_segments() -> Schedule:
    # two 1 m segments at 0.5 m/s: entry times 0, 2, 4 s
    p = Problem((unit_vehicle("a", 2),))
    return schedule(p, [0.5, 0.5])


def test_a_trajectory_that_does_not_keep_a_segment_time():
    # s(t) = t^2/8 covers [0, 4] s and 0 -> 2 m, but at tau_1 = 2 s it is at 0.5 m, not 1 m.
    sched = two_segments()
    traj = Trajectory([0.0, 4.0], [[0.0, 0.0, 1 / 8, 0.0, 0.0, 0.0]])
    report = to.verify(sched.problem, Plan(sched, [traj], smoother="none", continuous=False))
    assert kinds(report) == ["kept_time"]
    v = report.violations[0]
    assert (v.vehicle, v.segment) == ("a", 1)
    assert v.value == pytest.approx(0.5 - 1.0, abs=1e-12)
    # and the straight line s = t/2 keeps both times
    good = Trajectory([0.0, 4.0], [[0.0, 0.5, 0.0, 0.0, 0.0, 0.0]])
    assert to.verify(sched.problem, Plan(sched, [good], smoother="none", continuous=False)).ok


def test_pieces_that_do_not_cover_the_schedule():
    # the schedule runs [0, 4] s; pieces on [0, 3] s stop short of the arrival
    sched = two_segments()
    traj = Trajectory([0.0, 3.0], [[0.0, 2 / 3, 0.0, 0.0, 0.0, 0.0]])
    report = to.verify(sched.problem, Plan(sched, [traj], smoother="none", continuous=False))
    assert kinds(report) == ["coverage"]
    assert "do not cover [0.000000, 4.000000] s" in report.violations[0].message


def test_continuity_and_boundary_states_are_checked_only_for_a_continuous_plan():
    # The piecewise-linear s(t) at 0.5 m/s: v jumps from 0 (v0) to 0.5 at the start and
    # from 0.5 to 0 at the end, and is continuous at the inner knot t = 2 s.
    sched = two_segments()
    raw = linear_plan(sched)
    assert to.verify(sched.problem, raw).ok
    report = to.verify(sched.problem, raw.with_(continuous=True))
    assert kinds(report) == ["boundary", "boundary"]
    start, end = (v.message for v in report.violations)
    assert "starts at v = 0.5 m/s" in start
    assert "does not end at rest (v = 0.5 m/s" in end


def test_a_speed_jump_at_an_inner_knot():
    # Rest-to-rest would need a quintic; here only the jump matters: two linear pieces at
    # 1/3 then 2/3 m/s (1 m in 3 s, then 1 m in 1.5 s), speed jump 1/3 m/s at t = 3 s.
    p = Problem((unit_vehicle("a", 2),))
    sched = schedule(p, [1 / 3, 2 / 3])
    plan = linear_plan(sched).with_(continuous=True)
    report = to.verify(p, plan)
    jumps = [v for v in report.violations if v.kind == "continuity"]
    assert len(jumps) == 1
    assert jumps[0].value == pytest.approx(1 / 3, rel=1e-9)
    assert "speed jumps" in jumps[0].message and "t = 3.000000 s" in jumps[0].message


def test_limit_exceedances_are_not_safety_violations():
    # FixFix rest to rest over L = 1 m in T = 2 s: s = L (10 u^3 - 15 u^4 + 6 u^5), u = t/T,
    # coefficients [0, 0, 0, 10/8, -15/16, 6/32]. Peak |a| = (10 / sqrt 3) L / T^2 at
    # u = (3 - sqrt 3)/6: 1.4433757 m/s²; peak |j| = 60 L / T^3 = 7.5 m/s³ at both ends.
    sched = one_segment(1.0, 2.0, a_max_mps2=1.0, j_max_mps3=5.0)
    traj = Trajectory([0.0, 2.0], [[0.0, 0.0, 0.0, 1.25, -0.9375, 0.1875]])
    report = to.verify(sched.problem, Plan(sched, [traj], smoother="paper"))
    assert report.ok and not report.limits_ok and bool(report)
    assert kinds(report) == ["limit_a", "limit_j"]
    a, j = report.limit_violations
    assert a.value == pytest.approx(10 / np.sqrt(3) / 4, rel=1e-12) and a.limit == 1.0
    assert j.value == pytest.approx(7.5, rel=1e-12) and j.limit == 5.0
    assert report.safety_violations == ()
    assert report.figures["peak_abs_a_mps2"]["a"] == pytest.approx(10 / np.sqrt(3) / 4)
    assert report.figures["peak_abs_j_mps3"]["a"] == pytest.approx(7.5)
    assert set(TRAJECTORY_CHECKS) <= set(report.checks)
    # within the limits (a_max 1.5 > 1.443, j_max 8 > 7.5): nothing to report
    sched2 = one_segment(1.0, 2.0, a_max_mps2=1.5, j_max_mps3=8.0)
    report2 = to.verify(sched2.problem, Plan(sched2, [traj], smoother="paper"))
    assert report2.ok and report2.limits_ok and report2.violations == ()


# ---- plans from the façade, stored times, geometry ------------------------------------------


def test_stored_times_are_checked_against_the_speeds():
    sched = two_segments()
    good = linear_plan(sched).with_(stored_times_s=(np.array([0.0, 2.0, 4.0]),))
    report = to.verify(sched.problem, good)
    assert report.ok and "stored_times" in report.checks
    bad = good.with_(stored_times_s=(np.array([0.0, 2.001, 4.0]),))
    report = to.verify(sched.problem, bad)
    assert kinds(report) == ["times"] and report.violations[0].vehicle == "a"


def test_footprints_that_meet_in_the_plane():
    # The formats.md example without its conflict: agv1 drives y = 0 from x = -3, agv2 drives
    # x = 0 from y = -3, both at 1 m/s from t = 0: both are at the origin at t = 3 s, so the
    # footprint distance is 0 - 2 * 0.4 = -0.8 m (the verifier's figure is a lower bound within
    # its 0.01 m tolerance).
    vehicles = (unit_vehicle("agv1", 6), unit_vehicle("agv2", 6))
    geometry = Geometry(
        0.4,
        {
            "agv1": PathGeometry(np.array([0.0, 6.0]), np.array([-3.0, 3.0]), np.zeros(2)),
            "agv2": PathGeometry(np.array([0.0, 6.0]), np.zeros(2), np.array([-3.0, 3.0])),
        },
    )
    p = Problem(vehicles, geometry=geometry)
    report = to.verify(p, linear_plan(schedule(p, [1.0] * 12)))
    assert "distance" in report.checks
    assert kinds(report) == ["distance"]
    assert -0.81 <= report.figures["min_distance_m"] <= -0.8 + 1e-9
    # agv2 released 2 s later: on [2, 6] s agv1 is at (t - 3, 0) and agv2 at (0, t - 5), at
    # distance sqrt((t-3)^2 + (t-5)^2), least at t = 4 s: sqrt 2; outside it they are >= 3 m
    # apart. Footprint distance sqrt 2 - 0.8 m.
    q = p.replace_vehicles((vehicles[0], unit_vehicle("agv2", 6, release=2.0)))
    report = to.verify(q, linear_plan(schedule(q, [1.0] * 12)))
    assert report.ok
    assert report.figures["min_distance_m"] == pytest.approx(np.sqrt(2) - 0.8, abs=0.011)


def test_plans_of_the_facade_pass_and_list_every_check():
    p = crossing()
    plan = to.plan(p, "lp", "paper")
    report = to.verify(p, plan)
    assert report.ok
    assert report.checks == SCHEDULE_CHECKS + TRAJECTORY_CHECKS


# ---- Report ---------------------------------------------------------------------------------


def test_report_ok_limits_ok_and_summary():
    empty = Report()
    assert empty.ok and empty.limits_ok and bool(empty)
    assert empty.summary() == "valid (0 checks: )"
    limit = Violation("limit_a", "vehicle 'a': too fast", vehicle="a", value=2.0, limit=1.0)
    lim = Report((limit,), ("speed_bounds", "limits"))
    assert lim.ok and not lim.limits_ok
    assert lim.summary() == "1 violation(s):\n  - vehicle 'a': too fast"
    assert lim.summary(limits=False) == (
        "valid (2 checks: speed_bounds, limits); 1 limit exceedance(s)"
    )
    bad = Report(
        tuple(Violation("overlap", f"zone {c}", conflict=c) for c in range(3)) + (limit,),
        ("zones",),
    )
    assert not bad.ok and not bool(bad) and not bad.limits_ok
    assert len(bad.safety_violations) == 3 and bad.limit_violations == (limit,)
    assert bad.summary(2) == "4 violation(s):\n  - zone 0\n  - zone 1\n  ... and 2 more"
    assert bad.summary(limits=False) == "3 violation(s):\n  - zone 0\n  - zone 1\n  - zone 2"
    assert str(limit) == "vehicle 'a': too fast"
