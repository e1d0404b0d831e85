"""The ``none`` smoother: the raw Step-1 profile, piecewise-linear ``s(t)``."""

from __future__ import annotations

import numpy as np

from ..trajectory import Trajectory
from .base import Smoother, SmootherResult

__all__ = ["NoSmoother"]


class NoSmoother(Smoother):
    """Constant speed on every segment: ``coeffs = [s_k, v_k, 0, 0, 0, 0]``.

    The speed jumps at every segment boundary, from ``v0`` at the release and to rest at
    the arrival (``continuous = False``); this is the reference against which the smoothers
    are compared. It is not drivable: the verifier counts each speed jump as an infinite
    acceleration, so the plan of a vehicle with ``a_max`` or ``j_max`` is
    ``limits_exceeded``, and ``plan.metrics()`` reports the jumps
    (``max_speed_jump_mps``) and infinite peaks.

    A segment next to a rest node (:attr:`Vehicle.stop_boundaries
    <traffic_opt.problem.Vehicle.stop_boundaries>`) cannot keep a constant speed and have
    ``v = 0`` at the node: there the speed is linear in time with the same mean ``v_k``
    (``2 v_k (1 − u)`` towards the node, ``2 v_k u`` away from it, ``u = (t − τ_k) / T_k``),
    and ``6 v_k u (1 − u)`` on a segment between two rest nodes. Every ``τ_k`` is kept.
    """

    name = "none"
    continuous = False

    def __init__(self):
        pass

    def smooth(self, schedule) -> SmootherResult:
        p = schedule.problem
        speeds = schedule.speed_mps
        from_rest = np.zeros(p.n_segments, dtype=bool)
        from_rest[p.stop_segments] = True
        to_rest = np.zeros(p.n_segments, dtype=bool)
        to_rest[p.stop_segments - 1] = True
        # v(u) = v_k (c1 + c2 u + c3 u²) with mean v_k over u ∈ [0, 1]
        c1 = np.where(from_rest, 0.0, np.where(to_rest, 2.0, 1.0))
        c2 = np.where(from_rest & to_rest, 6.0, np.where(from_rest, 2.0,
                                                         np.where(to_rest, -2.0, 0.0)))
        c3 = np.where(from_rest & to_rest, -6.0, 0.0)
        out = []
        for i, veh in enumerate(p.vehicles):
            a, b = p.offsets[i], p.offsets[i + 1]
            knots = schedule.vehicle_times(i)
            v, T = speeds[a:b], np.diff(knots)
            coeffs = np.zeros((b - a, 6))
            coeffs[:, 0] = veh.segment_start_m[:-1]
            coeffs[:, 1] = v * c1[a:b]
            coeffs[:, 2] = v * c2[a:b] / (2.0 * T)
            coeffs[:, 3] = v * c3[a:b] / (3.0 * T**2)
            out.append(Trajectory(knots, coeffs))
        return SmootherResult(tuple(out), continuous=self.continuous)
