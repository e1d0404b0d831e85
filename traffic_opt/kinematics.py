"""Kinematics of one vehicle along its path: reachable speeds and shortest travel times.

Public closed forms shared by the formulations' kinematic rows
(:mod:`formulations.kinematic_rows`), the TMS's speed caps (:mod:`traffic_opt.tms`) and the
tests. Vectorised: every argument broadcasts against the distances.

Under a constant acceleration ``a`` from speed ``v0``, the speed after a distance ``d`` is
``v(d) = sqrt(v0² + 2 a d)`` (:func:`reachable_speed`). A piecewise-constant speed schedule
cannot drive a segment ``[d0, d1]`` faster than about the mean of the reachable speeds at its
two ends (:func:`mean_reachable_speed`): the caps the TMS puts on Step 1 before the limits
are known to the LP.
"""

from __future__ import annotations

import numpy as np

__all__ = ["mean_reachable_speed", "min_travel_time", "reachable_speed", "rest_to_rest_time"]


def reachable_speed(v0_mps, a_mps2, distance_m) -> np.ndarray:
    """Speed ``sqrt(v0² + 2 a d)`` after ``distance_m`` at constant acceleration ``a``.

    Distances below 0 count as 0 (the speed at the start).
    """
    v0 = np.asarray(v0_mps, dtype=float)
    d = np.maximum(np.asarray(distance_m, dtype=float), 0)
    return np.sqrt(v0 * v0 + 2 * np.asarray(a_mps2, dtype=float) * d)


def mean_reachable_speed(v0_mps, a_mps2, d0_m, d1_m) -> np.ndarray:
    """``(v(d0) + v(d1)) / 2`` with ``v`` of :func:`reachable_speed`: the speed cap of a
    segment that starts ``d0_m`` and ends ``d1_m`` after the point where the vehicle had
    ``v0_mps`` (or, read backwards, before the point where it must have slowed to ``v0``)."""
    return 0.5 * (reachable_speed(v0_mps, a_mps2, d0_m) + reachable_speed(v0_mps, a_mps2, d1_m))


def min_travel_time(
    distance_m: np.ndarray, v0_mps, a_mps2, j_mps3=None, a0_mps2=0.0
) -> np.ndarray:
    """Shortest time to cover ``distance_m`` from speed v0 with acceleration at most a.

    With a jerk limit ``j`` the acceleration can only grow from a0 as ``a0 + j t`` up to
    ``a``: s(t) = v0 t + a0 t²/2 + j t³/6 for t ≤ t₁ = (a − a0)/j, then constant ``a``; the
    time is the inverse of that (v_max is enforced separately by the bounds on x). A negative
    a0 is taken as 0 (braking vehicles are slower still: the time stays a lower bound).
    Arguments broadcast against ``distance_m``; a NaN (or ``None``) jerk limit means the
    acceleration limit alone.
    """
    d = np.asarray(distance_m, dtype=float)
    v0 = np.asarray(v0_mps, dtype=float)
    a = np.asarray(a_mps2, dtype=float)
    t_acc = (np.sqrt(v0**2 + 2.0 * a * d) - v0) / a
    if j_mps3 is None:
        return t_acc
    j = np.asarray(j_mps3, dtype=float)
    use = np.isfinite(j)
    if not np.any(use):
        return t_acc
    j = np.where(use, j, 1.0)  # placeholder where unused, keeps the arithmetic finite
    d, v0, a, j, a0 = np.broadcast_arrays(d, v0, a, j, np.clip(a0_mps2, 0.0, a))
    t1 = (a - a0) / j  # the ramp of the acceleration up to a
    rest = (v0 == 0.0) & (a0 == 0.0)
    # (from rest s1 and t_late keep their closed forms: the same bits as before the ramp
    # from a moving state was added)
    s1 = np.where(rest, a**3 / (6.0 * j**2), v0 * t1 + a0 * t1**2 / 2.0 + j * t1**3 / 6.0)
    v1 = v0 + a0 * t1 + j * t1**2 / 2.0
    t_late = np.where(
        rest,
        (a**2 / (2.0 * j) + np.sqrt(np.maximum(a**4 / (4.0 * j**2) - 2.0 * a * (s1 - d), 0.0)))
        / a,
        t1 + (np.sqrt(v1**2 + 2.0 * a * np.maximum(d - s1, 0.0)) - v1) / a,
    )
    # Within the ramp: the root of j t³/6 + a0 t²/2 + v0 t − d, exact from rest; elsewhere
    # by Newton from the upper bound (6 d / j)^(1/3): the cubic is increasing and convex for
    # t ≥ 0, so Newton descends monotonically onto the root.
    t_ramp = np.array(np.cbrt(6.0 * d / j), dtype=float)  # an array even for scalars
    k = np.flatnonzero(~rest & (d <= s1))
    if k.size:
        t, jk, ak, vk, dk = t_ramp.flat[k], j.flat[k], a0.flat[k], v0.flat[k], d.flat[k]
        for _ in range(50):
            step = (jk * t**3 / 6.0 + ak * t**2 / 2.0 + vk * t - dk) / np.maximum(
                jk * t**2 / 2.0 + ak * t + vk, 1e-300)
            t = t - step
            if np.all(np.abs(step) <= 1e-13 * np.maximum(t, 1e-3)):
                break
        t_ramp.flat[k] = t
    t_jerk = np.where(d <= s1, t_ramp, t_late)
    return np.where(use, np.maximum(t_acc, t_jerk), t_acc)


def rest_to_rest_time(distance_m, a_mps2, j_mps3=None) -> np.ndarray:
    """Shortest time to cover ``distance_m`` from rest to rest with ``|a| ≤ a``, ``|j| ≤ j``.

    The time-optimal profile is symmetric: the acceleration ramps up at ``j`` for
    ``t₁ = a / j``, holds ``a`` for ``u ≥ 0``, ramps down to 0 at the midpoint, and the
    braking half mirrors it. The speed at the midpoint is ``a (t₁ + u)`` and the distance
    ``D = a (t₁ + u)(2 t₁ + u)``, so ``u = (√(t₁² + 4 D / a) − 3 t₁) / 2`` and
    ``T = 2 (2 t₁ + u)``. Where that gives ``u < 0`` the acceleration never reaches ``a``
    (``D < 2 a³ / j²``): four jerk phases of ``T / 4`` and ``D = j T³ / 32``. Without a jerk
    limit (``None`` or NaN) ``T = 2 √(D / a)``. Arguments broadcast.
    """
    d = np.asarray(distance_m, dtype=float)
    a = np.asarray(a_mps2, dtype=float)
    if j_mps3 is None:
        return 2.0 * np.sqrt(d / a)
    j = np.asarray(j_mps3, dtype=float)
    use = np.isfinite(j)
    j = np.where(use, j, 1.0)  # placeholder where unused
    t1 = a / j
    u = (np.sqrt(t1 * t1 + 4.0 * d / a) - 3.0 * t1) / 2.0
    with_a = 2.0 * (2.0 * t1 + u)
    jerk_only = np.cbrt(32.0 * d / j)
    return np.where(use, np.where(u >= 0, with_a, jerk_only), 2.0 * np.sqrt(d / a))
