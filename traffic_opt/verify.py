"""Independent verification of schedules and plans.

Everything is re-derived from the speeds and the trajectory polynomials alone, never from
solver output: segment times are recomputed from the speeds, zone occupancies from the times,
and the polynomial checks (v ≥ 0, peak |a| and |j|) are exact, from the real roots of each
piece's derivative, not from sampling. In geometric problems the minimum distance between
footprints is checked along the trajectories in continuous time.

A *violation* makes a plan unsafe (``report.ok`` is False); a vehicle over its acceleration
or jerk limit is a *limit exceedance* (``report.limits_ok`` is False, the plan's status is
``limits_exceeded``), reported with figures but not a safety failure.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .problem import Problem

__all__ = ["Report", "Violation", "verify"]

TIME_TOL_S = 1e-9  # absolute slack on zone separations and kept segment times
REL_TOL = 1e-9  # relative slack on speed bounds and positions
SPEED_TOL_MPS = 1e-9  # v(t) ≥ −SPEED_TOL_MPS
CONT_TOL = 1e-7  # relative jump allowed at a knot (s, v, a)


@dataclass(frozen=True)
class Violation:
    """One failed check, in words and figures."""

    kind: str  # speed_bound, times, overlap, order, coverage, kept_time, negative_speed,
    #            continuity, boundary, distance, limit_a, limit_j, format
    message: str
    vehicle: str | None = None
    segment: int | None = None
    conflict: int | None = None
    value: float = float("nan")
    limit: float = float("nan")

    def __str__(self) -> str:
        return self.message


_LIMIT_KINDS = ("limit_a", "limit_j")


@dataclass(frozen=True)
class Report:
    """The verifier's findings.

    Attributes
    ----------
    violations
        Every failed check (safety violations and limit exceedances).
    checks
        Names of the checks that were run.
    figures
        Measured figures: ``min_zone_gap_s``, ``min_speed_mps``, ``min_distance_m``,
        ``peak_abs_a_mps2`` / ``peak_abs_j_mps3`` per vehicle, ...
    """

    violations: tuple[Violation, ...] = ()
    checks: tuple[str, ...] = ()
    figures: dict = field(default_factory=dict)

    @property
    def safety_violations(self) -> tuple[Violation, ...]:
        return tuple(v for v in self.violations if v.kind not in _LIMIT_KINDS)

    @property
    def limit_violations(self) -> tuple[Violation, ...]:
        return tuple(v for v in self.violations if v.kind in _LIMIT_KINDS)

    @property
    def ok(self) -> bool:
        """No safety violation (limit exceedances are reported separately)."""
        return not self.safety_violations

    @property
    def limits_ok(self) -> bool:
        return not self.limit_violations

    def __bool__(self) -> bool:
        return self.ok

    def summary(self, max_lines: int = 20, *, limits: bool = True) -> str:
        """Human-readable findings; ``limits=False`` leaves out the limit exceedances."""
        shown = self.violations if limits else self.safety_violations
        if not shown:
            text = f"valid ({len(self.checks)} checks: {', '.join(self.checks)})"
            if not limits and not self.limits_ok:
                text += f"; {len(self.limit_violations)} limit exceedance(s)"
            return text
        lines = [f"{len(shown)} violation(s):"]
        lines += [f"  - {v.message}" for v in shown[:max_lines]]
        if len(shown) > max_lines:
            lines.append(f"  ... and {len(shown) - max_lines} more")
        return "\n".join(lines)


def verify(problem: Problem, result, *, distance_tolerance_m: float = 0.01) -> Report:
    """Check a :class:`~traffic_opt.Schedule` or a :class:`~traffic_opt.plan.Plan`.

    Parameters
    ----------
    problem
        The problem the result claims to solve.
    result
        A Schedule (checks speeds, times and zones) or a Plan (also its trajectories).
    distance_tolerance_m
        Resolution of the continuous-time distance check in geometric problems: the reported
        minimum distance is a lower bound within this much of the true minimum.
    """
    from .plan import Plan
    from .schedule import Schedule

    if isinstance(result, Plan):
        schedule, plan = result.schedule, result
    elif isinstance(result, Schedule):
        schedule, plan = result, None
    else:
        raise TypeError(f"verify() takes a Schedule or a Plan, got {type(result).__name__}")
    out: list[Violation] = []
    checks: list[str] = []
    figures: dict = {}
    if schedule.speed_mps is None:
        out.append(Violation("format", f"no schedule to verify (status {schedule.status.value})"))
        return Report(tuple(out), tuple(checks), figures)
    times = _check_schedule(problem, schedule.speed_mps, out, checks, figures)
    if times is not None:
        _check_zones(problem, times, schedule.order_first, out, checks, figures)
        if plan is not None:
            stored = plan.extra.get("stored_times")
            if stored is not None:
                _check_stored_times(problem, times, stored, out, checks)
            _check_trajectories(problem, plan, times, out, checks, figures)
            if problem.geometry is not None:
                _check_distance(problem, plan, distance_tolerance_m, out, checks, figures)
    return Report(tuple(out), tuple(checks), figures)


# --------------------------------------------------------------------------------------------
# Schedule level
# --------------------------------------------------------------------------------------------


def _vehicle_times(problem: Problem, speed: np.ndarray) -> list[np.ndarray]:
    # Recomputed vehicle by vehicle with a plain cumulative sum, on purpose independent of
    # Problem.entry_times used by the formulations.
    out = []
    for i, v in enumerate(problem.vehicles):
        seg = speed[problem.offsets[i] : problem.offsets[i + 1]]
        out.append(v.release_time_s + np.concatenate(([0.0], np.cumsum(v.length_m / seg))))
    return out


def _check_schedule(problem, speed, out, checks, figures):
    checks.append("speed_bounds")
    speed = np.asarray(speed, dtype=float)
    if speed.shape != (problem.n_segments,) or not np.all(np.isfinite(speed)):
        out.append(Violation("format", "speeds must be finite, one per segment"))
        return None
    ids = problem.vehicle_ids
    lo = problem.v_min_mps * (1 - REL_TOL)
    hi = problem.v_max_mps * (1 + REL_TOL)
    for k in np.flatnonzero((speed < lo) | (speed > hi)):
        i = int(problem.segment_vehicle[k])
        seg = int(k - problem.offsets[i])
        out.append(
            Violation(
                "speed_bound",
                f"vehicle {ids[i]!r} segment {seg}: speed {speed[k]:.6g} m/s outside "
                f"[{problem.v_min_mps[k]:.6g}, {problem.v_max_mps[k]:.6g}]",
                vehicle=ids[i],
                segment=seg,
                value=float(speed[k]),
            )
        )
    return _vehicle_times(problem, speed)


def _check_zones(problem, times, order_first, out, checks, figures):
    checks.append("zones")
    ids = problem.vehicle_ids
    ct = problem.clearance_time_s
    if problem.n_conflicts == 0:
        figures["min_zone_gap_s"] = float("inf")
        return
    # Vectorised over conflicts; indices are derived here from the conflicts' own data.
    flat = np.concatenate(times)
    start = np.concatenate(([0], np.cumsum([t.size for t in times])))
    veh = problem.conflict_vehicles
    seg = problem.conflict_segments
    base = start[veh]  # (C, 2)
    entry = flat[base + seg[:, :, 0]]
    exit_ = flat[base + seg[:, :, 1] + 1]
    a_first_gap = entry[:, 1] - exit_[:, 0]
    b_first_gap = entry[:, 0] - exit_[:, 1]
    gap = np.maximum(a_first_gap, b_first_gap)
    actual_first = np.where(a_first_gap >= b_first_gap, veh[:, 0], veh[:, 1])
    figures["min_zone_gap_s"] = float(np.min(gap - ct))
    overlap = gap < ct - TIME_TOL_S
    for c in np.flatnonzero(overlap):
        ia, ib = veh[c]
        out.append(
            Violation(
                "overlap",
                f"zone {c}: {ids[ia]!r} occupies [{entry[c, 0]:.6f}, {exit_[c, 0]:.6f}] s and "
                f"{ids[ib]!r} [{entry[c, 1]:.6f}, {exit_[c, 1]:.6f}] s; they overlap or are "
                f"closer than the clearance time {ct} s (gap {gap[c]:.3g} s)",
                conflict=int(c),
                value=float(gap[c]),
                limit=ct,
            )
        )
    inside = seg[:, :, 0] == 0
    for c in np.flatnonzero(~overlap & inside.all(axis=1)):
        out.append(
            Violation("overlap", f"zone {c}: both vehicles start inside it", conflict=int(c))
        )
    one_inside = ~overlap & (inside.sum(axis=1) == 1)
    inside_vehicle = np.where(inside[:, 0], veh[:, 0], veh[:, 1])
    for c in np.flatnonzero(one_inside & (actual_first != inside_vehicle)):
        out.append(
            Violation(
                "order",
                f"zone {c}: {ids[inside_vehicle[c]]!r} starts inside the zone but crosses second",
                vehicle=ids[inside_vehicle[c]],
                conflict=int(c),
            )
        )
    if order_first is not None:
        stated = np.asarray(order_first, dtype=int)
        for c in np.flatnonzero(~overlap & (stated != actual_first)):
            out.append(
                Violation(
                    "order",
                    f"zone {c}: the stated order has {ids[stated[c]]!r} first, "
                    f"but the times have {ids[actual_first[c]]!r} first",
                    conflict=int(c),
                )
            )


def _check_stored_times(problem, times, stored, out, checks):
    checks.append("stored_times")
    ids = problem.vehicle_ids
    for i, (t, s) in enumerate(zip(times, stored)):
        s = np.asarray(s, dtype=float)
        if s.shape != t.shape or not np.all(
            np.abs(s - t) <= TIME_TOL_S + REL_TOL * np.abs(t) + 1e-9
        ):
            out.append(
                Violation(
                    "times",
                    f"vehicle {ids[i]!r}: the stored times do not follow from the speeds",
                    vehicle=ids[i],
                )
            )


# --------------------------------------------------------------------------------------------
# Trajectory level (exact polynomial checks)
# --------------------------------------------------------------------------------------------


def _poly_eval(coeffs: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Evaluate rows of ascending coefficients at t (same leading shape)."""
    out = np.zeros_like(t, dtype=float)
    for m in range(coeffs.shape[-1] - 1, -1, -1):
        out = out * t + coeffs[..., m]
    return out


