"""Zone gates: the second vehicle of a zone stops before it until the first has left.

Hand numbers used below (a_max = 1 m/s², j_max = 2 m/s³): the jerk-limited stop from speed
``v ≥ a_max²/j_max = 0.5`` m/s at ``a = 0`` ramps to ``−a_max`` in ``a_max/j_max = 0.5`` s,
holds, and ramps back; it is point-symmetric about its middle, so it lasts
``T = v/a_max + a_max/j_max`` and covers ``v T / 2``: 1.5 m from 1.5 m/s, 0.75 m from 1 m/s.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from tests.sim.test_vehicle import DT, steps_plan
from tests.sim.traces import crossing_itineraries, zone_occupancy
from traffic_opt.errors import ProblemError
from traffic_opt.kinematics import stop_profile, stopping_distance
from traffic_opt.sim import Disturbance, Disturbances, SimConfig, Simulation
from traffic_opt.sim.vehicle import PhysicalVehicle, VehicleLimits
from traffic_opt.tms import GATE_MARGIN_M, TMS, zone_table

A_MAX, J_MAX = 1.0, 2.0


def hand_stop_m(v):
    """``v T / 2`` with ``T = v/a_max + a_max/j_max`` (for ``v ≥ 0.5`` m/s, ``a = 0``)."""
    return v * (v / A_MAX + A_MAX / J_MAX) / 2


def test_the_stopping_distance_is_the_hand_one_and_the_end_of_the_stop_profile():
    v = np.array([0.5, 1.0, 1.5])
    np.testing.assert_allclose(stopping_distance(v, 0.0, A_MAX, J_MAX), hand_stop_m(v))
    # other states: the end of the sampled profile (the same phases, integrated per phase)
    a = np.array([-1.0, 0.3, 0.0])
    sp, vp, _, _ = stop_profile(v, a, A_MAX, J_MAX, np.array([50.0]))
    np.testing.assert_allclose(stopping_distance(v, a, A_MAX, J_MAX), sp[:, 0])
    assert np.all(vp == 0.0)
    # from 1 m/s at −1 m/s²: hold −a_max until 0.25 m/s are left (the ramp up sheds a²/2j),
    # 0.75 s and 1·0.75 − 0.75²/2 = 0.46875 m, then the 0.5 s ramp from 0.25 m/s:
    # 0.25·0.5 − 1·0.5²/2 + 2·0.5³/6 = 1/24 m
    assert stopping_distance(1.0, -1.0, A_MAX, J_MAX) == pytest.approx(0.46875 + 1 / 24)
    # no jerk limit: v²/2A
    assert stopping_distance(1.5, 0.0, 2.5) == pytest.approx(1.5**2 / 5)


@pytest.mark.parametrize("gate_m", [5.0, 5.37])
def test_a_vehicle_on_its_plan_stops_at_a_closed_gate_and_goes_on_when_it_opens(gate_m):
    """A plan at 1.5 m/s and a gate ahead: the vehicle keeps the plan until its stop would
    no longer end before the gate (within one step of ``gate − 1.5 m``, the hand stop), then
    brakes within a_max and comes to rest at the gate (the furthest safe motion); opened,
    it drives on at the plan's speed, lagging by the time it stood."""
    veh = PhysicalVehicle(VehicleLimits(), v_mps=1.5)
    veh.set_plan(steps_plan([1.5], [10.0]), s0_m=0.0)
    veh.set_gates([gate_m])
    braked_at, peak = None, 0.0
    for _ in range(60):
        s_before = veh.s_m
        veh.step(DT)
        peak = max(peak, veh.peak_a_mps2)
        if braked_at is None and veh.a_mps2 < 0:
            braked_at = s_before
    assert gate_m - hand_stop_m(1.5) - 1.5 * DT <= braked_at <= gate_m - hand_stop_m(1.5)
    assert veh.v_mps == 0.0 and gate_m - 1e-6 <= veh.s_m <= gate_m + 1e-9
    assert peak <= A_MAX + 1e-9 and not veh.emergency
    veh.set_gates([])
    for _ in range(30):
        veh.step(DT)
    assert veh.v_mps == pytest.approx(1.5, abs=1e-3) and veh.s_m > gate_m + 2.0


