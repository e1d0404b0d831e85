"""The drivable pipeline's gate clearance (``TMS(clearance_time_s="auto")``, issue 21): a
second vehicle's plan keeps it far enough from its zone gate, while the gate is closed, to
stop there; and the drivable closed loop on physical vehicles stays within the limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.sim.traces import crossing_itineraries
from traffic_opt.errors import ProblemError
from traffic_opt.kinematics import stopping_distance
from traffic_opt.sim import SimConfig, Simulation, make_tasks, mission_layout
from traffic_opt.tms import TMS, VehicleState
from traffic_opt.tms.horizon import gate_clearance_s


def test_gate_clearance_by_hand():
    """Jerk-limited stop from v at A = 1 m/s², j = 2 m/s³ (v ≥ A²/j = 0.5 m/s): the
    deceleration ramps up in A/j = 0.5 s, is held, and ramps down in 0.5 s; the distance is
    v²/2A + vA/2j. At 1.5 m/s: 1.125 + 0.375 = 1.5 m, i.e. 1.0 s at 1.5 m/s; at 1 m/s:
    0.5 + 0.25 = 0.75 m, 0.75 s. Without a jerk limit v/2A: 0.75 s at 1.5 m/s."""
    assert gate_clearance_s(1.5, 1.0, 2.0) == pytest.approx(1.0, rel=1e-12)
    assert gate_clearance_s(1.0, 1.0, 2.0) == pytest.approx(0.75, rel=1e-12)
    assert gate_clearance_s(1.5, 1.0, None) == pytest.approx(0.75, rel=1e-12)
    assert gate_clearance_s(0.0, 1.0, 2.0) == 0.0
    # the safe-set condition it encodes: at d / v before the entry the stop just fits
    v = 1.2
    c = gate_clearance_s(v, 1.0, 2.0)
    assert v * c == pytest.approx(float(stopping_distance(v, 0.0, 1.0, 2.0)), rel=1e-12)


def _tick(tms, its):
    states = [VehicleState(v, it, 0.0) for v, it in its.items()]
    assert tms.tick(0.0, states).ok
    return tms.active.plan


def test_the_drivable_pipeline_plans_with_the_gate_clearance():
    """The crossing's vehicles have v_max = 1.5 m/s, so the drivable tick's problem has the
    1.0 s derived above; the plan's second vehicle enters at least that long after the
    first has left. The paper pipeline keeps the paper's 0; a number is used as it is."""
    rm, its = crossing_itineraries()
    plan = _tick(TMS(rm, pipeline="drivable"), its)
    problem = plan.schedule.problem
    top = max(float(np.max(v.v_max_mps)) for v in problem.vehicles)
    assert top == pytest.approx(1.5)
    assert problem.clearance_time_s == pytest.approx(1.0, rel=1e-12)
    times = plan.schedule.times_s[problem.conflict_time_indices()]  # (C, 2, 2): entry, exit
    gap = np.maximum(times[:, 1, 0] - times[:, 0, 1], times[:, 0, 0] - times[:, 1, 1])
    assert problem.n_conflicts and np.all(gap >= 1.0 - 1e-9)
    assert _tick(TMS(rm), its).schedule.problem.clearance_time_s == 0.0
    own = _tick(TMS(rm, pipeline="drivable", clearance_time_s=0.3), its)
    assert own.schedule.problem.clearance_time_s == 0.3
    with pytest.raises(ProblemError, match="clearance_time_s"):
        TMS(rm, pipeline="drivable", clearance_time_s="gate")


def _within(result):
    ticks = [t for t in result.ticks if t.n_vehicles]
    return sum(t.ok and t.status == "optimal" for t in ticks), len(ticks)