def _deriv(coeffs: np.ndarray, k: int = 1) -> np.ndarray:
    for _ in range(k):
        m = np.arange(1, coeffs.shape[1])
        coeffs = coeffs[:, 1:] * m
    return coeffs


def _extrema(coeffs: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact min and max of each polynomial row over [0, h_k].

    Candidates are the interval ends and the real roots of the derivative inside it,
    found as eigenvalues of batched companion matrices grouped by effective degree.
    """
    cand = [np.zeros_like(h), h]
    d = _deriv(coeffs)
    scale = np.max(np.abs(d), axis=1, initial=0.0) + 1e-300
    nz = np.abs(d) > 1e-14 * scale[:, None]
    deg = np.where(nz.any(axis=1), d.shape[1] - 1 - np.argmax(nz[:, ::-1], axis=1), 0)
    extra_t = np.full((coeffs.shape[0], max(d.shape[1] - 1, 1)), np.nan)
    for g in range(1, d.shape[1]):
        rows = np.flatnonzero(deg == g)
        if rows.size == 0:
            continue
        lead = d[rows, g]
        comp = np.zeros((rows.size, g, g))
        comp[:, 0, :] = -d[rows, g - 1 :: -1][:, :g] / lead[:, None]
        if g > 1:
            comp[:, np.arange(1, g), np.arange(g - 1)] = 1.0
        roots = np.linalg.eigvals(comp)
        real = np.abs(roots.imag) <= 1e-9 * (1 + np.abs(roots.real))
        r = np.where(real, roots.real, np.nan)
        r = np.where((r >= 0) & (r <= h[rows, None]), r, np.nan)
        extra_t[rows, :g] = r
    t = np.column_stack(cand + [extra_t])
    vals = _poly_eval(coeffs[:, None, :], np.nan_to_num(t, nan=0.0))
    vals = np.where(np.isnan(t), np.nan, vals)
    return np.nanmin(vals, axis=1), np.nanmax(vals, axis=1)


def _check_trajectories(problem, plan, times, out, checks, figures):
    checks += ["coverage", "kept_times", "v_nonnegative", "continuity", "boundary", "limits"]
    ids = problem.vehicle_ids
    continuous = plan.smoother != "none"
    peak_a, peak_j, peak_v, v_min_all = {}, {}, {}, np.inf
    for i, (v, traj, t) in enumerate(zip(problem.vehicles, plan.trajectories, times)):
        vid = ids[i]
        knots = np.asarray(traj.knots_s, dtype=float)
        c = np.asarray(traj.coeffs, dtype=float)
        if c.ndim != 2 or c.shape[0] != knots.size - 1 or c.shape[0] == 0:
            out.append(Violation("format", f"vehicle {vid!r}: malformed trajectory", vehicle=vid))
            continue
        if c.shape[1] < 6:
            c = np.pad(c, ((0, 0), (0, 6 - c.shape[1])))
        h = np.diff(knots)
        span = max(1.0, abs(t[-1]))
        if np.any(h <= 0) or abs(knots[0] - t[0]) > TIME_TOL_S + REL_TOL * span or abs(
            knots[-1] - t[-1]
        ) > TIME_TOL_S + REL_TOL * span:
            out.append(
                Violation(
                    "coverage",
                    f"vehicle {vid!r}: the trajectory pieces do not cover [{t[0]:.6f}, "
                    f"{t[-1]:.6f}] s contiguously",
                    vehicle=vid,
                )
            )
            continue
        # Position at every segment entry time τ_k must be the segment's start arc length.
        s_target = v.segment_start_m
        piece = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, c.shape[0] - 1)
        s_at = _poly_eval(c[piece], t - knots[piece])
        s_scale = max(1.0, v.path_length_m)
        bad = np.flatnonzero(np.abs(s_at - s_target) > REL_TOL * s_scale + 1e-12)
        for k in bad[:5]:
            out.append(
                Violation(
                    "kept_time",
                    f"vehicle {vid!r}: at τ_{k} = {t[k]:.6f} s it is at s = {s_at[k]:.9g} m, "
                    f"not at the segment boundary {s_target[k]:.9g} m",
                    vehicle=vid,
                    segment=int(k),
                    value=float(s_at[k] - s_target[k]),
                )
            )
        # v ≥ 0 exactly: minimum of each piece's v(t) polynomial.
        vmin, vmax = _extrema(_deriv(c, 1), h)
        v_min_all = min(v_min_all, float(np.min(vmin)))
        peak_v[vid] = float(max(np.max(vmax), -np.min(vmin)))
        for k in np.flatnonzero(vmin < -SPEED_TOL_MPS)[:5]:
            out.append(
                Violation(
                    "negative_speed",
                    f"vehicle {vid!r}: speed reaches {vmin[k]:.3g} m/s < 0 on "
                    f"[{knots[k]:.6f}, {knots[k + 1]:.6f}] s",
                    vehicle=vid,
                    value=float(vmin[k]),
                )
            )
        if continuous:
            _check_continuity(vid, v, c, knots, h, out)
        amin, amax = _extrema(_deriv(c, 2), h)
        jmin, jmax = _extrema(_deriv(c, 3), h)
        pa = float(max(-amin.min(), amax.max()))
        pj = float(max(-jmin.min(), jmax.max()))
        peak_a[vid], peak_j[vid] = pa, pj
        for kind, peak, lim, lo, hi, unit, name in (
            ("limit_a", pa, v.a_max_mps2, amin, amax, "m/s²", "acceleration"),
            ("limit_j", pj, v.j_max_mps3, jmin, jmax, "m/s³", "jerk"),
        ):
            if lim is None or peak <= lim * (1 + 1e-6):
                continue
            over = np.flatnonzero(np.maximum(-lo, hi) > lim * (1 + 1e-6))
            segs = sorted({int(np.searchsorted(t, knots[k], side="right") - 1) for k in over})
            out.append(
                Violation(
                    kind,
                    f"vehicle {vid!r}: peak |{name}| {peak:.3g} {unit} exceeds its limit "
                    f"{lim:.3g} {unit} on segments {_ranges(segs)}",
                    vehicle=vid,
                    value=peak,
                    limit=lim,
                )
            )
    figures["min_speed_mps"] = v_min_all
    figures["peak_speed_mps"] = peak_v
    figures["peak_abs_a_mps2"] = peak_a
    figures["peak_abs_j_mps3"] = peak_j


def _check_continuity(vid, v, c, knots, h, out):
    ends = np.stack([_poly_eval(_deriv(c, d), h) for d in range(3)], axis=1)  # (K, 3)
    starts = np.stack([c[:, 0], c[:, 1], 2 * c[:, 2]], axis=1)
    scale = np.maximum(1.0, np.abs(starts).max(axis=0))
    jump = np.abs(ends[:-1] - starts[1:]) / scale
    names = ("position", "speed", "acceleration")
    for k, d in zip(*np.nonzero(jump > CONT_TOL)):
        out.append(
            Violation(
                "continuity",
                f"vehicle {vid!r}: {names[d]} jumps by {jump[k, d] * scale[d]:.3g} at "
                f"t = {knots[k + 1]:.6f} s",
                vehicle=vid,
                value=float(jump[k, d] * scale[d]),
            )
        )
    start_ok = (
        abs(starts[0, 1] - v.v0_mps) <= CONT_TOL * max(1, v.v0_mps)
        and abs(starts[0, 2] - v.a0_mps2) <= CONT_TOL * max(1, abs(v.a0_mps2))
    )
    end_ok = abs(ends[-1, 1]) <= 1e-7 and abs(ends[-1, 2]) <= 1e-6
    if not start_ok:
        out.append(
            Violation(
                "boundary",
                f"vehicle {vid!r}: starts at v = {starts[0, 1]:.6g} m/s, a = "
                f"{starts[0, 2]:.6g} m/s², not at its initial state ({v.v0_mps}, {v.a0_mps2})",
                vehicle=vid,
            )
        )
    if not end_ok:
        out.append(
            Violation(
                "boundary",
                f"vehicle {vid!r}: does not end at rest (v = {ends[-1, 1]:.3g} m/s, "
                f"a = {ends[-1, 2]:.3g} m/s²)",
                vehicle=vid,
            )
        )


def _check_distance(problem, plan, tol_m, out, checks, figures):
    try:
        from .geometry.distance import min_footprint_distance
    except ImportError:  # geometry package not available: the check cannot run
        return
    checks.append("distance")
    # The distance certificate rests on a speed bound: use each trajectory's exact peak speed
    # (a smoothed profile may overshoot its segments' v_max).
    peaks = figures.get("peak_speed_mps", {})
    bound = [max(peaks.get(v, 0.0), 1e-6) for v in problem.vehicle_ids]
    res = min_footprint_distance(
        problem, plan.trajectories, tolerance_m=tol_m, speed_bound_mps=bound
    )
    figures["min_distance_m"] = res.distance_m
    if res.distance_m < 0:
        a, b = res.vehicles
        out.append(
            Violation(
                "distance",
                f"vehicles {a!r} and {b!r} come {-res.distance_m:.3f} m too close at "
                f"t = {res.time_s:.3f} s (footprints overlap)",
                vehicle=a,
                value=res.distance_m,
            )
        )


def _ranges(ints: list[int]) -> str:
    if not ints:
        return "-"
    parts, start, prev = [], ints[0], ints[0]
    for k in ints[1:] + [None]:
        if k is not None and k == prev + 1:
            prev = k
            continue
        parts.append(f"{start}" if start == prev else f"{start}-{prev}")
        if k is not None:
            start = prev = k
    return ", ".join(parts)
