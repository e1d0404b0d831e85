"""Trajectory-level checks, exact: coverage, kept segment times, v ≥ 0, rest nodes,
continuity, limits.

All vehicles' pieces are checked at once on flat arrays (:class:`_Pieces`); the findings are
reported vehicle by vehicle in the order of the checks. Extrema come from the real roots of
each piece's derivative (:mod:`.roots`, the verifier's own polynomial code), not from
sampling.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .report import CONT_TOL, REL_TOL, SPEED_TOL_MPS, TIME_TOL_S, Violation
from .roots import derivative, extrema, poly_eval

__all__ = ["check_trajectories", "ranges"]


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


def check_trajectories(problem, plan, times, out, checks, figures):
    """Every exact check of the plan's trajectories against the :func:`.vehicle_times`.

    ``plan`` needs ``trajectories`` and ``continuous`` (continuity and boundary states are
    checked only for a continuous plan). Findings per vehicle, in the order: format or
    coverage (then nothing else), kept_time, negative_speed, rest_node (the speed just before
    and just after every rest node's τ_k is 0, continuous plan or not), continuity and
    boundary, limit_a, limit_j. Figures: ``min_speed_mps`` and, per vehicle id, ``peak_speed_mps``,
    ``peak_abs_a_mps2``, ``peak_abs_j_mps3``, ``max_speed_jump_mps`` and
    ``max_accel_jump_mps2`` (the largest jump of v and of a at a knot, from the initial state
    at the start and to rest at the arrival; 0 when there is none).

    A discontinuous plan (``plan.continuous`` False, the ``none`` smoother) is not checked
    for jumps, but its jumps are driven: where v jumps the peak ``|a|`` is infinite, where v
    or a jumps the peak ``|j|``, so that a vehicle with ``a_max`` (``j_max``) is over it.
    """
    checks += ["coverage", "kept_times", "v_nonnegative", "rest_nodes", "continuity",
               "boundary", "limits"]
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
    jump_v, jump_a = {}, {}
    if good:
        (vmin, vmax, amin, amax, jmin, jmax), jumps, found = _batched_checks(
            problem, pcs, plan.continuous
        )
        for j, i in enumerate(good):
            vid = ids[i]
            v_min_all = min(v_min_all, vmin[j])
            peak_v[vid] = max(vmax[j], -vmin[j])
            peak_a[vid] = max(-amin[j], amax[j])
            peak_j[vid] = max(-jmin[j], jmax[j])
            jump_v[vid], jump_a[vid] = float(jumps.largest[0, j]), float(jumps.largest[1, j])
    for i in range(n):
        if i in failed:
            out.append(failed[i])
        else:
            out += found.get(i, ())
    figures["min_speed_mps"] = v_min_all
    figures["peak_speed_mps"] = peak_v
    figures["peak_abs_a_mps2"] = peak_a
    figures["peak_abs_j_mps3"] = peak_j
    figures["max_speed_jump_mps"] = jump_v
    figures["max_accel_jump_mps2"] = jump_a


def _batched_checks(problem, pcs: _Pieces, continuous: bool):
    """Kept times, v ≥ 0, continuity, boundary states and limits of all pieces at once.

    Returns
    -------
    tuple
        Per vehicle ``j``, the minimum and maximum of v, of a and of j (six lists of floats;
        in a discontinuous plan a speed jump makes the peak |a| infinite, and a jump of v or
        a the peak |j|), the :class:`_Jumps`, then the violations by problem vehicle index,
        each vehicle's in the order: kept_time, negative_speed, continuity and boundary,
        limit_a, limit_j.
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
        ds.append(derivative(ds[-1]))
    at_h = [poly_eval(x, h) for x in ds[:4]]

    # Position at every segment entry time τ_k must be the segment's start arc length.
    t, t_owner, t_off = pcs.times, pcs.time_owner, pcs.time_off
    k = _search_right(knots, pcs.knot_off, pcs.knot_owner, t, t_owner) - 1
    k = np.minimum(np.maximum(k, 0), np.diff(pcs.piece_off)[t_owner] - 1) + pcs.piece_off[t_owner]
    s_at = poly_eval(np.take(c, k, axis=1), t - knots[pcs.left[k]])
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
    vmin, vmax = extrema(ds[1], h, ds[2], at_h[1])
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
    _check_rest_nodes(vids, vehicles, pcs, ds[1], lambda j, v: add(j, 1, v))
    if continuous:
        _check_continuity(vids, vehicles, pcs, at_h[:3], lambda j, v: add(j, 2, v))
    amin, amax = extrema(ds[2], h, ds[3], at_h[2])
    jmin, jmax = extrema(ds[3], h, ds[4], at_h[3])
    extremes = [
        pcs.reduce(f, x).tolist()
        for f, x in zip([np.minimum, np.maximum] * 3, (vmin, vmax, amin, amax, jmin, jmax))
    ]
    jumps = _jumps(vehicles, pcs, at_h[:3])
    if not continuous:
        # A plan that does not claim continuity is not checked for jumps, but it is driven:
        # a speed jump is an impulse of acceleration, a jump of v or a one of jerk.
        v_jump, a_jump = jumps.largest[0] > 0, jumps.largest[1] > 0
        extremes[3] = np.where(v_jump, np.inf, extremes[3]).tolist()
        extremes[5] = np.where(v_jump | a_jump, np.inf, extremes[5]).tolist()
    for check, kind, lo, hi in ((3, "limit_a", amin, amax), (4, "limit_j", jmin, jmax)):
        for j, violation in _limit_violations(kind, vids, vehicles, pcs, lo, hi, extremes,
                                              jumps):
            add(j, check, violation)
    by_vehicle = {pcs.vehicles[j]: [x for group in g for x in group] for j, g in found.items()}
    return extremes, jumps, by_vehicle


REST_TOL_MPS = 1e-7  # |v| at a rest node (as at the arrival)


def _check_rest_nodes(vids, vehicles, pcs: _Pieces, vel, add) -> None:
    """``v = 0`` on both sides of every rest node's entry time τ_k (``vel``: the pieces'
    speed polynomials); ``add(j, violation)`` gets the findings of vehicle ``j``."""
    counts = np.array([v.stop_boundaries.size for v in vehicles])
    if not counts.any():
        return
    owner = np.repeat(np.arange(len(vehicles)), counts)
    boundary = np.concatenate([v.stop_boundaries for v in vehicles])
    t = pcs.times[pcs.time_off[owner] + boundary]
    n_pieces = np.diff(pcs.piece_off)[owner]
    right = np.clip(_search_right(pcs.knots, pcs.knot_off, pcs.knot_owner, t, owner) - 1,
                    0, n_pieces - 1)
    at_knot = np.abs(t - pcs.knots[pcs.knot_off[owner] + right]) <= TIME_TOL_S
    left = np.where(at_knot, np.maximum(right - 1, 0), right)
    speeds = []
    for local in (left, right):
        k = local + pcs.piece_off[owner]
        speeds.append(poly_eval(np.take(vel, k, axis=1), t - pcs.knots[pcs.left[k]]))
    v = np.where(np.abs(speeds[0]) >= np.abs(speeds[1]), speeds[0], speeds[1])
    for r in np.flatnonzero(np.abs(v) > REST_TOL_MPS).tolist():
        j, kk = int(owner[r]), int(boundary[r])
        add(j, Violation(
            "rest_node",
            f"vehicle {vids[j]!r}: not at rest at its stop at boundary {kk} (τ_{kk} = "
            f"{t[r]:.6f} s): v = {v[r]:.3g} m/s", vehicle=vids[j], segment=kk,
            value=float(v[r])))


@dataclass(frozen=True)
class _Jumps:
    """Jumps of v and a at every knot, the ends included: into the first piece from the
    vehicle's initial state ``(v0, a0)``, between pieces, and from the last piece to rest.

    Attributes
    ----------
    before, after
        ``(2, K)``: v and a just before and just after every knot of :class:`_Pieces`.
    big
        ``(2, K)``: the jump exceeds the continuity tolerance (relative to the vehicle's
        largest |v|, resp. |a|, at its knots, and at least 1).
    largest
        ``(2, V)``: per vehicle ``j``, its largest such jump of v and of a (0 if none).
    """

    before: np.ndarray
    after: np.ndarray
    big: np.ndarray
    largest: np.ndarray


def _jumps(vehicles, pcs: _Pieces, ends) -> _Jumps:
    """The :class:`_Jumps` of all vehicles; ``ends`` holds s, v and a at every piece end."""
    c, n_knots = pcs.coeffs, pcs.knots.size
    first, last = pcs.knot_off[:-1], pcs.knot_off[1:] - 1
    before, after = np.empty((2, n_knots)), np.empty((2, n_knots))
    after[:, pcs.left] = c[1], 2 * c[2]
    before[:, pcs.left + 1] = ends[1], ends[2]
    before[:, first] = [[v.v0_mps for v in vehicles], [v.a0_mps2 for v in vehicles]]
    after[:, last] = 0.0
    size = np.abs(after - before)
    scale = np.maximum.reduceat(np.maximum(np.abs(before), np.abs(after)), first, axis=1)
    big = size > CONT_TOL * np.maximum(1.0, scale)[:, pcs.knot_owner]
    largest = np.maximum.reduceat(np.where(big, size, 0.0), first, axis=1)
    return _Jumps(before, after, big, largest)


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


def _limit_violations(kind, vids, vehicles, pcs: _Pieces, lo, hi, extremes, jumps):
    """Vehicles over their acceleration (or jerk) limit, and the segments where they are.

    ``lo``/``hi`` are the per-piece extremes, ``extremes`` the per-vehicle ones (as returned
    by :func:`_batched_checks`): an infinite peak comes from the ``jumps``, and the message
    says where the first one is. Yields ``(j, violation)``.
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
        if np.isinf(peaks[j]):
            yield j, _jump_violation(kind, vids[j], lims[j], pcs, jumps, j)
            continue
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


def _jump_violation(kind, vid, limit, pcs: _Pieces, jumps: _Jumps, j: int) -> Violation:
    """The limit exceedance of a vehicle whose v (or, for the jerk, a) jumps: where the
    first jump is, how big, and how many there are."""
    _, unit, name, _ = _LIMITS[kind]
    a, b = pcs.knot_off[j], pcs.knot_off[j + 1]
    big = jumps.big[:, a:b]
    at = np.flatnonzero(big[0] if kind == "limit_a" else big[0] | big[1])
    k = int(at[0])
    d = 0 if big[0, k] else 1  # a speed jump, else (jerk only) an acceleration jump
    was, now = jumps.before[d, a + k], jumps.after[d, a + k]
    t = float(pcs.knots[a + k])
    times = pcs.times[pcs.time_off[j] : pcs.time_off[j + 1]]
    seg = int(np.searchsorted(times, t + TIME_TOL_S, side="right")) - 1
    where = "arrival" if seg >= times.size - 1 else f"segment {max(seg, 0)}"
    what, u = (("speed", "m/s"), ("acceleration", "m/s²"))[d]
    message = (f"vehicle {vid!r}: {what} jumps by {abs(now - was):.3g} {u} ({was:.3g} → "
               f"{now:.3g} {u}) at t = {t:.6g} s ({where}): infinite {name}, over its limit "
               f"{limit:.3g} {unit}")
    if at.size > 1:
        message += f"; {at.size} jumps in all, the largest {jumps.largest[d, j]:.3g} {u}"
    return Violation(kind, message, vehicle=vid, segment=min(max(seg, 0), times.size - 2),
                     value=float("inf"), limit=limit)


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
            out[j] = ranges(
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



def ranges(ints: list[int]) -> str:
    """Sorted integers as ranges, ``[0, 1, 2, 5, 7, 8]`` → ``"0-2, 5, 7-8"`` (``"-"`` if none)."""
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
