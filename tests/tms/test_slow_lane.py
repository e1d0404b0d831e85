"""The default TMS (``lp`` + ``paper``) sets off from rest before a slow lane.

Under the paper's reading (§IV-B) a segment ends at the next segment's Step-1 speed. A
vehicle at rest at the start of a 0.2 m/s lane followed by a 1 m/s lane must then end the slow
segment at 1 m/s with a mean of 0.2 m/s: the FixFix quintic reverses, and the three-phase
piece stands still first and drives later. The TMS re-plans every period from that same
resting state, so it planned the same standstill again at every tick and the vehicle never
moved (the simulation reported a deadlock). The TMS therefore gives the paper smoother
``cap_boundaries=True``: a segment ends at most at its own bound.
"""

import math

import numpy as np
import pytest

import traffic_opt as to
from traffic_opt.geometry import Roadmap, segment_route, shortest_route
from traffic_opt.sim import SimConfig, Simulation
from traffic_opt.tms import TMS, Itinerary


def _forced(lengths, speeds):
    return to.Vehicle("a", lengths, speeds, speeds)  # v_min = v_max: one Step-1 answer


def test_capped_boundary_speed_by_hand():
    # 1 m at 0.2 m/s, then 9 m at 1 m/s: τ_1 = 5 s, τ_2 = 14 s whatever the smoother does.
    p = to.Problem((_forced([1.0, 9.0], [0.2, 1.0]),))
    paper = to.plan(p, "lp", "paper")
    capped = to.plan(p, "lp", "paper", smoother_options={"cap_boundaries": True})
    for plan in (paper, capped):
        assert plan.schedule.times_s.tolist() == pytest.approx([0.0, 5.0, 14.0])
        assert plan.ok
    traj_p, traj_c = paper.trajectories[0], capped.trajectories[0]
    assert float(traj_p(5.0, 1)) == pytest.approx(1.0)  # the paper: the next segment's speed
    assert float(traj_c(5.0, 1)) == pytest.approx(0.2)  # capped: the slow segment's bound
    # the paper's piece stands still at the start (three-phase), the capped one does not
    assert paper.smoother_info["three_phase_segments"].tolist() == [0]
    assert capped.smoother_info["three_phase_segments"].tolist() == []
    assert float(traj_p(1.0)) == pytest.approx(0.0, abs=1e-12)
    # capped: the one quintic with s, v, a = 0, 0, 0 at t = 0 and 1 m, 0.2 m/s, 0 at t = 5 s
    def row(t, d):  # d-th derivative of t^k, k = 0..5
        return [math.perm(k, d) * t ** (k - d) if k >= d else 0.0 for k in range(6)]

    rows = [row(t, d) for t in (0.0, 5.0) for d in (0, 1, 2)]
    c = np.linalg.solve(np.array(rows, dtype=float), [0, 0, 0, 1.0, 0.2, 0])
    for t in (0.5, 1.0, 2.5, 4.0):
        assert float(traj_c(t)) == pytest.approx(np.polyval(c[::-1], t), abs=1e-12)


def test_cap_boundaries_must_be_a_bool():
    p = to.Problem((_forced([1.0, 9.0], [0.2, 1.0]),))
    with pytest.raises(to.ProblemError, match="cap_boundaries"):
        to.plan(p, "lp", "paper", smoother_options={"cap_boundaries": 1})


def _slow_lane():
    doc = {
        "format": "traffic_opt.map/1",
        "nodes": [
            {"id": "a", "x": 0, "y": 0, "theta": 0},
            {"id": "b", "x": 3, "y": 0, "theta": 0},
            {"id": "c", "x": 12, "y": 0, "theta": 0},
        ],
        "lanes": [
            {"id": "ab", "from": "a", "to": "b", "shape": "polyline",
             "points": [[0, 0], [3, 0]], "v_max": 0.2},
            {"id": "bc", "from": "b", "to": "c", "shape": "polyline",
             "points": [[3, 0], [12, 0]]},
        ],
    }
    rm = Roadmap.from_json(doc)
    return rm, Itinerary((segment_route(rm, shortest_route(rm, "a", "c")),))


@pytest.mark.parametrize("ideal", [False, True])
def test_default_tms_leaves_a_slow_lane(ideal):
    rm, it = _slow_lane()
    config = SimConfig(t_max_s=120.0, ideal=ideal)
    result = Simulation.from_itineraries(rm, {"v1": it}, tms=TMS(rm), config=config).run()
    assert result.summary()["deadlocks"] == 0
    # 3 m at most 0.2 m/s and 9 m at most 1 m/s (mean bounds): at least 15 + 9 = 24 s
    assert 24.0 - 1e-6 <= result.mission_time_s < 40.0


def test_the_papers_reading_stalls_the_receding_horizon():
    rm, it = _slow_lane()
    tms = TMS(rm, smoother_options={"cap_boundaries": False})
    config = SimConfig(t_max_s=60.0, ideal=True)
    result = Simulation.from_itineraries(rm, {"v1": it}, tms=tms, config=config).run()
    assert result.summary()["deadlocks"] >= 1 and not math.isfinite(result.mission_time_s)
