"""Kinematics of one vehicle along its path: reachable speeds and shortest travel times.

Public closed forms shared by the formulations' kinematic rows
(:mod:`formulations.kinematic_rows`), the TMS's speed caps (:mod:`traffic_opt.tms`) and the
tests. Vectorised: every argument broadcasts against the distances.

Under a constant acceleration ``a`` from speed ``v0``, the speed after a distance ``d`` is
``v(d) = sqrt(v0² + 2 a d)`` (:func:`reachable_speed`). A piecewise-constant speed schedule
cannot drive a segment ``[d0, d1]`` faster than about the mean of the reachable speeds at its
two ends (:func:`mean_reachable_speed`): the caps the TMS puts on Step 1 before the limits
are known to the LP.

The time-optimal jerk-limited stop (:func:`stop_profile`, :func:`stopping_distance`): from
speed ``v ≥ 0`` and acceleration ``a``, jerk ``−j`` down to ``−A`` (``A = max(a_lim, −a)``,
reached only when the speed allows), hold, then ``+j`` up to ``a = 0`` exactly at ``v = 0``.
It is the one stop the simulation's physical vehicles keep in reserve (their safe set) and
the one the TMS's commit rule assumes (a vehicle that cannot stop before a zone goes first),
so that both sides agree to the bit on who can still stop.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "mean_reachable_speed",
    "min_travel_time",
    "reachable_speed",
    "rest_to_rest_time",
    "stop_profile",
    "stopping_distance",
]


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


def _stop_phases(v, a, a_lim, j_max):
    """Phase durations and acceleration of the stop (see :func:`stop_profile`); arrays of
    the broadcast shape of ``v`` and ``a``."""
    J = j_max
    A = np.maximum(a_lim, -a)
    reach = J * v + 0.5 * a * a
    bad = (a < 0) & (v < a * a / (2 * J) - 1e-12)
    a1 = np.maximum(-A, -np.sqrt(np.maximum(reach, 0.0)))
    a1 = np.minimum(a1, np.minimum(a, 0.0))
    t1 = (a - a1) / J
    dv1 = (a * a - a1 * a1) / (2 * J)
    dv3 = -a1 * a1 / (2 * J)
    t2 = np.where(a1 <= -A + 1e-15, np.maximum(v + dv1 + dv3, 0.0) / np.maximum(A, 1e-15), 0.0)
    t3 = -a1 / J
    # states at the phase ends
    s1 = v * t1 + a * t1**2 / 2 - J * t1**3 / 6
    v1 = v + dv1
    s2 = s1 + v1 * t2 + a1 * t2**2 / 2
    v2 = v1 + a1 * t2
    s3 = s2 + v2 * t3 + a1 * t3**2 / 2 + J * t3**3 / 6
    return bad, a1, t1, t2, t3, s1, v1, s2, v2, s3


def stopping_distance(v_mps, a_mps2, a_lim_mps2, j_max_mps3=None) -> np.ndarray:
    """Distance of the time-optimal jerk-limited stop from speed ``v`` and acceleration ``a``.

    The end position of :func:`stop_profile` (the same formulas). Without a jerk limit
    (``None``) the deceleration is reached at once: ``v² / 2A``, ``A = max(a_lim, −a)``. A
    state that cannot stop without ``v < 0`` (``a < 0`` and ``v < a²/2j``) is as good as
    stopped: 0.
    """
    v = np.maximum(np.asarray(v_mps, dtype=float), 0.0)
    a = np.asarray(a_mps2, dtype=float)
    if j_max_mps3 is None:
        return v * v / (2.0 * np.maximum(a_lim_mps2, -a))
    bad, *_, s3 = _stop_phases(v, a, a_lim_mps2, float(j_max_mps3))
    return np.where(bad, 0.0, s3)


def stop_profile(v, a, a_lim, j_max, h):
    """Displacement, speed and acceleration of the time-optimal jerk-limited stop.

    From speed ``v ≥ 0`` and acceleration ``a`` (arrays of one shape), jerk ``−j_max`` down to
    ``−A`` (``A = max(a_lim, −a)``, reached only when needed), hold, then ``+j_max`` to
    ``a = 0`` exactly when ``v = 0``; at rest afterwards. ``h`` (shape ``(K,)``) are the times
    after now. Returns three arrays of shape ``v.shape + (K,)`` and the stop durations. A
    state that cannot stop without ``v < 0`` (``a < 0`` and ``v < a²/2j``) gets ``nan``.
    """
    v = np.asarray(v, dtype=float)[..., None]
    a = np.asarray(a, dtype=float)[..., None]
    h = np.asarray(h, dtype=float)
    J = j_max
    bad, a1, t1, t2, t3, s1, v1, s2, v2, s3 = _stop_phases(v, a, a_lim, J)
    T1, T2, T3 = t1, t1 + t2, t1 + t2 + t3
    u1 = np.minimum(h, T1)
    sp = v * u1 + a * u1**2 / 2 - J * u1**3 / 6
    vp = v + a * u1 - J * u1**2 / 2
    ap = a - J * u1
    u2 = np.clip(h - T1, 0.0, t2)
    on2 = h > T1
    sp = np.where(on2, s1 + v1 * u2 + a1 * u2**2 / 2, sp)
    vp = np.where(on2, v1 + a1 * u2, vp)
    ap = np.where(on2, a1, ap)
    u3 = np.clip(h - T2, 0.0, t3)
    on3 = h > T2
    sp = np.where(on3, s2 + v2 * u3 + a1 * u3**2 / 2 + J * u3**3 / 6, sp)
    vp = np.where(on3, v2 + a1 * u3 + J * u3**2 / 2, vp)
    ap = np.where(on3, a1 + J * u3, ap)
    done = h >= T3
    sp = np.where(done, s3, sp)
    vp = np.where(done, 0.0, vp)
    ap = np.where(done, 0.0, ap)
    sp, vp, ap = (np.where(bad, np.nan, x) for x in (sp, vp, ap))
    return sp, vp, ap, np.where(bad[..., 0], np.nan, T3[..., 0])
