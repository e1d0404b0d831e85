"""The drivable closed loop does not depend on the machine's speed (issue 21): the same seed
gives the same mission, plan for plan, when the clock runs 50 times faster than the work
and every spline QP solve sleeps (a loaded machine). With the wall-clock budget it had
before (``smoother_options={"time_limit_s": 0.25}``) the two runs differ: the budget then
cuts the spline's rounds in the slowed run."""

from __future__ import annotations

import time

import numpy as np

from tests.sim.traces import crossing_itineraries
from traffic_opt.sim import Disturbance, Disturbances, SimConfig, Simulation
from traffic_opt.smoothing import spline_qp
from traffic_opt.tms import TMS


def _mission(smoother_options=None):
    """The shared crossing (A and B, B first), physical vehicles, with B stopped for 1.5 s
    just before the crossing and A slowed to half its speed later (so that ticks also plan
    from delayed, braking states, without a continuation); every tick's plan is kept."""
    rm, its = crossing_itineraries()
    dist = Disturbances((Disturbance("B", 3.0, 4.5, 0.0), Disturbance("A", 7.0, 9.0, 0.5)))
    tms = TMS(rm, pipeline="drivable", smoother_options=smoother_options)
    plans = []
    tick = tms.tick

    def keep(t_s, states):
        rec = tick(t_s, states)
        if rec.n_vehicles:
            plans.append((t_s, rec.ok, None if not rec.ok else tms.active.plan))
        return rec

    tms.tick = keep
    cfg = SimConfig(t_max_s=20.0, record_every_s=0.5)  # the disturbed part
    result = Simulation.from_itineraries(rm, its, tms=tms, disturbances=dist, config=cfg).run()
    return result, plans


def _same(a, b):
    (ra, pa), (rb, pb) = a, b
    assert len(pa) == 21 and sum(p is None for _, _, p in pa) == 0  # ticks at 0, 1, ..., 20 s
    assert ra.positions == rb.positions  # every logged (t, vehicle, x, y, v, a, j, lag)
    assert len(pa) == len(pb)
    for (ta, oka, x), (tb, okb, y) in zip(pa, pb):
        assert ta == tb and oka == okb
        if x is None:
            continue
        np.testing.assert_array_equal(x.schedule.speed_mps, y.schedule.speed_mps)
        assert [i.status for i in x.smoother_info] == [i.status for i in y.smoother_info]
        for u, w in zip(x.trajectories, y.trajectories):
            np.testing.assert_array_equal(u.coeffs, w.coeffs)


def test_same_seed_same_mission_under_a_slowed_clock(monkeypatch):
    quiet = _mission()
    assert not quiet[0].monitor.collisions and quiet[0].failed_ticks == 0
    assert any(p.status == "limits_exceeded" for _, _, p in quiet[1])  # a hard tick or two

    real_clock, real_solve = time.perf_counter, spline_qp.solve_qp
    t0 = real_clock()

    def loaded_clock():  # every second of work looks like 50
        return t0 + 50.0 * (real_clock() - t0)

    def slow_solve(*args, **kwargs):
        time.sleep(0.002)
        return real_solve(*args, **kwargs)

    monkeypatch.setattr(time, "perf_counter", loaded_clock)
    monkeypatch.setattr(spline_qp, "solve_qp", slow_solve)
    loaded = _mission()
    _same(quiet, loaded)
