"""Drivability figures that compare a smoothed plan with the raw Step-1 profile."""

from __future__ import annotations

import numpy as np

__all__ = ["first_order_peak_accel"]


def first_order_peak_accel(schedule, tau_s: float = 0.2) -> np.ndarray:
    """Peak acceleration of a first-order speed loop tracking the raw Step-1 profile.

    A vehicle whose speed ``u`` follows the piecewise-constant reference ``v_ref(t)`` through
    ``τ u' = v_ref − u`` (time constant ``tau_s``) has, between two reference jumps, the
    exponential response ``u(t) = v_k + (u_k − v_k) e^{−(t−t_k)/τ}`` and the acceleration
    ``(v_k − u)/τ``, largest in magnitude right after the jump. So the exact peak is
    ``max_k |v_k − u(t_k)|/τ`` over the jumps: at the release time (from the vehicle's
    ``v0``), at every segment entry and at the arrival (the reference drops to 0).
    This is the figure to hold against the smoothed plan's peak ``|a|``.

    Parameters
    ----------
    schedule
        A Step-1 :class:`~traffic_opt.schedule.Schedule` with speeds.
    tau_s
        Time constant of the speed loop (> 0).

    Returns
    -------
    ndarray, shape ``(n_vehicles,)``
        Peak ``|a|`` in m/s² per vehicle, in problem order.
    """
    if not tau_s > 0:
        raise ValueError(f"tau_s must be > 0, got {tau_s}")
    p = schedule.problem
    V = p.n_vehicles
    n = np.diff(p.offsets)
    nmax = int(n.max())
    # padded (V, nmax + 1) reference speeds and durations; the padding repeats 0 after arrival
    ref = np.zeros((V, nmax + 1))
    dur = np.zeros((V, nmax + 1))
    rows = p.segment_vehicle
    cols = np.arange(p.n_segments) - p.offsets[rows]
    ref[rows, cols] = schedule.speed_mps
    times = schedule.times_s
    dur[rows, cols] = times[p.segment_slot + 1] - times[p.segment_slot]
    u = np.array([v.v0_mps for v in p.vehicles], dtype=float)
    peak = np.zeros(V)
    for k in range(nmax + 1):
        live = k <= n  # segment k, or the arrival jump to 0 at k == n
        jump = np.abs(ref[:, k] - u)
        peak = np.where(live, np.maximum(peak, jump / tau_s), peak)
        decay = np.exp(-dur[:, k] / tau_s)
        u = np.where(live, ref[:, k] + (u - ref[:, k]) * decay, u)
    return peak
