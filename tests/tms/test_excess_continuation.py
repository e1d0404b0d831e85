"""A plan over a vehicle's limits is carried on only where it is being driven (issue 21):
its continuation keeps the fixed (current) segment, and the later ones are planned afresh
with the full kinematic rows, instead of the excess being kept tick after tick."""

from __future__ import annotations

import numpy as np

from traffic_opt.tms import TMS, Itinerary, VehicleState


def _on_plan_states(tms, its, t):
    """The vehicles exactly where the active plan has them at ``t`` (on their plans)."""
    ap = tms.active
    out = []
    for vid, it in its.items():
        i = ap.index(vid)
        tr = ap.plan.trajectories[i]
        out.append(
            VehicleState(vid, it, float(ap.position_m(i, t)), float(tr(t, 1)), float(tr(t, 2)))
        )
    return out


def test_a_plan_over_the_limits_keeps_only_its_fixed_segments(wh):
    """The paper smoother knows no limits: from rest its plan exceeds j_max (checked
    first). On the plan at t = 1.37 s, each vehicle's continuation then has the reference
    on its fixed first segment only (NaN on the others), and the speed bounds of the
    segments without one are the problem's own (not widened). A plan within the limits
    (the spline's) keeps the whole continuation."""
    rm, seg = wh
    its = {"A": Itinerary((seg("g0", "a4.2"),)), "B": Itinerary((seg("g1", "a1.3"),))}
    start = [VehicleState(v, it, 0.0) for v, it in its.items()]
    over = TMS(rm, pipeline="drivable", smoother="paper")
    assert over.tick(0.0, start).ok and over.active.plan.status == "limits_exceeded"
    over_ids = {w.vehicle for w in over.active.plan.report.limit_violations}
    t = 1.37
    h = over.horizon(t, _on_plan_states(over, its, t))
    off = h.problem.offsets
    fresh = TMS(rm, pipeline="drivable", smoother="paper", continuation=False)
    fresh.active = over.active  # the same states planned without a continuation
    plain = fresh.horizon(t, _on_plan_states(over, its, t)).problem
    for i, v in enumerate(h.problem.vehicles):
        x, fixed = h.reference.x[off[i] : off[i + 1]], h.reference.fixed[off[i] : off[i + 1]]
        assert fixed[0]
        if v.id in over_ids:
            assert np.isfinite(x[fixed]).all() and np.isnan(x[~fixed]).all() and (~fixed).any()
            w = plain.vehicles[i]
            np.testing.assert_array_equal(v.v_max_mps[~fixed], w.v_max_mps[~fixed])
            np.testing.assert_array_equal(v.v_min_mps[~fixed], w.v_min_mps[~fixed])
        else:
            assert np.isfinite(x).all()
    within = TMS(rm, pipeline="drivable")
    assert within.tick(0.0, start).ok and within.active.plan.status == "optimal"
    ref = within.horizon(t, _on_plan_states(within, its, t)).reference
    assert np.isfinite(ref.x).all()
