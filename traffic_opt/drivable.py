"""Open-loop drivable plans that lose less time: the LP's ratio rows at the whole a_max,
smoothed by ``zone_spline``, with the min-jerk shares only where a vehicle needs them.

Method
------
The default drivable pair (``lp`` with its kinematic rows, ``spline``) plans the ratio rows
between consecutive speeds at the min-jerk share 0.69 of a_max, the margin the ``spline``
needs when it keeps every segment time. ``zone_spline`` keeps only the zone-boundary times
(:mod:`traffic_opt.smoothing.zone_spline`) and can spread a speed change over the
neighbouring segments, so here the ratio rows allow the whole a_max. Where the smoother
still cannot keep a vehicle within its limits, that vehicle's rows get the min-jerk share,
first at its *rigid* boundaries (two zone boundaries in a row,
:func:`formulations.kinematic_rows.rigid_boundaries`), then at all of them, and the LP is
solved again (a few rounds; each vehicle only moves towards the safe shares). If the
round limit is reached with a vehicle still over its limits, the default pair's plan is
returned when it has fewer vehicles over them.

Guarantees
----------
Every plan returned is verified (:func:`traffic_opt.smooth`: zones from the retimed
schedule, the plane distance in geometric problems). Staying within a_max and j_max is
*measured*, not proven: the plan's status says ``limits_exceeded`` otherwise. The result
depends on the problem alone (no wall-clock budget: the LP uses the heuristic's crossing
order by default). Figures: ``python -m benchmarks.drivability --zones``.
"""

from __future__ import annotations

import numpy as np

from .api import plan, smooth, solve
from .plans import Plan

__all__ = ["drivable_plan", "over_limits"]

_LIMIT_RTOL = 1e-6  # as the smoothers count: up to a relative 1e-6 over is within
ENDS_SHARE = 1.0  # the start and stop rows' share of a_max for a vehicle at the first level


def over_limits(result: Plan) -> np.ndarray:
    """Indices of the vehicles whose smoothed trajectory exceeds its a_max or j_max (by more
    than a relative 1e-6), from the plan's verified figures."""
    p = result.problem
    fig = result.report.figures
    out = []
    for i, (vid, veh) in enumerate(zip(p.vehicle_ids, p.vehicles)):
        for lim, key in ((veh.a_max_mps2, "peak_abs_a_mps2"), (veh.j_max_mps3, "peak_abs_j_mps3")):
            if lim is not None and fig[key][vid] > lim * (1 + _LIMIT_RTOL):
                out.append(i)
                break
    return np.array(out, dtype=int)


def drivable_plan(problem, *, rounds: int = 8, ordering: str = "heuristic", **lp_options) -> Plan:
    """Step 1 and Step 2 for plans within the limits with the least travel time lost.

    Parameters
    ----------
    problem
        The problem; its vehicles' ``a_max_mps2`` / ``j_max_mps3`` are the limits.
    rounds
        LP solves at most (≥ 1) before the default pair is tried.
    ordering, **lp_options
        Options of the ``lp`` formulation (``ratio_share`` and ``rigid_share`` are set
        here). ``ordering="heuristic"`` by default, so that the result does not depend on
        the machine's speed.

    Returns
    -------
    Plan
        Verified. ``plan.extra["drivable_rounds"]`` is the number of LP solves,
        ``plan.extra["drivable_fallback"]`` whether the default pair's plan was returned.
    """
    import formulations

    if rounds < 1:
        raise ValueError(f"rounds must be at least 1, got {rounds!r}")
    safe = formulations.create("lp", {}).ratio_share  # the min-jerk share
    V = problem.n_vehicles
    # per vehicle a level of (ends, ratio, rigid) shares, raised for a vehicle over its
    # limits; the first level's ends share is ENDS_SHARE
    ladder = np.array(
        [[ENDS_SHARE, 1.0, 1.0], [safe, 1.0, 1.0], [safe, 1.0, safe], [safe, safe, safe]]
    )
    level = np.zeros(V, dtype=int)
    best = None
    for n in range(1, rounds + 1):
        ends, ratio, rigid = (tuple(x) for x in ladder[level].T)
        schedule = solve(
            problem,
            "lp",
            ordering=ordering,
            ratio_share=ratio,
            rigid_share=rigid,
            ends_share=ends,
            **lp_options,
        )
        result = smooth(schedule, "zone_spline")
        over = over_limits(result)
        if best is None or over.size < best[1].size:
            best = (result, over, n)
        if over.size == 0 or np.all(level[over] >= len(ladder) - 1):
            break
        level[over] = np.minimum(level[over] + 1, len(ladder) - 1)
    result, over, n = best
    fallback = False
    if over.size:
        default = plan(
            problem, "lp", "spline", formulation_options={"ordering": ordering, **lp_options}
        )
        if over_limits(default).size < over.size:
            result, fallback = default, True
    return result.with_(extra={**result.extra, "drivable_rounds": n, "drivable_fallback": fallback})