def test_drivable_closed_loop_on_the_crossing_is_within_the_limits():
    """Physical vehicles (a_max 1 m/s², j_max 2 m/s³) drive every plan of the drivable
    loop: every tick's plan is within the limits, the vehicles never lag behind them (so
    they drove them exactly), nothing collides, and the mission completes."""
    rm, its = crossing_itineraries()
    tms = TMS(rm, pipeline="drivable")
    cfg = SimConfig(t_max_s=120.0, record_every_s=None)
    r = Simulation.from_itineraries(rm, its, tms=tms, config=cfg).run()
    assert r.completed and r.execution == "physical"
    within, n = _within(r)
    assert n > 10 and within == n and r.failed_ticks == 0
    assert r.driven_peak_a_mps2 <= 1.0 + 1e-6 and r.driven_peak_j_mps3 <= 2.0 + 1e-6
    assert r.max_lag_s < 1e-9 and not r.monitor.collisions


@pytest.mark.slow
def test_gate_clearance_keeps_a_small_mission_within_the_limits():
    """Two physical AGVs, two pallets (about 20 s of computing): with the gate clearance
    at least 97 % of the ticks are within the limits and the vehicles lag at most 0.5 s;
    without it (``clearance_time_s=0``) fewer are (measured: 276 against 249 of 282), and
    both complete the mission without collision."""
    out = {}
    for clearance in ("auto", 0.0):
        layout = mission_layout(2, n_aisles=3, n_loading_gates=1)
        tasks = make_tasks(layout, 2, seed=4, load_s=2.0, unload_s=2.0)
        tms = TMS(layout.roadmap, pipeline="drivable", clearance_time_s=clearance)
        cfg = SimConfig(t_max_s=600.0, record_every_s=None)
        r = Simulation(layout, tasks, 2, tms=tms, config=cfg).run()
        assert r.completed and math.isfinite(r.mission_time_s) and not r.monitor.collisions
        out[clearance] = (*_within(r), r.max_lag_s)
    within, n, lag = out["auto"]
    assert within >= 0.97 * n and lag < 0.5
    assert out[0.0][0] < within


def test_a_tick_without_a_feasible_order_drops_the_gate_clearance_first(wh):
    """A cruises at 1.5 m/s inside a 0.5 m zone (it goes first, and leaves it at 0.5/1.5 =
    0.33 s); B moves at 1 m/s 1 m before it and cannot wait (v_min = 1 m/s): it enters by
    1.0 s. With the 1.0 s gate clearance B could enter at 1.33 s at the earliest: no order is
    feasible. Without it B may enter 0.67 s after A has left, cruising, within the limits:
    the drivable pipeline plans that (keeping the kinematic rows); the paper pair fails."""
    from traffic_opt.errors import InfeasibleError
    from traffic_opt.problem import Conflict, Problem, Vehicle
    from traffic_opt.tms.horizon import Horizon

    rm, _ = wh
    lim = {"a_max_mps2": 1.0, "j_max_mps3": 2.0}
    a = Vehicle("A", [0.5, 4.0, 4.0], [0.05] * 3, [1.5] * 3, v0_mps=1.5, **lim)
    b = Vehicle("B", [1.0, 0.5, 4.0], [1.0, 0.05, 0.05], [1.5] * 3, v0_mps=1.0, **lim)
    p = Problem((a, b), (Conflict(("A", "B"), ((0, 0), (1, 1))),), 1.0)
    h = Horizon(p, (("A", "B", "a", "b", 0, 1),), np.zeros(2), None)
    plan = TMS(rm, pipeline="drivable").plan(h)
    assert plan.extra.get("gate_clearance_dropped") and "kinematic_rows_dropped" not in plan.extra
    assert plan.schedule.problem.clearance_time_s == 0.0 and plan.status == "optimal"
    t_a, t_b = plan.schedule.vehicle_times(0), plan.schedule.vehicle_times(1)
    assert t_a[1] <= t_b[1] <= 1.0 + 1e-9  # A leaves first, B enters by 1 s
    with pytest.raises(InfeasibleError):
        TMS(rm).plan(h)
