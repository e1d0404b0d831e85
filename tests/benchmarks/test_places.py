"""``benchmarks.places`` on a small jam: its figures against the problem and the LP itself."""

from __future__ import annotations

import math

from benchmarks.places import measure, slope
from formulations.lp import order_lp
from traffic_opt.geometry import make_scenario
from traffic_opt.precedence import heuristic_order


def test_counts_and_order_nonzeros_match_the_lp():
    row = measure("jam", 6, plan=False)
    p = make_scenario("jam", 6).to_problem()
    prog = order_lp(p, heuristic_order(p))  # no kinematic rows: every row is an order row
    assert (row["zones"], row["occupancies"], row["pairs"]) == (
        p.n_zones,
        p.n_occupancies,
        p.n_conflicts,
    )
    assert row["order_rows"] == prog.a.shape[0]
    assert row["order_nnz"] == prog.a.nnz
    assert row["status"] == "plan not run" and math.isnan(row["plan_s"])


def test_slope_of_a_power_law():
    # t = 2 N^1.5: log t = log 2 + 1.5 log N, the fitted slope is 1.5
    rows = [{"n_agvs": n, "end_to_end_s": 2 * n**1.5} for n in (10, 30, 100)]
    assert abs(slope(rows) - 1.5) < 1e-12


def test_over_limits_agrees_with_the_plan_status():
    """A plan is ``limits_exceeded`` exactly when some vehicle exceeds a_max or j_max: the
    column counts them, the status comes from the verifier's ``limits_ok``."""
    row = measure("jam", 6)
    assert row["verified"]
    assert (row["over_limits"] > 0) == (row["status"] == "limits_exceeded")
    assert math.isnan(row["worst_excess"]) == (row["over_limits"] == 0)
