"""A physical vehicle that follows a plan's path profile within its acceleration and jerk.

The plan is a :class:`~traffic_opt.trajectory.Trajectory` ``s_p(τ)`` in *plan time* ``τ``
(non-decreasing; speed steps, such as the ``none`` smoother's, and a profile ending at rest
are fine). The vehicle stays on that curve: its position is ``s = s0 + s_p(τ)`` at every
step, and its plan clock advances at ``ρ = dτ/dt ∈ [0, 1]``, so it is never ahead of its plan
and its lag ``t − τ`` never decreases. Its driven motion is a triple integrator: between steps
the jerk is piecewise constant, ``|j| ≤ j_max`` always, ``|a| ≤ a_max`` (``a_brake`` only when
the caller declares an emergency, i.e. a disturbance stop).

Method: a safe-set filter with a look-ahead stop (TOPP's backward pass, done on the real limits)
------------------------------------------------------------------------------------------------
In the path domain ``ρ ≤ 1`` is a speed limit ``v ≤ V(s)``, ``V`` the plan's speed where it
passes ``s``, plus a stop at every *wait* of the plan (a piece at rest, a knot where it is at
rest for an instant, its end) until the plan clock has passed it. A state ``(s, v, a)`` is
*safe* when the time-optimal jerk-limited stop from it (jerk ``−j_max`` down to ``−a_max``,
hold, ``+j_max`` up to ``a = 0`` exactly at ``v = 0``; :func:`stop_profile`) keeps
``v ≤ V(s)`` at every sample (``dt/4``) and ends before the next unfinished wait (and the
next closed gate, below). All are functions of ``s`` alone and the tail of a stop is the
stop from that point, so a safe state stays safe by taking the stop's next step. Each step
the vehicle tries, in this order,

1. *the plan itself*, when the vehicle is on it (``v``, ``a`` equal to the plan's within
   1e-6), the plan is within ``a_max``/``j_max`` on the pieces of the step (exact peaks,
   :func:`~traffic_opt.polynomials.piece_range`), the outside allows ``ρ = 1``, and the rest
   of the plan is within the limits too or the end state is safe: then ``τ += dt`` exactly,
   and a plan within the limits is driven with zero lag, as an ideal vehicle would;
2. otherwise candidate motions over the step (jerk ``±j_max`` to one of a grid of target
   accelerations, then hold; gentle constant jerks; the stop) and keeps the one that goes
   furthest among those that stay behind the plan at ρ = 1, keep ``v ≤ V(s)`` inside the
   step and end in a safe state. The stop is always among them when the current state is
   safe, so by induction the vehicle never leaves the safe set: it slows its clock *before*
   a braking demand it could not meet.

Guarantees (at the samples, every ``dt/4``): ``|j| ≤ j_max``, ``|a| ≤ a_max`` (``a_brake``
when the caller declares an emergency, ``a_g`` when a gate needs it), ``v ≥ 0``, never past a
closed gate from a gate-safe state, ``s`` non-decreasing, never ahead of the
plan (``s ≤ s0 + s_p(t)`` when the clocks started together), on its curve (``s = s0 +
s_p(τ)``, to the root finder's 1e-13 s). ``V`` is tabulated on a grid of ``dt/8`` of plan
time (the larger speed of the two grid points around ``s``, so that a speed step sits on a
grid point). A vehicle at rest within 0.1 mm of a wait it may reach steps onto it: the
plan's speed tends to zero there and the last micrometres would take for ever.

The plan clock after a step is the largest ``τ' ≤ τ + dt`` with ``s_p(τ') ≤ s`` (Brent's
method on the piece), so the vehicle passes through the plan's waits at rate one.

*Gates* (:meth:`PhysicalVehicle.set_gates`: the simulation's zone entries where the vehicle
goes second) are waits that end only when the caller opens them. The safe set also asks that
the stop at the gate braking ``a_g`` (``gate_brake_mps2``, default ``a_max``; its end is
:func:`~traffic_opt.kinematics.stopping_distance`) ends before the first closed gate ahead
of the vehicle now. Step 1 needs the plan's end state to pass that test, a candidate of step
2 its end state; when none does and ``a_g`` exceeds the step's braking the candidates are
rebuilt at ``a_g``; the stop is the last resort. So a *gate-safe* vehicle stays gate-safe
whatever the plan or the outside demand asks: it never passes a closed gate.

An outside demand (a disturbance, a local controller's hold) gives a *target clock*
``tau_target_s`` for the end of the step, assumed to advance at the same rate afterwards; the
vehicle then also keeps behind ``s_p`` of that clock when it can (within ``a_max``, or
``a_brake`` when ``emergency``), and otherwise brakes as hard as it may. The plan at ρ = 1
is never overtaken.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..errors import ProblemError
from ..kinematics import stop_profile, stopping_distance
from ..polynomials import piece_range, poly_derivative
from ..trajectory import Trajectory

__all__ = ["PhysicalVehicle", "VehicleLimits", "stop_profile"]

_TOL = 1e-9
_TARGETS = 13  # evenly spread target accelerations (plus fine ones, gentle jerks, the stop)
_SUB = 4  # look-ahead samples per step
_SNAP_M = 1e-4  # at rest this close to a wait or the end, the vehicle is there
_REST_MPS = 1e-6  # slower than this (and |a| below 1e-6 m/s²): at rest


@dataclass(frozen=True)
class VehicleLimits:
    """A vehicle's drive limits (SI units).

    Parameters
    ----------
    a_max_mps2, j_max_mps3
        Acceleration and jerk bounds of the drive controller (the problem's ``a_max``,
        ``j_max``; 1.0 and 2.0 in the warehouse scenarios).
    a_brake_mps2
        Emergency deceleration, used only when a step is declared an emergency.
    """

    a_max_mps2: float = 1.0
    j_max_mps3: float = 2.0
    a_brake_mps2: float = 2.5

    def __post_init__(self):
        for name in ("a_max_mps2", "j_max_mps3", "a_brake_mps2"):
            x = getattr(self, name)
            if (
                isinstance(x, bool)
                or not isinstance(x, (int, float))
                or not (math.isfinite(x) and x > 0)
            ):
                raise ProblemError(f"expected a finite number > 0, got {x!r}", name)
        if self.a_brake_mps2 < self.a_max_mps2:
            raise ProblemError(
                f"must be >= a_max_mps2 ({self.a_max_mps2}), got {self.a_brake_mps2}",
                "a_brake_mps2",
            )


def _segments_to_target(a, target, j_max, dt):
    """Jerk segments over ``dt``: ±j_max from ``a`` to ``target``, then hold."""
    t_ramp = np.minimum(np.abs(target - a) / j_max, dt)
    jerk = np.sign(target - a) * j_max
    return t_ramp, jerk


def _integrate(s, v, a, segments):
    """Exact state after constant-jerk segments ``[(duration, jerk), ...]`` (arrays)."""
    for dur, j in segments:
        s = s + v * dur + a * dur**2 / 2 + j * dur**3 / 6
        v = v + a * dur + j * dur**2 / 2
        a = a + j * dur
    return s, v, a


class PhysicalVehicle:
    """One vehicle that drives a plan profile within its limits (see the module notes).

    Parameters
    ----------
    limits
        :class:`VehicleLimits` (default 1 m/s², 2 m/s³, emergency 2.5 m/s²).
    s_m, v_mps, a_mps2
        Initial physical state: arc position, speed (≥ 0) and acceleration.
    t_s
        Initial time.
    gate_brake_mps2
        The deceleration the vehicle keeps in reserve for its *gates* (:meth:`set_gates`);
        ``None``: ``a_max`` (the default: a gate never needs an emergency stop). Larger (up
        to ``a_brake``) lets it come closer to a gate at speed and brake harder, counted as
        an emergency, when the gate is still closed.

    Attributes
    ----------
    t_s, s_m, v_mps, a_mps2
        The physical state now.
    j_mps3
        The jerk of the last step's final segment (the plan's when it drove the plan).
    peak_a_mps2, peak_j_mps3
        Peak |a| and |j| driven during the last step.
    tau_s
        The plan clock; ``lag_s = t_s − tau_s ≥ 0``.
    on_plan
        The last step drove the plan itself (``ρ = 1``).
    emergency
        The last step braked beyond ``a_max`` (only possible when declared an emergency).
    """

    def __init__(
        self,
        limits: VehicleLimits | None = None,
        *,
        s_m: float = 0.0,
        v_mps: float = 0.0,
        a_mps2: float = 0.0,
        t_s: float = 0.0,
        gate_brake_mps2: float | None = None,
    ):
        self.limits = limits if limits is not None else VehicleLimits()
        lo, hi = self.limits.a_max_mps2, self.limits.a_brake_mps2
        a_gate = lo if gate_brake_mps2 is None else gate_brake_mps2
        if not (isinstance(a_gate, (int, float)) and lo <= a_gate <= hi):
            msg = f"expected a number in [a_max, a_brake] = [{lo}, {hi}], got {a_gate!r}"
            raise ProblemError(msg, "gate_brake_mps2")
        self.gate_brake_mps2 = float(a_gate)
        self._gates = np.empty(0)
        if not (math.isfinite(v_mps) and v_mps >= 0):
            raise ProblemError(f"expected a finite speed >= 0, got {v_mps!r}", "v_mps")
        self.t_s, self.s_m, self.v_mps, self.a_mps2 = (
            float(t_s),
            float(s_m),
            float(v_mps),
            float(a_mps2),
        )
        self.j_mps3 = 0.0
        self.peak_a_mps2 = abs(self.a_mps2)
        self.peak_j_mps3 = 0.0
        self.tau_s = float(t_s)
        self.on_plan = False
        self.emergency = False
        self.plan: Trajectory | None = None
        self.s0_m = self.s_m
        self._dt = 0.1

    @property
    def lag_s(self) -> float:
        return self.t_s - self.tau_s

    # ---- the plan ---------------------------------------------------------------------------

    def set_plan(self, trajectory: Trajectory, *, s0_m: float, tau_s: float | None = None) -> None:
        """Follow ``s0_m + trajectory(τ)`` from plan time ``tau_s`` (default: now).

        The physical state (s, v, a) is kept; the vehicle must be on the new curve there.

        Raises
        ------
        ProblemError
            ``s0_m`` when ``s0_m + trajectory(tau_s)`` is not the vehicle's position.
        """
        tau = self.t_s if tau_s is None else float(tau_s)
        at = float(s0_m + trajectory(tau))
        if abs(at - self.s_m) > 1e-6:
            raise ProblemError(
                f"the plan puts the vehicle at {at:.9g} m at plan time {tau:.9g}"
                f" s, but it is at {self.s_m:.9g} m",
                "s0_m",
            )
        self.plan, self.s0_m, self.tau_s = trajectory, float(s0_m), tau
        durations = trajectory.durations_s
        self._knots, self._dur, self._coeffs = trajectory.knots_s, durations, trajectory.coeffs
        self._derivs = [poly_derivative(trajectory.coeffs, d) for d in range(4)]
        lim = self.limits
        peak_a = np.max(np.abs(np.stack(piece_range(trajectory.coeffs, durations, 2))), axis=0)
        peak_j = np.max(np.abs(np.stack(piece_range(trajectory.coeffs, durations, 3))), axis=0)
        self._within = (peak_a <= lim.a_max_mps2 + _TOL) & (peak_j <= lim.j_max_mps3 + _TOL)
        lo_v, hi_v = piece_range(trajectory.coeffs, durations, 1)
        wait = np.maximum(np.abs(lo_v), np.abs(hi_v)) <= _TOL
        # waits: (position, plan time of its end); the plan's end is the last one
        # and the knots where it is at rest for an instant (a wait of zero length)
        knot_v = np.abs(poly_derivative(trajectory.coeffs, 1)[:, 0])
        rest = np.flatnonzero(knot_v[1:] <= _TOL) + 1
        self._wait_s = np.concatenate(
            [
                self.s0_m + trajectory.coeffs[wait, 0],
                self.s0_m + trajectory.coeffs[rest, 0],
                [self.s0_m + trajectory.s_end_m],
            ]
        )
        self._wait_end = np.concatenate(
            [trajectory.knots_s[1:][wait], trajectory.knots_s[rest], [np.inf]]
        )
        self._table = None
        # the plan from piece k on is within the limits and ends at rest: a safe continuation
        tail = np.logical_and.accumulate(self._within[::-1])[::-1]
        self._safe_tail = tail & (abs(float(trajectory(trajectory.t_end, 1))) <= _TOL)

    def set_gates(self, positions_m) -> None:
        """The closed gates (global arc lengths): waits without an end of their own, which
        the caller opens by leaving them out of the next call (see the module notes); a
        gate behind the vehicle is ignored."""
        g = np.asarray(positions_m, dtype=float).ravel()
        self._gates = g[g >= self.s_m - 1e-9] if g.size else g

    def _next_gate(self, s) -> np.ndarray:
        """Position of the first closed gate at or ahead of each ``s`` (``inf``: none)."""
        s = np.asarray(s, dtype=float)
        if self._gates.size == 0:
            return np.full(s.shape, np.inf)
        g = self._gates
        ahead = g[None, :] >= s.reshape(-1, 1) - 1e-9
        return np.where(ahead, g[None, :], np.inf).min(axis=1).reshape(s.shape)

    def _gate_ok(self, s, v, a) -> np.ndarray:
        """Does the stop at ``gate_brake_mps2`` from each ``(s, v, a)`` (a state the vehicle
        may reach from now) end before the first closed gate ahead of the vehicle *now*?
        (Not the one ahead of ``s``: a motion that ends past a gate has run through it.)"""
        s = np.asarray(s, dtype=float)
        if self._gates.size == 0:
            return np.ones(s.shape, dtype=bool)
        d = stopping_distance(v, a, self.gate_brake_mps2, self.limits.j_max_mps3)
        with np.errstate(invalid="ignore"):
            return s + d <= self._next_gate(self.s_m) + 1e-9

    def _ceiling(self, tau):
        """``s0 + s_p(τ)`` (before and after the plan it stands)."""
        return self.s0_m + self._eval(tau, 0)

    def _eval(self, tau, d: int):
        """``d``-th derivative of ``s_p`` at ``tau`` (vectorised Horner; 0 outside the plan
        for ``d ≥ 1``, as :class:`~traffic_opt.trajectory.Trajectory` has it)."""
        tau = np.asarray(tau, dtype=float)
        k = np.searchsorted(self._knots, tau, side="right") - 1
        k = np.minimum(np.maximum(k, 0), self._dur.size - 1)
        x = np.minimum(np.maximum(tau - self._knots[k], 0.0), self._dur[k])
        c = self._derivs[d][k]
        out = c[..., 5 - d]
        for m in range(4 - d, -1, -1):
            out = out * x + c[..., m]
        if d:
            out = np.where((tau < self._knots[0]) | (tau > self._knots[-1]), 0.0, out)
        return out

    def _piece(self, tau: float) -> int:
        k = int(np.searchsorted(self.plan.knots_s, tau, side="right")) - 1
        return min(max(k, 0), self.plan.n_pieces - 1)

    def _clock(self, s: float, tau: float, tau_max: float) -> float:
        """The largest ``τ' ∈ [tau, tau_max]`` with ``s0 + s_p(τ') ≤ s``."""
        if self._ceiling(tau_max) <= s + 1e-12:
            return tau_max
        lo, hi = tau, tau_max
        f = lambda x: float(self._ceiling(x)) - s  # noqa: E731
        if f(lo) > 0:
            return lo
        knots = self.plan.knots_s
        inner = knots[(knots > lo) & (knots < hi)]
        for k in inner:  # narrow to one piece, so that Brent's method sees a polynomial
            if f(k) > 0:
                hi = float(k)
                break
            lo = float(k)
        if hi - lo <= 1e-13:
            return lo
        return float(brentq(f, lo, hi, xtol=1e-13))

    # ---- a step -----------------------------------------------------------------------------

    def step(
        self, dt_s: float, *, tau_target_s: float | None = None, emergency: bool = False
    ) -> None:
        """Advance by ``dt_s`` (see the module notes for the choice of motion).

        Parameters
        ----------
        dt_s
            Step length, > 0.
        tau_target_s
            The plan clock the outside asks for at the end of the step (a disturbance, a
            hold); default ``tau_s + dt_s`` (no demand).
        emergency
            The demand is an emergency (a disturbance): braking down to ``-a_brake`` allowed.
        """
        if self.plan is None:
            raise ProblemError("the vehicle has no plan (call set_plan first)", "plan")
        lim = self.limits
        dt = float(dt_s)
        tau, t_new = self.tau_s, round(self.t_s + dt, 12)
        tau_full = tau + dt
        target = tau_full if tau_target_s is None else min(float(tau_target_s), tau_full)
        target = max(target, tau)
        self._dt = dt
        if target >= tau_full - 1e-12 and self._plan_step_ok(tau, tau_full):
            self._take_plan(tau_full, t_new)
            return
        if (
            self.v_mps == 0.0
            and self.a_mps2 == 0.0
            and (float(self._ceiling(target)) <= self.s_m + 1e-12)
        ):
            # at rest and the plan (or the demand) does not move on: the clock runs alone
            self.tau_s = self._clock(self.s_m, tau, target)
            self.t_s, self.on_plan, self.emergency = t_new, False, False
            self.j_mps3 = self.peak_j_mps3 = self.peak_a_mps2 = 0.0
            return
        a_lim = lim.a_brake_mps2 if emergency else lim.a_max_mps2
        rate = (target - tau) / dt
        # the plan's ceiling at the end of the step (never crossed) and the demand's
        hard_end = self._ceiling(tau_full)
        soft_end = self._ceiling(target)
        for a_lim in dict.fromkeys((a_lim, max(a_lim, self.gate_brake_mps2))):  # noqa: B020
            # the second pass: a closed gate that only the gate braking can still keep
            cand = self._candidates(dt, a_lim)
            s_end, v_end, a_end = cand["end"]
            tau_new = self._clock_estimate(s_end, tau, tau_full)
            hard = (s_end <= hard_end + 1e-6) & self._inside(cand, tau, 1.0, dt)
            k = np.flatnonzero(hard)  # the look-ahead (the dear part) only where needed
            hard[k] = self._safe(s_end[k], v_end[k], a_end[k], tau_new[k], dt, lim.a_max_mps2)
            if hard.any():
                break
        soft = hard
        if target < tau_full - 1e-12:
            soft = hard & (s_end <= soft_end + 1e-9) & self._inside(cand, tau, rate, dt)
            k = np.flatnonzero(soft)
            soft[k] = self._safe(s_end[k], v_end[k], a_end[k], tau_new[k], dt, a_lim, target, rate)
        if soft.any():
            k = int(np.flatnonzero(soft)[np.argmax(s_end[soft])])
        elif hard.any():  # cannot meet the demand: brake as hard as allowed
            k = int(np.flatnonzero(hard)[np.argmin(s_end[hard])])
        else:
            k = cand["stop"]
        self._take(cand, k, tau, tau_full, t_new, a_lim)

    def _plan_step_ok(self, tau: float, tau_end: float) -> bool:
        p = self.plan
        if (
            abs(self.v_mps - float(self._eval(tau, 1))) > 1e-6
            or abs(self.a_mps2 - float(self._eval(tau, 2))) > 1e-6
        ):
            return False
        k0, k1 = self._piece(tau), self._piece(tau_end - 1e-12)
        if tau < p.t_end and not self._within[k0 : k1 + 1].all():
            return False
        s, v, a = (float(self._eval(tau_end, d)) for d in range(3))
        if not self._gate_ok(self.s0_m + s, v, a):
            return False  # the plan would run into a closed gate: not by the plan
        if tau_end >= p.t_end or self._safe_tail[k0]:
            return True
        return bool(
            self._safe(
                np.array([self.s0_m + s]),
                np.array([v]),
                np.array([a]),
                np.array([tau_end]),
                tau_end - tau,
                self.limits.a_max_mps2,
            )[0]
        )

    def _take_plan(self, tau_new: float, t_new: float) -> None:
        p = self.plan
        lim = self.limits
        u = np.linspace(self.tau_s, tau_new, 5)
        self.peak_a_mps2 = float(np.abs(self._eval(u, 2)).max())
        self.peak_j_mps3 = min(float(np.abs(self._eval(u, 3)).max()), lim.j_max_mps3)
        self.s_m = float(self.s0_m + p(tau_new))
        self.v_mps = max(float(self._eval(tau_new, 1)), 0.0)
        self.a_mps2, self.j_mps3 = float(self._eval(tau_new, 2)), float(self._eval(tau_new, 3))
        self.tau_s, self.t_s, self.on_plan, self.emergency = tau_new, t_new, True, False

    def _candidates(self, dt: float, a_lim: float) -> dict:
        lim = self.limits
        J = lim.j_max_mps3
        s, v, a = self.s_m, self.v_mps, self.a_mps2
        fine = a + J * dt * np.array([-0.5, -0.2, -0.05, 0.0, 0.05, 0.2, 0.5])
        targets = np.concatenate(
            [
                np.linspace(-a_lim, lim.a_max_mps2, _TARGETS),
                np.clip(fine, -a_lim, max(lim.a_max_mps2, a)),
            ]
        )
        t_ramp, jerk = _segments_to_target(a, targets, J, dt)
        # gentle jerks over the whole step: a start from rest where the plan's speed grows
        # like t² (from a momentary stop) needs a jerk below the plan's own
        gentle = J * np.array([1 / 64, 1 / 16, 1 / 4, 1 / 2])
        gentle = np.concatenate([gentle, -gentle])
        keep = (a + gentle * dt <= lim.a_max_mps2 + _TOL) & (a + gentle * dt >= -a_lim - _TOL)
        t_ramp = np.concatenate([t_ramp, np.full(int(keep.sum()), dt)])
        jerk = np.concatenate([jerk, gentle[keep]])
        u = dt * np.arange(1, _SUB + 1) / _SUB
        # samples inside the step of the ramp-and-hold candidates
        r = np.minimum(u[None, :], t_ramp[:, None])
        h = u[None, :] - r
        ss, vs, as_ = _integrate(s, v, a, [(r, jerk[:, None]), (h, 0.0)])
        # the stop over the step, sampled at the same times
        sp, vp, ap, _ = stop_profile(np.array([v]), np.array([a]), max(a_lim, -a), J, u)
        ss = np.vstack([ss, s + np.nan_to_num(sp, nan=0.0)])
        vs = np.vstack([vs, np.nan_to_num(vp, nan=0.0)])
        as_ = np.vstack([as_, np.nan_to_num(ap, nan=0.0)])
        jerks = np.append(jerk * (t_ramp >= dt - 1e-15), 0.0)  # jerk at the end of the step
        ok = np.all(vs >= -1e-9, axis=1)
        ok[-1] = True
        return {
            "u": u,
            "s": ss,
            "v": vs,
            "a": as_,
            "ok": ok,
            "stop": ss.shape[0] - 1,
            "end": (ss[:, -1], np.maximum(vs[:, -1], 0.0), as_[:, -1]),
            "jerk": jerks,
            "t_ramp": np.append(t_ramp, 0.0),
            "jerk_ramp": np.append(jerk, J),
        }

    def _clock_estimate(self, s: np.ndarray, tau: float, tau_max: float) -> np.ndarray:
        """Lower bounds of the clocks at positions ``s`` (the grid of :meth:`_speed_table`:
        conservative for the checks)."""
        s_tab, _, tau_tab = self._speed_table(self._dt)
        k = np.maximum(np.searchsorted(s_tab, s + 1e-12, side="right") - 1, 0)
        out = np.minimum(np.maximum(tau_tab[k], tau), tau_max)
        return np.where(self._ceiling(tau_max) <= s + 1e-12, tau_max, out)

    def _speed_table(self, dt: float):
        """Plan positions and speeds on a grid of ``dt/8`` (and the knots), for ``V(s)``."""
        if self._table is None or self._table[0] != dt:
            knots, dur = self._knots, self._dur
            n = np.maximum(np.ceil(dur / (dt / 8)).astype(int), 1)
            tau = np.concatenate(
                [knots[k] + dur[k] * np.arange(n[k]) / n[k] for k in range(dur.size)] + [knots[-1:]]
            )
            s = np.maximum.accumulate(self._ceiling(tau))
            v = np.maximum(self._eval(tau, 1), 0.0)
            v[-1] = 0.0
            self._table = (dt, s, v, tau)
        return self._table[1:]

    def _speed_limit(self, s: np.ndarray, dt: float) -> np.ndarray:
        """``V(s)``: the plan's speed where it passes ``s`` (ρ ≤ 1 is ``v ≤ V(s)``), the larger
        of the two grid speeds around ``s`` (a speed step sits on a grid point); 0 past the
        plan's end."""
        s_tab, v_tab, _ = self._speed_table(dt)
        k = np.clip(np.searchsorted(s_tab, s, side="left"), 1, s_tab.size - 1)
        out = np.maximum(v_tab[k - 1], v_tab[k])
        return np.where(s > s_tab[-1] + 1e-9, 0.0, out)

    def _next_wait(self, s: np.ndarray, clock: np.ndarray) -> np.ndarray:
        """Position of the first wait the vehicle has not finished (the plan's end last)."""
        ahead = (self._wait_s[None, :] >= s[:, None] - 1e-9) & (
            self._wait_end[None, :] > clock[:, None] + 1e-12
        )
        return np.where(ahead, self._wait_s[None, :], np.inf).min(axis=1)

    def _inside(self, cand: dict, tau: float, rate: float, dt: float) -> np.ndarray:
        """Samples inside the step behind the ceiling of a clock at ``rate`` from ``tau``, and
        (``rate`` 1) at most the plan's speed where they are."""
        ceil = self._ceiling(tau + rate * cand["u"])
        ok = cand["ok"] & np.all(cand["s"] <= ceil[None, :] + 1e-6, axis=1)
        if rate >= 1.0:
            ok &= np.all(cand["v"] <= self._speed_limit(cand["s"], dt) + 1e-9, axis=1)
        return ok

    def _safe(self, s, v, a, tau_new, dt, a_lim, clock0=None, rate=1.0) -> np.ndarray:
        """Is the stop from each end state ``(s, v, a)`` (clocks ``tau_new``) within the plan?

        Without ``clock0``: at most the plan's speed ``V`` wherever it passes, and at rest
        before the next wait it has not finished (the exact form of ρ ≤ 1, a function of
        ``s`` alone, so that the stop's tail stays safe). With ``clock0``: also behind
        ``s_p(clock0 + rate h)`` (an outside demand that keeps its rate).
        """
        J = self.limits.j_max_mps3
        v = np.maximum(v, 0.0)
        A = np.maximum(a_lim, -a)
        t_stop = (np.abs(a) + A) / J + v / A + 2 * A / J  # an upper bound of the stop time
        t_max = float(np.nanmax(t_stop)) if np.isfinite(t_stop).any() else 0.0
        n = math.ceil(t_max * _SUB / dt) + 1
        h = dt * np.arange(1, n + 1) / _SUB
        sp, vp, _, _ = stop_profile(v, a, a_lim, J, h)
        with np.errstate(invalid="ignore"):
            pos = s[:, None] + sp
            if clock0 is None:
                ok = np.all(vp <= self._speed_limit(pos, dt) + 1e-9, axis=1)
                ok &= pos[:, -1] <= self._next_wait(s, np.asarray(tau_new)) + 1e-9
                ok &= self._gate_ok(s, v, a)
            else:
                clock0 = np.broadcast_to(np.asarray(clock0, dtype=float), s.shape)
                ceil = self._ceiling(clock0[:, None] + rate * h[None, :])
                ok = np.all(pos <= ceil + 1e-9, axis=1)
        return ok & ~np.isnan(sp).any(axis=1)

    def _take(
        self, cand: dict, k: int, tau: float, tau_full: float, t_new: float, a_lim: float
    ) -> None:
        lim = self.limits
        s_end = float(cand["s"][k, -1])
        self.peak_a_mps2 = float(max(abs(self.a_mps2), np.abs(cand["a"][k]).max()))
        ramps = cand["t_ramp"][k] > 0
        self.peak_j_mps3 = (
            lim.j_max_mps3
            if k == cand["stop"]
            else (abs(float(cand["jerk_ramp"][k])) if ramps else 0.0)
        )
        self.j_mps3 = (
            float(cand["jerk"][k]) if k != cand["stop"] else self._stop_jerk(cand["u"][-1], a_lim)
        )
        self.v_mps = max(float(cand["v"][k, -1]), 0.0)
        self.a_mps2 = float(cand["a"][k, -1])
        if self.v_mps <= _REST_MPS and abs(self.a_mps2) <= _REST_MPS:
            # at rest: a residue of 1e-8 m/s before the plan's end once moved the vehicle by
            # less than the clock's root finding resolves, and it stood there for ever
            self.v_mps, self.a_mps2 = 0.0, 0.0
        self.tau_s = self._clock(s_end, tau, tau_full)
        # on the curve: the position is the plan's at the clock (equal to s_end but for the
        # root finding's 1e-13 s)
        self.s_m = (
            max(float(self._ceiling(self.tau_s)), self.s_m)
            if self.tau_s < tau_full
            else min(s_end, float(self._ceiling(tau_full)))
        )
        if self.v_mps == 0.0 and self.a_mps2 == 0.0:
            # at rest a hair before a wait or the end (the plan's speed tends to 0 there, so
            # the last micrometres would take forever): step onto it, along the curve
            goal = min(
                float(self._next_wait(np.array([self.s_m]), np.array([self.tau_s]))[0]),
                float(self._next_gate(self.s_m)),
                float(self._ceiling(tau_full)),
            )
            if 0.0 < goal - self.s_m <= _SNAP_M:
                self.s_m, self.tau_s = goal, self._clock(goal, self.tau_s, tau_full)
        self.t_s, self.on_plan = t_new, False
        self.emergency = self.peak_a_mps2 > lim.a_max_mps2 + _TOL

    def _stop_jerk(self, dt: float, a_lim: float) -> float:
        """The jerk the stop has at the end of a step (for the log)."""
        J = self.limits.j_max_mps3
        _, _, a0, _ = stop_profile(
            np.array([self.v_mps]), np.array([self.a_mps2]), a_lim, J, np.array([dt - 1e-6, dt])
        )
        return float((a0[0, 1] - a0[0, 0]) / 1e-6)
