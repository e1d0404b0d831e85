"""The smoothers and the Trajectory type: contracts shared by paper, spline and none."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from traffic_opt import Problem, ProblemError, Schedule, SmootherResult, Vehicle, smoothing
from traffic_opt.smoothing import Smoother
from traffic_opt.smoothing.metrics import first_order_peak_accel
from traffic_opt.smoothing.paper import PaperSmoother
from traffic_opt.smoothing.spline import SplineSmoother
from traffic_opt.trajectory import Trajectory


def make_schedule(seed=0, n_vehicles=4, n_segments=12, wait_share=0.15, v0=0.0, a0=0.0, **limits):
    rng = np.random.default_rng(seed)
    vehicles, speeds = [], []
    for i in range(n_vehicles):
        L = rng.uniform(0.7, 1.3, n_segments)
        sp = rng.uniform(0.4, 1.5, n_segments)
        wait = rng.random(n_segments) < wait_share
        sp[wait] = rng.uniform(0.02, 0.08, wait.sum())
        vehicles.append(
            Vehicle(
                f"v{i}",
                length_m=L,
                v_min_mps=np.full(n_segments, 0.01),
                v_max_mps=np.full(n_segments, 1.5),
                release_time_s=float(i),
                v0_mps=v0,
                a0_mps2=a0,
                **limits,
            )
        )
        speeds.append(sp)
    return Schedule(Problem(tuple(vehicles)), "optimal", speed_mps=np.concatenate(speeds))


# ---- registry -------------------------------------------------------------------------------


def test_registry():
    assert smoothing.available() == ["none", "paper", "spline", "zone_spline"]
    assert smoothing.get("paper") is PaperSmoother
    assert smoothing.get("spline") is SplineSmoother
    with pytest.raises(KeyError, match="known: none, paper, spline"):
        smoothing.get("bogus")
    with pytest.raises(ValueError, match="already registered"):
        smoothing.register("paper", PaperSmoother)
    with pytest.raises(TypeError):
        smoothing.register("x", object)
    with smoothing.registered("mine", "traffic_opt.smoothing.paper:PaperSmoother"):
        assert smoothing.get("mine") is PaperSmoother
    assert "mine" not in smoothing.available()
    smoothing.register("mine", PaperSmoother)
    smoothing.unregister("mine")
    with pytest.raises(KeyError, match="no smoother named 'mine'"):
        smoothing.unregister("mine")


def test_params_and_flags():
    sm = SplineSmoother(subdivisions=8)
    assert sm.get_params() == {
        "subdivisions": 8,
        "limits": True,
        "limit_subdivisions": 8,
        "solver": "clarabel",
        "time_limit_s": None,
        "work_limit": None,
    }
    assert "subdivisions=8" in repr(sm)
    assert PaperSmoother.continuous and SplineSmoother.continuous
    assert not smoothing.get("none").continuous


# ---- contracts of every smoother ------------------------------------------------------------


@pytest.mark.parametrize("name", ["paper", "spline", "none"])
@pytest.mark.parametrize("seed, v0, a0", [(0, 0.0, 0.0), (1, 0.8, 0.3)])
def test_contract(name, seed, v0, a0):
    s = make_schedule(seed, v0=v0, a0=a0)
    sm = smoothing.get(name)()
    trajs = sm.trajectories(s)
    p = s.problem
    assert len(trajs) == p.n_vehicles
    for i, (veh, traj) in enumerate(zip(p.vehicles, trajs)):
        tau = s.vehicle_times(i)
        # every segment time is a knot (to 1e-9 relative) and s(τ_k) is the segment start
        idx = np.searchsorted(traj.knots_s, tau)
        idx = np.clip(idx, 0, traj.knots_s.size - 1)
        np.testing.assert_allclose(traj.knots_s[idx], tau, rtol=1e-9)
        np.testing.assert_allclose(traj(tau), veh.segment_start_m, atol=1e-9)
        assert traj.t_start == tau[0] and traj.t_end == pytest.approx(tau[-1], rel=1e-12)
        if not sm.continuous:
            continue
        assert traj(tau[0], 1) == pytest.approx(v0, abs=1e-12)
        assert traj(tau[0], 2) == pytest.approx(a0, abs=1e-12)
        for der in (1, 2):  # at rest at the end (evaluated on the last piece)
            k, h = traj.n_pieces - 1, traj.durations_s[-1]
            assert np.polyval(np.polyder(traj.coeffs[k][::-1], der), h) == pytest.approx(
                0, abs=1e-8
            )
        # s, v, a continuous at every interior knot
        h = traj.durations_s[:-1]
        for der in range(3):
            left = np.array(
                [np.polyval(np.polyder(c[::-1], der), d) for c, d in zip(traj.coeffs[:-1], h)]
            )
            right = traj(traj.knots_s[1:-1], der)
            np.testing.assert_allclose(left, right, atol=1e-8 * max(1.0, veh.path_length_m))
        assert traj.range(1)[0] >= -1e-9


@pytest.mark.parametrize("name", ["paper", "spline", "none"])
def test_smooth_returns_a_result_and_keeps_no_state(name):
    s = make_schedule(2)
    sm = smoothing.get(name)()
    before = dict(vars(sm))
    res = sm.smooth(s)
    assert isinstance(res, SmootherResult) and res.continuous == sm.continuous
    assert not res.timed_out and len(res.trajectories) == s.problem.n_vehicles
    assert (res.info is None) == (name == "none")
    assert vars(sm) == before  # no call state on the instance
    for a, b in zip(sm.trajectories(s), res.trajectories):  # the convenience: the same
        np.testing.assert_array_equal(a.coeffs, b.coeffs)


def test_a_smoother_with_only_trajectories_still_works():
    class Legacy(Smoother):
        name = "legacy"
        continuous = False

        def __init__(self):
            pass

        def trajectories(self, schedule):
            return smoothing.get("none")().trajectories(schedule)

    res = Legacy().smooth(make_schedule(0))
    assert res.info is None and not res.continuous and len(res.trajectories) == 4
    with pytest.raises(NotImplementedError):
        Smoother().smooth(make_schedule(0))


@pytest.mark.parametrize("seed", range(5))
def test_spline_never_worse_than_paper(seed):
    s = make_schedule(seed, n_vehicles=3, n_segments=15, v0=0.3 * (seed % 2))
    paper = PaperSmoother().trajectories(s)
    res = SplineSmoother().smooth(s)
    spline = res.trajectories
    for tp, ts, info in zip(paper, spline, res.info):
        assert ts.jerk_cost() <= tp.jerk_cost() * (1 + 1e-12)
        assert info.jerk_cost == pytest.approx(ts.jerk_cost())
        assert info.paper_jerk_cost == pytest.approx(tp.jerk_cost())
        assert ts.range(1)[0] >= -1e-9
    # and on these schedules it is a real improvement
    assert sum(t.jerk_cost() for t in spline) < 0.8 * sum(t.jerk_cost() for t in paper)


def _with_limits(schedule, a_max):
    vs = [
        Vehicle(
            v.id,
            v.length_m,
            v.v_min_mps,
            v.v_max_mps,
            v.release_time_s,
            v.v0_mps,
            v.a0_mps2,
            a_max_mps2=float(a),
        )
        for v, a in zip(schedule.problem.vehicles, a_max)
    ]
    return Schedule(Problem(tuple(vs)), "optimal", speed_mps=schedule.speed_mps)


def test_spline_limits_met_when_possible():
    s0 = make_schedule(3, n_vehicles=2, wait_share=0.0)
    free = SplineSmoother(limits=False).smooth(s0)
    p_free = np.array([i.peak_abs_a_mps2 for i in free.info])
    # the smallest reachable peak with these segment times: an impossible limit, relaxed
    tight = SplineSmoother().smooth(_with_limits(s0, 1e-3 * p_free))
    p_min = np.array([i.peak_abs_a_mps2 for i in tight.info])
    assert np.all(p_min < p_free * (1 - 1e-3))
    a_max = 0.5 * (p_min + p_free)  # reachable, and below the unconstrained peak
    res = SplineSmoother().smooth(_with_limits(s0, a_max))
    for traj, info, lim, fi in zip(res.trajectories, res.info, a_max, free.info):
        assert info.status == "optimal" and info.source == "spline"
        assert traj.peak_abs(2) <= lim * (1 + 1e-6)
        assert info.a_excess_mps2 == 0.0 and np.isnan(info.j_excess_mps3)
        assert info.jerk_cost >= fi.jerk_cost * (1 - 1e-9)  # the limit costs jerk


def test_spline_limits_relaxed_when_impossible():
    s = make_schedule(4, n_vehicles=2, a_max_mps2=0.01, j_max_mps3=0.01)
    res = SplineSmoother().smooth(s)
    for traj, info in zip(res.trajectories, res.info):
        assert info.status == "limits_relaxed" and info.source == "spline"
        assert info.a_excess_mps2 > 0 and info.j_excess_mps3 > 0
        assert info.a_excess_mps2 == pytest.approx(traj.peak_abs(2) - 0.01)
        assert traj.range(1)[0] >= -1e-9


# ---- Trajectory -----------------------------------------------------------------------------


def _traj():
    s = make_schedule(7, n_vehicles=1)
    return PaperSmoother().trajectories(s)[0]


def test_trajectory_evaluation_outside_and_inside():
    t = _traj()
    assert t(t.t_start - 5) == t.coeffs[0, 0] and t(t.t_start - 5, 1) == 0
    assert t(t.t_end + 5) == pytest.approx(t.s_end_m) and t(t.t_end + 5, 2) == 0
    x = np.linspace(t.t_start, t.t_end, 7)
    assert t(x).shape == (7,) and t(x.reshape(7, 1), 3).shape == (7, 1)
    with pytest.raises(ValueError):
        t(0.0, 6)


def test_peak_abs_and_jerk_cost_are_exact():
    t = _traj()
    u = np.linspace(0.0, 1.0, 2001)
    for der in (1, 2, 3, 4, 5):
        # sample every piece on its own closed interval (derivatives ≥ 3 jump at knots)
        sampled = max(
            np.abs(np.polyval(np.polyder(c[::-1], der), u * h)).max()
            for c, h in zip(t.coeffs, t.durations_s)
        )
        assert t.peak_abs(der) >= sampled * (1 - 1e-12)
        assert t.peak_abs(der) == pytest.approx(sampled, rel=1e-3)
    ref = sum(
        quad(lambda u, k=k: t(u, 3) ** 2, t.knots_s[k], t.knots_s[k + 1], limit=200)[0]
        for k in range(t.n_pieces)
    )
    assert t.jerk_cost() == pytest.approx(ref, rel=1e-9)


def test_json_roundtrip_and_errors():
    t = _traj()
    doc = t.to_json()
    assert set(doc[0]) == {"t0", "t1", "coeffs"}
    back = Trajectory.from_json(doc, "vehicles[0].trajectory")
    np.testing.assert_array_equal(back.knots_s, t.knots_s)
    np.testing.assert_array_equal(back.coeffs, t.coeffs)
    path = "vehicles[2].trajectory"
    bad_cases = {
        "x": path,
        (): path,
        "coeffs-short": f"{path}[5].coeffs",
        "coeffs-nan": f"{path}[5].coeffs",
        "t1": f"{path}[5].t1",
        "gap": f"{path}[5].t0",
        "missing": f"{path}[5].t0",
    }
    for case, where in bad_cases.items():
        pieces = [dict(p) for p in doc]
        if case == "x":
            pieces = "x"
        elif case == ():
            pieces = []
        elif case == "coeffs-short":
            pieces[5]["coeffs"] = [0.0] * 5
        elif case == "coeffs-nan":
            pieces[5]["coeffs"] = [float("nan")] * 6
        elif case == "t1":
            pieces[5]["t1"] = pieces[5]["t0"]
        elif case == "gap":
            pieces[5]["t0"] += 0.1
        elif case == "missing":
            del pieces[5]["t0"]
        with pytest.raises(ProblemError) as err:
            Trajectory.from_json(pieces, path)
        assert err.value.path == where, case


def test_trajectory_validation():
    with pytest.raises(ValueError):
        Trajectory([0.0, 1.0, 1.0], np.zeros((2, 6)))
    with pytest.raises(ValueError):
        Trajectory([0.0, 1.0], np.zeros((2, 6)))


# ---- metrics --------------------------------------------------------------------------------


def test_first_order_peak_accel_matches_simulation():
    veh = Vehicle(
        "a", length_m=[1.0, 1.0, 2.0], v_min_mps=[0.1] * 3, v_max_mps=[2.0] * 3, v0_mps=0.3
    )
    s = Schedule(Problem((veh,)), "optimal", speed_mps=np.array([1.0, 0.2, 1.5]))
    tau = s.vehicle_times(0)
    dt = 2e-5
    t = np.arange(0.0, tau[-1] + 1.0, dt)
    ref = np.select([t < tau[1], t < tau[2], t < tau[3]], [1.0, 0.2, 1.5], 0.0)
    u = np.empty_like(t)
    u[0] = 0.3
    for k in range(1, t.size):  # explicit Euler, independent of the closed form
        u[k] = u[k - 1] + dt * (ref[k - 1] - u[k - 1]) / 0.2
    peak = first_order_peak_accel(s, tau_s=0.2)
    assert peak.shape == (1,)
    assert peak[0] == pytest.approx(np.abs(np.diff(u) / dt).max(), rel=1e-3)
