"""Property: on random crossing problems with random rest nodes, with and without
drivability limits, every smoother's plan is at rest at every rest node (checked here by
evaluating the trajectory on both sides of the node, independently of the verifier) and
passes the verifier."""

import dataclasses

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import traffic_opt as to
from tests.strategies import crossing_problems


@st.composite
def problems_with_stops(draw):
    p = draw(crossing_problems(max_vehicles=4, extra_segments=6))
    limits = draw(st.booleans())
    vehicles = []
    for v in p.vehicles:
        inner = list(range(1, v.n_segments))
        stops = sorted(draw(st.sets(st.sampled_from(inner), max_size=3))) if inner else []
        kw = {"a_max_mps2": 1.0, "j_max_mps3": 2.0} if limits else {}
        vehicles.append(dataclasses.replace(v, stop_boundaries=stops, **kw))
    return p.replace_vehicles(vehicles)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
@given(problems_with_stops(), st.sampled_from(("paper", "spline", "none")))
def test_every_smoother_stops_at_every_rest_node(p, smoother):
    try:
        schedule = to.solve(p, "lp")
    except to.InfeasibleError:
        assume(False)
    plan = to.smooth(schedule, smoother)
    report = to.verify(p, plan)
    assert report.ok, report.violations[:3]
    for i, v in enumerate(p.vehicles):
        tau = plan.schedule.vehicle_times(i)
        tr = plan.trajectories[i]
        for k in v.stop_boundaries.tolist():
            t = tau[k]
            # the left limit: the piece that ends at τ_k, evaluated at its end
            j = int(np.searchsorted(tr.knots_s, t, side="left")) - 1
            left = np.polynomial.polynomial.polyval(
                tr.knots_s[j + 1] - tr.knots_s[j], np.polynomial.polynomial.polyder(tr.coeffs[j])
            )
            assert abs(left) < 1e-7 and abs(float(tr(t, 1))) < 1e-7, (v.id, k, left)
