"""Closed-loop simulation: safety under disturbances, missions, the safety monitor."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tests.sim.traces import crossing_itineraries, zone_occupancy
from traffic_opt.geometry.routing import shortest_route
from traffic_opt.kinematics import rest_to_rest_time
from traffic_opt.sim import (
    Disturbance,
    Disturbances,
    SafetyMonitor,
    SimConfig,
    Simulation,
    make_tasks,
    mission_layout,
    random_disturbances,
)
from traffic_opt.tms import TMS, zone_table


@pytest.fixture(scope="module")
def crossing():
    """Two vehicles whose routes cross once; B is planned first, A enters ~1 s after."""
    return crossing_itineraries()


def _run(rm, its, *, period_s=1.0, hold=True, disturbances=None, coordinate=True,
         ideal=False):
    tms = TMS(rm, period_s=period_s, coordinate=coordinate)
    return Simulation.from_itineraries(rm, its, tms=tms, disturbances=disturbances,
                                       config=SimConfig(hold=hold, trace=True,
                                                        ideal=ideal)).run()


def test_delay_of_the_first_vehicle_keeps_the_crossing_safe(crossing):
    rm, its = crossing
    tms = TMS(rm)
    zones = zone_table([its["A"], its["B"]], rm, tms.proximity)
    assert len(zones) == 1
    base = _run(rm, its)
    first = base.ticks and zone_occupancy(base, its, zones[0])
    assert first["B"][1] < first["A"][0]  # undisturbed: B crosses first
    # B stops for 6 s while it is in the zone, just before A's planned entry.
    stop = Disturbances((Disturbance("B", 5.0, 6.0, 0.0),))
    for period in (1.0, 5.0):
        r = _run(rm, its, period_s=period, disturbances=stop)
        occ = zone_occupancy(r, its, zones[0])
        assert r.completed and not r.monitor.collisions
        assert occ["B"][1] < occ["A"][0], occ  # valid order: B leaves before A enters
        assert r.mission_time_s > base.mission_time_s
    # Without the local controllers' hold, the 5 s plan lets A into the occupied zone.
    bad = _run(rm, its, period_s=5.0, hold=False, disturbances=stop)
    occ = zone_occupancy(bad, its, zones[0])
    assert occ["A"][0] < occ["B"][1]
    assert bad.monitor.collisions


def test_monitor_flags_a_collision_when_the_planner_is_disabled(crossing):
    rm, its = crossing
    stop = Disturbances((Disturbance("B", 5.0, 6.0, 0.0),))  # B stands in the crossing
    # ideal vehicles: the physical ones lag behind the plans (A arrives after B has gone)
    r = _run(rm, its, coordinate=False, disturbances=stop, ideal=True)
    assert r.monitor.collisions
    c = r.monitor.collisions[0]
    assert set(c.vehicles) == {"A", "B"} and c.min_distance_m < 0
    assert not _run(rm, its, disturbances=stop, ideal=True).monitor.collisions
    assert not _run(rm, its, disturbances=stop).monitor.collisions


def test_small_warehouse_mission_completes_each_task_once():
    layout = mission_layout(3, n_aisles=6, n_loading_gates=2)
    tasks = make_tasks(layout, 5, seed=1, load_s=3.0, unload_s=3.0)
    ids = ["agv0", "agv1", "agv2"]
    dist = random_disturbances(ids, 600, seed=3, rate_per_min=2.0)
    r = Simulation(layout, tasks, 3, disturbances=dist).run()
    assert r.completed and np.isfinite(r.mission_time_s)
    assert not r.monitor.collisions and not r.monitor.deadlocks
    done = [e[3] for e in r.events if e[2] == "done"]
    picked = [e[3] for e in r.events if e[2] == "picked"]
    assert sorted(done) == sorted(t.id for t in tasks) == sorted(picked)
    assert all(k.picked_s < k.done_s <= r.mission_time_s for k in r.tasks)
    assert all(actual >= nominal - 1e-6 for _, _, nominal, actual in r.dwell_times_s)
    assert r.summary()["tasks_done"] == 5
    assert r.failed_ticks == 0


def test_more_vehicles_finish_sooner():
    """Three vehicles finish before one vehicle could, by a hand bound on the one vehicle.

    One vehicle serves the four tasks in some order: from a home to the first pickup, each
    pickup to its drop, each drop to the next pickup, every leg from rest to rest (the dwells)
    and at least its shortest route's length, plus the 4 × (3 + 3) s of dwells. A leg of d
    metres takes at least max(d / v_max, the jerk-limited rest-to-rest time)
    (:func:`~traffic_opt.kinematics.rest_to_rest_time`); the bound is the least sum over the
    24 orders and the three homes (about 172 s here; simulated, one vehicle takes 386 s).
    """
    layout = mission_layout(3, n_aisles=6, n_loading_gates=2)
    tasks = make_tasks(layout, 4, seed=2, load_s=3.0, unload_s=3.0)
    rm = layout.roadmap

    def leg(a, b):
        d = shortest_route(rm, a, b).length_m if a != b else 0.0
        return max(d / 1.5, float(rest_to_rest_time(d, 1.0, 2.0)))  # v_max, a_max, j_max

    one_vehicle_s = 24.0 + min(
        leg(home, tasks[o[0]].pickup)
        + sum(leg(tasks[i].pickup, tasks[i].drop) for i in o)
        + sum(leg(tasks[i].drop, tasks[k].pickup) for i, k in itertools.pairwise(o))
        for home in layout.homes for o in itertools.permutations(range(4)))
    r = Simulation(layout, tasks, 3).run()
    assert r.completed and r.mission_time_s < one_vehicle_s


def test_monitor_geometry_and_deadlock():
    m = SafetyMonitor(0.5, deadlock_ticks=3)
    ids = ["a", "b", "c"]
    m.step(0.0, ids, np.array([[0.0, 0.0], [2.0, 0.0], [10.0, 0.0]]))
    m.step(0.1, ids, np.array([[0.0, 0.0], [0.8, 0.0], [10.0, 0.0]]))  # overlap 0.2 m
    m.step(0.2, ids, np.array([[0.0, 0.0], [3.0, 0.0], [10.0, 0.0]]))
    rep = m.report()
    assert len(rep.collisions) == 1
    c = rep.collisions[0]
    assert c.vehicles == ("a", "b") and c.min_distance_m == pytest.approx(-0.2)
    for k in range(3):
        stuck = m.tick(float(k), 0.0, True, ("a", "b"))
    assert stuck and m.report().deadlocks[0].vehicles == ("a", "b")
    assert not m.tick(3.0, 1.0, True, ())  # progress again


def test_disturbances_are_seeded_and_only_slow_down():
    ids = [f"v{k}" for k in range(4)]
    d1 = random_disturbances(ids, 300, seed=5, rate_per_min=2.0)
    d2 = random_disturbances(ids, 300, seed=5, rate_per_min=2.0)
    assert d1.events == d2.events and len(d1) > 0
    rates = np.array([d1.rate(ids, t) for t in np.arange(0, 300, 0.25)])
    assert rates.min() >= 0 and rates.max() <= 1 and rates.min() < 0.7
    e = Disturbance("v0", 10.0, 5.0, 0.0, ramp_s=1.0)
    d = Disturbances((e,))
    assert d.rate(ids, 9.9)[0] == 1.0 and d.rate(ids, 12.0)[0] == 0.0
    assert 0 < d.rate(ids, 10.5)[0] < 1


def test_cli_simulate_writes_the_outputs(tmp_path):
    import pandas as pd

    from traffic_opt.cli import main

    out = tmp_path / "run"
    code = main(["simulate", "--agvs", "2,1", "--pallets", "2", "--aisles", "3",
                 "--loading-gates", "1", "--seed", "1", "--out", str(out)])
    assert code == 0
    m = pd.read_csv(out / "missions.csv")
    assert list(m.n_agvs) == [1, 2]
    assert {"mission_time_s", "collisions", "deadlocks", "median_tick_ms",
            "max_tick_ms"} <= set(m.columns)
    assert (m.collisions == 0).all() and m.mission_time_s.notna().all()
    pos = pd.read_csv(out / "positions.csv")
    assert {"t", "vehicle", "x", "y", "v", "a"} <= set(pos.columns)
    assert (out / "fig5.png").stat().st_size > 1000


def test_cli_simulate_drivable_keeps_the_driven_acceleration_within_a_max(tmp_path):
    """``--drivable``: the accelerations the vehicles actually drove (the position log, every
    0.5 s) stay within the TMS's a_max = 1 m/s², even executed ideally; the default TMS's
    plans, executed ideally (``--ideal``), drive beyond it, and physically within it."""
    import pandas as pd

    from traffic_opt.cli import main

    peaks = {}
    for flag in (["--ideal"], ["--drivable", "--ideal"], []):
        out = tmp_path / "-".join(flag or ["physical"])
        code = main(["simulate", "--agvs", "2", "--pallets", "2", "--aisles", "3",
                     "--loading-gates", "1", "--seed", "1", "--disturbances", "0",
                     "--out", str(out), *flag])
        assert code == 0
        m = pd.read_csv(out / "missions.csv")
        assert (m.collisions == 0).all() and (m.tasks_done == 2).all()
        peaks[" ".join(flag)] = pd.read_csv(out / "positions.csv").a.abs().max()
    assert peaks["--drivable --ideal"] <= 1.0 * (1 + 1e-6) < peaks["--ideal"]
    assert peaks[""] <= 1.0 + 1e-9
    assert main(["simulate", "--agvs", "1", "--formulation", "qp", "--drivable",
                 "--out", str(tmp_path / "x")]) == 2


def test_animation_writes_a_gif(crossing, tmp_path):
    from traffic_opt.sim.animation import animate

    rm, its = crossing
    r = Simulation.from_itineraries(rm, its, config=SimConfig(record_every_s=1.0)).run()
    gif = tmp_path / "a.gif"
    assert animate(r, rm, gif, max_frames=4) == 4
    assert gif.stat().st_size > 1000
