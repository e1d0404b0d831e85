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
# Polynomials are stored coefficient-major: an array (d+1, n) holds n polynomials, row m their
# coefficients of t^m (local time on the piece). Every step is then an elementwise operation
# on rows of length n, fast for many small polynomials.


def _poly_eval(coeffs: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Evaluate coefficient-major polynomials at t (broadcast against ``coeffs[0]``)."""
    out = np.zeros(np.broadcast_shapes(coeffs.shape[1:], np.shape(t)))
    for m in range(coeffs.shape[0] - 1, -1, -1):
        out = out * t + coeffs[m]
    return out


def _deriv(coeffs: np.ndarray, k: int = 1) -> np.ndarray:
    """k-th derivative of coefficient-major polynomials (k rows fewer)."""
    for _ in range(k):
        coeffs = coeffs[1:] * np.arange(1.0, coeffs.shape[0])[:, None]
    return coeffs


def _extrema(
    coeffs: np.ndarray,
    h: np.ndarray,
    deriv: np.ndarray | None = None,
    at_h: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact minimum and maximum of each polynomial over ``[0, h_k]``.

    Candidates are the interval ends and the real roots of the derivative inside it. The
    polynomials are grouped by the derivative's effective degree: closed forms up to cubics,
    batched eigenvalues of companion matrices above (and for badly scaled cubics).

    Parameters
    ----------
    coeffs
        Coefficient-major polynomials, shape ``(d+1, n)``.
    h
        Interval lengths, shape ``(n,)``.
    deriv, at_h
        The derivative ``_deriv(coeffs)`` and the values at ``h``, if already known.

    Returns
    -------
    (ndarray, ndarray)
        Minimum and maximum of each polynomial, each of shape ``(n,)``.
    """
    d = _deriv(coeffs) if deriv is None else deriv
    ad = np.abs(d)
    tiny = 1e-14 * (np.maximum.reduce(ad, axis=0) + 1e-300)  # below: not a term
    lo = coeffs[0]  # the value at t = 0
    hi = _poly_eval(coeffs, h) if at_h is None else at_h
    lo, hi = np.fmin(lo, hi), np.fmax(lo, hi)  # nan-ignoring, like the roots below
    higher = np.zeros(h.size, dtype=bool)  # a higher term is significant
    for g in range(d.shape[0] - 1, 0, -1):
        term = ad[g] > tiny
        cols = np.flatnonzero(term & ~higher)  # the derivative has degree g
        higher |= term
        if cols.size == 0:
            continue
        roots = _real_roots(np.take(d[: g + 1], cols, axis=1), h[cols])  # nan where none
        with np.errstate(invalid="ignore"):
            r, k = np.nonzero((roots >= 0) & (roots <= h[cols]))
        cols = cols[k]
        vals = _poly_eval(np.take(coeffs, cols, axis=1), roots[r, k])
        np.fmin.at(lo, cols, vals)
        np.fmax.at(hi, cols, vals)
    return lo, hi


def _real_roots(d: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Real roots of polynomials of exact degree ``g`` (``d`` is ``(g+1, m)``), nan padded.

    A complex pair with ``|imag| <= 1e-9 (1 + |real|)`` counts as a (double) real root, as
    in the eigenvalue test. ``h``: the intervals that matter. Returns shape ``(g, m)``.
    """
    g = d.shape[0] - 1
    if g == 1:
        return -d[:1] / d[1:]
    if g == 2:
        return _quadratic_roots(d)
    if g == 3:
        return _cubic_roots(d, h)
    return _companion_roots(d)


def _companion_roots(d: np.ndarray) -> np.ndarray:
    """Real eigenvalues of the companion matrices of ``d`` (``(g+1, m)``), shape ``(g, m)``."""
    g, m = d.shape[0] - 1, d.shape[1]
    if m == 0:
        return np.empty((g, 0))
    comp = np.zeros((m, g, g))
    comp[:, 0, :] = (-d[g - 1 :: -1] / d[g]).T
    comp[:, np.arange(1, g), np.arange(g - 1)] = 1.0
    roots = np.linalg.eigvals(comp).T
    real = np.abs(roots.imag) <= 1e-9 * (1 + np.abs(roots.real))
    return np.where(real, roots.real, np.nan)


def _quadratic_roots(d: np.ndarray) -> np.ndarray:
    """Real roots of ``d0 + d1 t + d2 t²`` (``d2 != 0``), shape ``(2, m)``, nan padded."""
    c0, c1, c2 = d
    disc = c1 * c1 - 4 * c2 * c0
    out = np.empty((2, c0.size))
    with np.errstate(invalid="ignore", divide="ignore"):
        q = -0.5 * (c1 + np.copysign(np.sqrt(disc), c1))  # no cancellation
        re = -c1 / (2 * c2)  # of a complex pair, kept if it is nearly real
        near = np.sqrt(-disc) / (2 * np.abs(c2)) <= 1e-9 * (1 + np.abs(re))
        real = disc >= 0
        out[0] = np.where(real, q / c2, np.where(near, re, np.nan))
        out[1] = np.where(real, np.where(q != 0, c0 / q, out[0]), np.nan)
    return out


def _cubic_roots(d: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Real roots of ``d0 + d1 t + d2 t² + d3 t³`` (``d3 != 0``), shape ``(3, m)``, nan padded.

    Trigonometric form for three real roots, Cardano for one (plus the real part of a nearly
    real complex pair). Not polished: the value at an extremum is insensitive to its time.
    The closed form is accurate where the cubic term matters on ``[0, h]`` (then every root
    is within 1e4 h); the other cubics go to the eigenvalues.
    """
    b, c, e = d[2] / d[3], d[1] / d[3], d[0] / d[3]
    p3 = (c - b * b / 3) / 3
    q2 = ((2 * b * b * b - 9 * b * c) / 27 + e) / 2
    disc = q2 * q2 + p3 * p3 * p3  # not ** 3: a general power is slow
    shift = b / 3
    x = np.full((3, b.size), np.nan)
    three = disc < 0
    every = bool(three.all())
    if every or three.any():
        rows = slice(None) if every else np.flatnonzero(three)
        r = np.sqrt(-p3[rows])
        theta = np.arccos(np.minimum(np.maximum(q2[rows] / (p3[rows] * r), -1.0), 1.0)) / 3
        rc, rs = r * np.cos(theta), np.sqrt(3.0) * r * np.sin(theta)
        x[:, rows] = np.stack([2 * rc, rs - rc, -rs - rc]) - shift[rows]
    if not every:
        rows = np.flatnonzero(disc >= 0)
        sq, q = np.sqrt(disc[rows]), q2[rows]
        u, w = np.cbrt(sq - q), np.cbrt(-q - sq)
        x[0, rows] = u + w - shift[rows]
        pair = -(u + w) / 2 - shift[rows]  # real part of the complex pair
        near = np.sqrt(0.75) * np.abs(u - w) <= 1e-9 * (1 + np.abs(pair))
        x[1, rows[near]] = pair[near]
    h2 = 1e4 * h * h
    hard = np.flatnonzero(~((np.abs(b) <= 1e4 * h) & (np.abs(c) <= h2) & (np.abs(e) <= h2 * h)))
    if hard.size:
        x[:, hard] = _companion_roots(d[:, hard])
    return x


@dataclass(frozen=True)
class _Pieces:
    """The pieces of several vehicles' trajectories, and their entry times, concatenated.

    Attributes
    ----------
    vehicles
        Problem indices of the vehicles; ``j`` below is a position in this list.
    coeffs, h
        Coefficient-major polynomials (zero padded to a common degree) and durations of all
        pieces, ``(W, P)`` and ``(P,)``.
    knots
        All knots, vehicle after vehicle, ``(P + V,)``.
    piece_off, knot_off, time_off
        Start of vehicle ``j``'s pieces, knots and entry times, ``(V+1,)``.
    owner, left
        Per piece: its vehicle ``j`` and the index of its left knot.
    knot_owner, time_owner
        Per knot, per entry time: its vehicle ``j``.
    times
        All segment entry times (and path end times), ``(T,)``.
    """

    vehicles: list
    coeffs: np.ndarray
    h: np.ndarray
    knots: np.ndarray
    piece_off: np.ndarray
    knot_off: np.ndarray
    time_off: np.ndarray
    owner: np.ndarray
    left: np.ndarray
    knot_owner: np.ndarray
    time_owner: np.ndarray
    times: np.ndarray

    @classmethod
    def build(cls, vehicles, knots, coeffs, times, width) -> _Pieces:
        """Concatenate per-vehicle ``knots`` ``(K+1,)``, ``coeffs`` ``(K, w)`` and ``times``."""
        counts = np.array([c.shape[0] for c in coeffs])
        n_times = np.array([t.size for t in times])
        piece_off = np.concatenate(([0], np.cumsum(counts)))
        owner = np.repeat(np.arange(counts.size), counts)
        all_knots = np.concatenate(knots)
        left = np.arange(piece_off[-1]) + owner  # each vehicle has one knot more than pieces
        coeffs = [
            c if c.shape[1] == width else np.pad(c, ((0, 0), (0, width - c.shape[1])))
            for c in coeffs
        ]
        return cls(
            vehicles=list(vehicles),
            coeffs=np.ascontiguousarray(np.concatenate(coeffs).T),
            h=all_knots[left + 1] - all_knots[left],
            knots=all_knots,
            piece_off=piece_off,
            knot_off=piece_off + np.arange(counts.size + 1),
            time_off=np.concatenate(([0], np.cumsum(n_times))),
            owner=owner,
            left=left,
            knot_owner=np.repeat(np.arange(counts.size), counts + 1),
            time_owner=np.repeat(np.arange(counts.size), n_times),
            times=np.concatenate(times),
        )

    def reduce(self, ufunc, values: np.ndarray) -> np.ndarray:
        """Per-vehicle reduction of per-piece ``values`` (last axis; no vehicle is empty)."""
        return ufunc.reduceat(values, self.piece_off[:-1], axis=-1)


def _search_right(values, offsets, owner, queries, query_owner) -> np.ndarray:
    """``searchsorted(side="right")`` of each query in its owner's slice of ``values``.

    Each slice ``values[offsets[j]:offsets[j+1]]`` must be sorted. One search for all:
    complex numbers sort lexicographically, so ``owner + 1j * values`` is sorted as a whole.
    Returns indices within the slices.
    """
    keys = np.empty(values.size, dtype=complex)
    keys.real, keys.imag = owner, values
    q = np.empty(queries.size, dtype=complex)
    q.real, q.imag = query_owner, queries
    return np.searchsorted(keys, q, side="right") - offsets[query_owner]


def _by_owner(idx: np.ndarray, owner: np.ndarray) -> dict[int, list[int]]:
    """Group sorted indices by ``owner[idx]`` (nondecreasing along them)."""
    out: dict[int, list[int]] = {}
    for j, k in zip(owner[idx].tolist(), idx.tolist()):
        out.setdefault(j, []).append(k)
    return out


def _check_trajectories(problem, plan, times, out, checks, figures):
    checks += ["coverage", "kept_times", "v_nonnegative", "continuity", "boundary", "limits"]
    ids = problem.vehicle_ids
    n = min(len(problem.vehicles), len(plan.trajectories), len(times))
    # Per vehicle, O(1): a malformed or non-covering trajectory is reported and not checked
    # further; all the others are checked together.
    failed: dict[int, Violation] = {}
    good, knots_l, coeffs_l, width = [], [], [], 6
    for i, traj in enumerate(plan.trajectories[:n]):
        knots = np.asarray(traj.knots_s, dtype=float).ravel()
        c = np.asarray(traj.coeffs, dtype=float)
        if c.ndim != 2 or c.shape[0] != knots.size - 1 or c.shape[0] == 0:
            failed[i] = Violation(
                "format", f"vehicle {ids[i]!r}: malformed trajectory", vehicle=ids[i]
            )
            continue
        good.append(i)
        knots_l.append(knots)
        coeffs_l.append(c)
        width = max(width, c.shape[1])
    if good:
        pcs = _Pieces.build(good, knots_l, coeffs_l, [times[i] for i in good], width)
        t_first, t_last = pcs.times[pcs.time_off[:-1]], pcs.times[pcs.time_off[1:] - 1]
        tol = TIME_TOL_S + REL_TOL * np.maximum(1.0, np.abs(t_last))
        bad = np.abs(pcs.knots[pcs.knot_off[:-1]] - t_first) > tol
        bad |= np.abs(pcs.knots[pcs.knot_off[1:] - 1] - t_last) > tol
        bad[pcs.owner[pcs.h <= 0]] = True
        if bad.any():
            for j in np.flatnonzero(bad):
                i, t = good[j], times[good[j]]
                failed[i] = Violation(
                    "coverage",
                    f"vehicle {ids[i]!r}: the trajectory pieces do not cover [{t[0]:.6f}, "
                    f"{t[-1]:.6f}] s contiguously",
                    vehicle=ids[i],
                )
            keep = np.flatnonzero(~bad).tolist()
            good = [good[j] for j in keep]
            if good:
                pcs = _Pieces.build(
                    good,
                    [knots_l[j] for j in keep],
                    [coeffs_l[j] for j in keep],
                    [times[i] for i in good],
                    width,
                )
    found: dict[int, list[Violation]] = {}
    peak_a, peak_j, peak_v, v_min_all = {}, {}, {}, np.inf
    if good:
        vmin, vmax, amin, amax, jmin, jmax, found = _batched_checks(
            problem, pcs, plan.smoother != "none"
        )
        for j, i in enumerate(good):
            vid = ids[i]
            v_min_all = min(v_min_all, vmin[j])
            peak_v[vid] = max(vmax[j], -vmin[j])
            peak_a[vid] = max(-amin[j], amax[j])
            peak_j[vid] = max(-jmin[j], jmax[j])
    for i in range(n):
        if i in failed:
            out.append(failed[i])
        else:
            out += found.get(i, ())
    figures["min_speed_mps"] = v_min_all
    figures["peak_speed_mps"] = peak_v
    figures["peak_abs_a_mps2"] = peak_a
    figures["peak_abs_j_mps3"] = peak_j


def _batched_checks(problem, pcs: _Pieces, continuous: bool):
    """Kept times, v ≥ 0, continuity, boundary states and limits of all pieces at once.

    Returns
    -------
    tuple
        Per vehicle ``j``, the minimum and maximum of v, of a and of j (six lists of floats),
        then the violations by problem vehicle index, each vehicle's in the order: kept_time,
        negative_speed, continuity and boundary, limit_a, limit_j.
    """
    vehicles = [problem.vehicles[i] for i in pcs.vehicles]
    vids = [problem.vehicle_ids[i] for i in pcs.vehicles]
    c, h, knots = pcs.coeffs, pcs.h, pcs.knots
    found: dict[int, list[list[Violation]]] = {}

    def add(j: int, check: int, violation: Violation) -> None:
        found.setdefault(j, [[], [], [], [], []])[check].append(violation)

    # s, v, a, j and snap of every piece, and their values at the piece ends.
    ds = [c]
    for _ in range(4):
        ds.append(_deriv(ds[-1]))
    at_h = [_poly_eval(x, h) for x in ds[:4]]

    # Position at every segment entry time τ_k must be the segment's start arc length.
    t, t_owner, t_off = pcs.times, pcs.time_owner, pcs.time_off
    k = _search_right(knots, pcs.knot_off, pcs.knot_owner, t, t_owner) - 1
    k = np.minimum(np.maximum(k, 0), np.diff(pcs.piece_off)[t_owner] - 1) + pcs.piece_off[t_owner]
    s_at = _poly_eval(np.take(c, k, axis=1), t - knots[pcs.left[k]])
    s_target = np.concatenate([v.segment_start_m for v in vehicles])
    err = np.abs(s_at - s_target)
    # The tolerance scales with the path length: flag with a slightly smaller one from the
    # cumulative lengths, then decide with the exact one (rarely needed).
    approx = np.maximum(1.0, s_target[t_off[1:] - 1])
    maybe = np.flatnonzero(err > REL_TOL * (1 - 1e-6) * approx[t_owner] + 1e-12)
    for j, rows in _by_owner(maybe, t_owner).items():
        limit = REL_TOL * max(1.0, vehicles[j].path_length_m) + 1e-12
        for r in [r for r in rows if err[r] > limit][:5]:
            kk = r - int(t_off[j])
            add(
                j,
                0,
                Violation(
                    "kept_time",
                    f"vehicle {vids[j]!r}: at τ_{kk} = {t[r]:.6f} s it is at s = "
                    f"{s_at[r]:.9g} m, not at the segment boundary {s_target[r]:.9g} m",
                    vehicle=vids[j],
                    segment=kk,
                    value=float(s_at[r] - s_target[r]),
                ),
            )
    # v ≥ 0 exactly: minimum of each piece's v(t) polynomial.
    vmin, vmax = _extrema(ds[1], h, ds[2], at_h[1])
    for j, rows in _by_owner(np.flatnonzero(vmin < -SPEED_TOL_MPS), pcs.owner).items():
        for r in rows[:5]:
            add(
                j,
                1,
                Violation(
                    "negative_speed",
                    f"vehicle {vids[j]!r}: speed reaches {vmin[r]:.3g} m/s < 0 on "
                    f"[{knots[pcs.left[r]]:.6f}, {knots[pcs.left[r] + 1]:.6f}] s",
                    vehicle=vids[j],
                    value=float(vmin[r]),
                ),
            )
    if continuous:
        _check_continuity(vids, vehicles, pcs, at_h[:3], lambda j, v: add(j, 2, v))
    amin, amax = _extrema(ds[2], h, ds[3], at_h[2])
    jmin, jmax = _extrema(ds[3], h, ds[4], at_h[3])
    extremes = [
        pcs.reduce(f, x).tolist()
        for f, x in zip([np.minimum, np.maximum] * 3, (vmin, vmax, amin, amax, jmin, jmax))
    ]
    for check, kind, lo, hi in ((3, "limit_a", amin, amax), (4, "limit_j", jmin, jmax)):
        for j, violation in _limit_violations(kind, vids, vehicles, pcs, lo, hi, extremes):
            add(j, check, violation)
    by_vehicle = {pcs.vehicles[j]: [x for group in g for x in group] for j, g in found.items()}
    return (*extremes, by_vehicle)


def _check_continuity(vids, vehicles, pcs: _Pieces, ends, add) -> None:
    """Jumps of s, v and a at the inner knots, and the boundary states, of all vehicles.

    ``ends`` holds s, v and a at the end of every piece (three ``(P,)`` arrays).
    ``add(j, violation)`` receives the findings of vehicle ``j``, each vehicle's in the
    order: jumps (by knot, then s, v, a), start state, end state.
    """
    c, owner, first, last = pcs.coeffs, pcs.owner, pcs.piece_off[:-1], pcs.piece_off[1:] - 1
    starts = (c[0], c[1], 2 * c[2])
    inner = np.ones(owner.size - 1, dtype=bool)
    inner[last[:-1]] = False  # one vehicle's last piece, the next one's first
    jumps = []
    for d in range(3):
        scale = np.maximum(1.0, pcs.reduce(np.maximum, np.abs(starts[d])))
        jump = np.abs(ends[d][:-1] - starts[d][1:]) / scale[owner[1:]]
        for k in np.flatnonzero((jump > CONT_TOL) & inner).tolist():
            jumps.append((k, d, float(jump[k] * scale[owner[k]])))
    names = ("position", "speed", "acceleration")
    for k, d, size in sorted(jumps):
        j = int(owner[k])
        add(
            j,
            Violation(
                "continuity",
                f"vehicle {vids[j]!r}: {names[d]} jumps by {size:.3g} at "
                f"t = {pcs.knots[pcs.left[k] + 1]:.6f} s",
                vehicle=vids[j],
                value=size,
            ),
        )
    v0 = np.array([v.v0_mps for v in vehicles], dtype=float)
    a0 = np.array([v.a0_mps2 for v in vehicles], dtype=float)
    v_start, a_start = starts[1][first], starts[2][first]
    start_ok = (np.abs(v_start - v0) <= CONT_TOL * np.maximum(1, v0)) & (
        np.abs(a_start - a0) <= CONT_TOL * np.maximum(1, np.abs(a0))
    )
    for j in np.flatnonzero(~start_ok):
        v = vehicles[j]
        add(
            j,
            Violation(
                "boundary",
                f"vehicle {vids[j]!r}: starts at v = {v_start[j]:.6g} m/s, a = "
                f"{a_start[j]:.6g} m/s², not at its initial state ({v.v0_mps}, {v.a0_mps2})",
                vehicle=vids[j],
            ),
        )
    v_end, a_end = ends[1][last], ends[2][last]
    for j in np.flatnonzero((np.abs(v_end) > 1e-7) | (np.abs(a_end) > 1e-6)):
        add(
            j,
            Violation(
                "boundary",
                f"vehicle {vids[j]!r}: does not end at rest (v = {v_end[j]:.3g} m/s, "
                f"a = {a_end[j]:.3g} m/s²)",
                vehicle=vids[j],
            ),
        )


_LIMITS = {
    "limit_a": ("a_max_mps2", "m/s²", "acceleration", 2),
    "limit_j": ("j_max_mps3", "m/s³", "jerk", 4),
}


def _limit_violations(kind, vids, vehicles, pcs: _Pieces, lo, hi, extremes):
    """Vehicles over their acceleration (or jerk) limit, and the segments where they are.

    ``lo``/``hi`` are the per-piece extremes, ``extremes`` the per-vehicle ones (as returned
    by :func:`_batched_checks`). Yields ``(j, violation)``.
    """
    key, unit, name, m = _LIMITS[kind]
    lims = [getattr(v, key) for v in vehicles]
    peaks = [max(-a, b) for a, b in zip(extremes[m], extremes[m + 1])]
    over_j = [
        j for j, (x, p) in enumerate(zip(lims, peaks)) if x is not None and not p <= x * (1 + 1e-6)
    ]
    if not over_j:
        return
    thr = np.array([np.nan if x is None else x for x in lims]) * (1 + 1e-6)
    with np.errstate(invalid="ignore"):
        over = np.flatnonzero(np.maximum(-lo, hi) > thr[pcs.owner])
    segs = _segment_ranges(pcs, over)
    for j in over_j:
        yield (
            j,
            Violation(
                kind,
                f"vehicle {vids[j]!r}: peak |{name}| {peaks[j]:.3g} {unit} exceeds its limit "
                f"{lims[j]:.3g} {unit} on segments {segs.get(j, '-')}",
                vehicle=vids[j],
                value=peaks[j],
                limit=lims[j],
            ),
        )


def _segment_ranges(pcs: _Pieces, pieces: np.ndarray) -> dict[int, str]:
    """Per vehicle ``j``, the segments (by entry time) in which ``pieces`` start, as ranges."""
    if pieces.size == 0:
        return {}
    o, start = pcs.owner[pieces], pcs.knots[pcs.left[pieces]]
    t, t_owner, t_off = pcs.times, pcs.time_owner, pcs.time_off
    if not np.all((t[1:] >= t[:-1]) | (t_owner[1:] != t_owner[:-1])):
        # Times not increasing (an invalid schedule): piece by piece, as the binary search on
        # an unsorted array has it (a batched search would reuse bounds between queries).
        out = {}
        for j, rows in _by_owner(pieces, pcs.owner).items():
            tj = t[t_off[j] : t_off[j + 1]]
            starts = pcs.knots[pcs.left[rows]].tolist()
            out[j] = _ranges(
                sorted({int(np.searchsorted(tj, x, side="right")) - 1 for x in starts})
            )
        return out
    seg = _search_right(t, t_off, t_owner, start, o) - 1  # nondecreasing per vehicle
    # runs of consecutive segments, vehicle by vehicle
    run = np.ones(seg.size, dtype=bool)
    run[1:] = (o[1:] != o[:-1]) | (seg[1:] > seg[:-1] + 1)
    first = np.flatnonzero(run)
    last = np.append(first[1:] - 1, seg.size - 1)
    text = [
        str(a) if a == b else f"{a}-{b}" for a, b in zip(seg[first].tolist(), seg[last].tolist())
    ]
    o = o[first]
    cut = np.flatnonzero(np.diff(o)) + 1
    starts, ends = [0, *cut.tolist()], [*cut.tolist(), len(text)]
    return {j: ", ".join(text[a:b]) for j, a, b in zip(o[starts].tolist(), starts, ends)}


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