def test_gate_braking_beyond_a_brake_is_refused():
    with pytest.raises(ProblemError, match="gate_brake_mps2"):
        PhysicalVehicle(VehicleLimits(a_brake_mps2=2.5), gate_brake_mps2=3.0)
    with pytest.raises(ProblemError, match="gate_brake_mps2"):
        SimConfig(gate_brake_mps2=-1.0)


@pytest.fixture(scope="module")
def crossing():
    rm, its = crossing_itineraries()
    return rm, its, zone_table([its["A"], its["B"]], rm, TMS(rm).proximity)[0]


@pytest.mark.parametrize("gate_brake", [None, 2.5])
def test_a_sudden_stop_inside_the_zone_holds_the_second_before_its_gate(crossing, gate_brake):
    """B crosses first (undisturbed: inside 6.5–9.4 s, A enters at 10.8 s: 1.4 s of slack).
    At 8.4 s, near the end of its crossing, B stops dead for 8 s (rate 0 within 1 s, an
    emergency stop). A approaches at up to 1.5 m/s with the default TMS (with the paper's
    boundary speeds), whose plans brake harder than a_max.

    Before the gates (main at 124ddcc, the hold a target clock only) A ran 0.17 m into the
    zone at 11.0 s while B stood inside until 18.1 s (``zone_occupancy``: A (11.0, 22.4),
    B (6.5, 18.1)). Now, from positions alone: A enters only after B has left, it is at rest
    while B stands, before its gate (``GATE_MARGIN_M`` before the entry) and at most the
    hand stop from its top speed, 1.5 m, before it; the monitor finds no collision."""
    rm, its, zone = crossing
    stop = Disturbances((Disturbance("B", 8.4, 8.0, 0.0, 1.0),))
    cfg = SimConfig(trace=True, record_every_s=0.1, gate_brake_mps2=gate_brake)
    # the paper's boundary speeds, for which the timings above were measured (the default's
    # cap_boundaries lets B cross sooner, before the stop at 8.4 s)
    tms = TMS(rm, smoother_options={"cap_boundaries": False})
    r = Simulation.from_itineraries(rm, its, tms=tms, disturbances=stop, config=cfg).run()
    assert r.completed and not r.monitor.collisions
    occ = zone_occupancy(r, its, zone)
    assert occ["B"][1] > 16.0  # B did stand inside
    assert occ["B"][1] < occ["A"][0]
    entry = its["A"].bounds_m[zone[2]]
    gate = entry - GATE_MARGIN_M
    trace = np.array([(t, s) for t, v, s in r.trace if v == "A"])
    standing = trace[(trace[:, 0] >= 12.0) & (trace[:, 0] <= 16.0), 1]
    assert np.ptp(standing) <= 1e-9  # at rest
    assert gate - hand_stop_m(1.5) <= standing[0] <= gate + 1e-9
    assert trace[trace[:, 0] <= occ["B"][1], 1].max() <= gate + 1e-9


def test_vehicles_weaker_than_the_commit_rule_are_warned_about(crossing):
    """The proof needs the vehicles' gate braking (a, j) no weaker than the TMS's commit rule:
    a vehicle the rule leaves second must still be able to stop before the zone."""
    rm, its, _ = crossing
    weak = SimConfig(t_max_s=1.0, vehicle=VehicleLimits(a_max_mps2=0.5, j_max_mps3=2.0))
    with pytest.warns(UserWarning, match="not guaranteed"):
        Simulation.from_itineraries(rm, its, tms=TMS(rm), config=weak).run()
    soft_tms = TMS(rm, a_max_mps2=None, j_max_mps3=None)
    with pytest.warns(UserWarning, match="commit rule is off"):
        Simulation.from_itineraries(rm, its, tms=soft_tms, config=SimConfig(t_max_s=1.0)).run()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Simulation.from_itineraries(rm, its, tms=TMS(rm), config=SimConfig(t_max_s=1.0)).run()
        strong = SimConfig(t_max_s=1.0, gate_brake_mps2=2.0)
        Simulation.from_itineraries(rm, its, tms=TMS(rm, brake_mps2=2.0), config=strong).run()
