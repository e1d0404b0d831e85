"""The ``zone_spline`` smoother: the ``spline`` QP that keeps only the zone-boundary times.

Method
------
The ``spline`` smoother keeps every segment entry time ``τ_k``: ``s(τ_k)`` is the arc length
at the start of segment ``k``. The collision-free guarantee needs far less: a vehicle must
be before a zone until its planned entry and past it by its planned exit. Here every
boundary gets a code (:func:`boundary_codes`):

* ``KEPT``, ``s(τ_k) = S_k`` as in ``spline``: the path ends, the rest nodes (at rest) and,
  by default, every boundary where one of the vehicle's zone occupancies starts or ends
  (``zones_exact=False``: the entry ``BEFORE`` and the exit ``PASSED`` instead);
* ``PASSED``, ``s(τ_k) ≥ S_k``, and ``BEFORE``, ``s(τ_k) ≤ S_k``: the entry and the exit of a
  segment at ``v_max`` (it then takes at least its schedule time; the reverse at ``v_min``);
* ``FREE``: the position at the knot is an unknown.

The QP is the ``spline``'s (same knots, same knot times, same ``∫ j²``, Bernstein rows for
``v ≥ 0`` and the limits) on a relabelling of the paper's pieces: the segments between two
``KEPT`` boundaries form one stretch whose inner boundaries are free knots, as the
three-phase knots inside a segment are for ``spline``; ``PASSED`` / ``BEFORE`` add one
linear row on the knot's position (:func:`knot_rows`). So the smoother can spread a speed
change over the neighbouring segments instead of making it at a fixed point in time.

The trajectory's passage time at every boundary (the root of ``s(t) = S_k``, by bisection:
``s`` is nondecreasing since ``v ≥ 0`` is certified exactly) gives the plan's schedule: the
speeds ``ℓ_k / (τ'_{k+1} − τ'_k)``, whose entry times are ``τ'``. A vehicle whose retimed
speeds leave their bounds ``[v_min, v_max]`` is smoothed again with the durations of the
offending segments bounded by their schedule's (twice), then with every boundary of their
stretches kept; a vehicle over its limits, or still out of bounds, gets the ``spline``
trajectory with every ``τ_k`` kept whenever that one is better.

Guarantees
----------
* A vehicle is at each ``KEPT`` boundary exactly at the input schedule's time of it, at or
  past a ``PASSED`` one, at or before a ``BEFORE`` one, with ``v ≥ 0`` throughout. So its zone
  occupancies lie within the input schedule's (the same intervals with ``zones_exact``),
  and the crossing orders and arrival times are the input's, as is the mean travel time.
* The retimed speeds lie within the bounds (to a relative 1e-12); only then is a vehicle
  retimed. The returned :class:`~traffic_opt.smoothing.SmootherResult` carries the retimed
  schedule (``schedule``, ``None`` when no vehicle was retimed), and
  :func:`traffic_opt.smooth` verifies the plan against it: zones, speeds, kept times,
  limits and, in geometric problems, the plane distance, all re-derived independently.
* With ``time_limit_s`` or ``work_limit`` all QPs share the budget, as in ``spline``.

What the freedom buys is measured, not proven: with the LP's ratio and start/stop rows at
the whole ``a_max`` (:func:`traffic_opt.drivable.drivable_plan`) the 30-AGV warehouse
scenarios stayed within ``a_max`` and ``j_max`` where ``spline`` needs the 0.69 min-jerk
share (``python -m benchmarks.drivability --zones``; ``docs/spline.md``).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..polynomials import poly_eval
from .base import SmootherResult
from .paper import Pieces
from .spline import SplineSmoother, fleet_coefficients
from .spline_budget import QPBudget
from .spline_choice import choose

__all__ = [
    "BEFORE",
    "FREE",
    "KEPT",
    "PASSED",
    "ZoneSplineSmoother",
    "boundary_codes",
    "knot_rows",
    "passage_times",
    "stretch_labels",
]

# Retimed speeds must lie within the bounds to this relative margin, a thousandth of the
# verifier's (verification.REL_TOL, 1e-9).
_BOUND_RTOL = 1e-12
# A speed within this share of its bound is at the bound (boundary_codes).
_TIGHT_RTOL = 1e-6
# Passes that repair retimed speeds out of their bounds (see ZoneSplineSmoother.smooth).
_REPAIRS = 3


FREE, PASSED, BEFORE, KEPT = 0, 1, 2, 3  # boundary codes (PASSED | BEFORE == KEPT)


def boundary_codes(
    problem, speed_mps: np.ndarray | None = None, *, zones_exact: bool = True
) -> tuple[np.ndarray, ...]:
    """Per vehicle, one code per boundary ``0 … n_segments``: what its time must keep.

    ``KEPT``: the trajectory is at the boundary at its schedule time τ (the path ends, the
    rest nodes, and the zone entries and exits with ``zones_exact``). ``PASSED``: it is at or
    past the boundary at τ (its passage τ' ≤ τ); ``BEFORE``: at or before it (τ' ≥ τ);
    ``FREE``: anything. Without ``zones_exact`` a zone entry is ``BEFORE`` and an exit
    ``PASSED``, so the occupancy can only shrink within the schedule's interval.

    With the schedule's ``speed_mps``, a segment at ``v_max`` gets ``PASSED`` at its entry
    and ``BEFORE`` at its exit (it cannot be traversed faster), one at ``v_min`` the
    reverse: its retimed mean speed stays within its bounds. A boundary with both is
    ``KEPT``. (Without this, smoothing a ramp onto a stretch at ``v_max`` pushed the mean
    speeds of the next segments 0.1–5 % over v_max: measured on the warehouse scenarios.)
    """
    codes = [np.zeros(v.n_segments + 1, dtype=int) for v in problem.vehicles]
    for c, v in zip(codes, problem.vehicles):
        c[[0, -1]] = KEPT
        c[v.stop_boundaries] = KEPT
    index = {vid: i for i, vid in enumerate(problem.vehicle_ids)}
    for z in problem.conflicts:
        for vid, (first, last) in zip(z.vehicles, z.segments):
            c = codes[index[vid]]
            c[first] |= KEPT if zones_exact else BEFORE
            c[last + 1] |= KEPT if zones_exact else PASSED
    if speed_mps is not None:
        v = np.asarray(speed_mps, dtype=float)
        local = np.arange(problem.n_segments) - problem.offsets[problem.segment_vehicle]
        veh = problem.segment_vehicle
        for tight, entry, exit_ in (
            (v >= problem.v_max_mps * (1 - _TIGHT_RTOL), PASSED, BEFORE),
            (v <= problem.v_min_mps * (1 + _TIGHT_RTOL), BEFORE, PASSED),
        ):
            for k in np.flatnonzero(tight):
                c = codes[veh[k]]
                c[local[k]] |= entry
                c[local[k] + 1] |= exit_
    return tuple(codes)


def stretch_labels(problem, codes: tuple[np.ndarray, ...]) -> np.ndarray:
    """Per flat segment, the flat index of the first segment of its stretch: the segments
    from one ``KEPT`` boundary to the next share a label."""
    lab = np.empty(problem.n_segments, dtype=int)
    for i, v in enumerate(problem.vehicles):
        o, k, kept = int(problem.offsets[i]), np.arange(v.n_segments), _kept(codes[i])
        lab[o : o + v.n_segments] = o + kept[np.searchsorted(kept, k, side="right") - 1]
    return lab


def knot_rows(problem, codes: tuple[np.ndarray, ...], vidx: np.ndarray, segment: np.ndarray):
    """The position rows of the ``PASSED`` and ``BEFORE`` boundaries of the vehicles
    ``vidx``, as :func:`.spline_qp.optimise` takes them, on pieces whose flat segments are
    ``segment`` (nondecreasing): ``s ≥ S`` on the piece that starts at a ``PASSED``
    boundary, ``s ≤ S`` on the piece that ends at a ``BEFORE`` one (with ``v ≥ 0`` both are
    the condition at the boundary's knot)."""
    out = []
    for code, sign, side in ((PASSED, -1.0, "left"), (BEFORE, 1.0, "right")):
        pk, pos = [], []
        for i in vidx:
            b = np.flatnonzero(codes[i] == code)
            seg = problem.offsets[i] + b - (1 if code == BEFORE else 0)
            p = np.searchsorted(segment, seg, side=side) - (1 if code == BEFORE else 0)
            pk.append(p)
            pos.append(problem.vehicles[i].segment_start_m[b])
        if pk:
            out.append((sign, np.concatenate(pk), np.concatenate(pos)))
    return out


def passage_times(
    knots_s: np.ndarray, coeffs: np.ndarray, positions_m: np.ndarray, iterations: int = 80
) -> np.ndarray:
    """Times at which a nondecreasing piecewise polynomial ``s(t)`` reaches ``positions_m``.

    ``knots_s`` ``(P+1,)`` and ``coeffs`` ``(P, d)`` (ascending, local time) are one
    trajectory; ``positions_m`` lie within its range. The piece is found by the pieces'
    start positions, then the root of ``s(t) − S`` in it by bisection (``s`` is monotone, so
    bisection cannot miss it; 80 halvings reach the rounding of the piece's duration). On a
    stretch at rest exactly at ``S`` any time of the stretch is a root.
    """
    j = _piece_of(coeffs, positions_m)
    return knots_s[j] + _bisect(coeffs[j], np.diff(knots_s)[j], positions_m, iterations)


def _piece_of(coeffs: np.ndarray, positions_m: np.ndarray) -> np.ndarray:
    """The piece of a nondecreasing trajectory that reaches each position (by start)."""
    s0 = coeffs[:, 0]
    return np.clip(np.searchsorted(s0, positions_m, side="right") - 1, 0, s0.size - 1)


def _bisect(c: np.ndarray, h: np.ndarray, positions_m: np.ndarray, iterations: int = 80):
    """Local times in ``[0, h]`` where the pieces ``c`` reach ``positions_m`` (bisection)."""
    lo, hi = np.zeros(h.size), np.array(h, dtype=float)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        below = poly_eval(c, mid) < positions_m
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return 0.5 * (lo + hi)


class ZoneSplineSmoother(SplineSmoother):
    """``spline`` with only the zone-boundary, rest-node and path-end times kept.

    Parameters
    ----------
    zones_exact
        Keep every zone entry and exit time exactly (default); ``False``: only as bounds
        (at or before the entry at its time, at or past the exit at its time), see
        :func:`boundary_codes`.
    subdivisions, limits, limit_subdivisions, solver, time_limit_s, work_limit
        As in :class:`~traffic_opt.smoothing.spline.SplineSmoother`.

    Notes
    -----
    The result's ``schedule`` is the retimed schedule the trajectories keep (see the module
    docstring for the guarantees); ``info`` has one ``SplineInfo`` per vehicle, from the QP
    whose trajectory the vehicle got.
    """

    name = "zone_spline"
    continuous = True

    def __init__(
        self,
        *,
        zones_exact: bool = True,
        subdivisions: int = 4,
        limits: bool = True,
        limit_subdivisions: int = 8,
        solver: str = "clarabel",
        time_limit_s: float | None = None,
        work_limit: float | None = None,
    ):
        super().__init__(
            subdivisions=subdivisions,
            limits=limits,
            limit_subdivisions=limit_subdivisions,
            solver=solver,
            time_limit_s=time_limit_s,
            work_limit=work_limit,
        )
        self.zones_exact = zones_exact

    def smooth(self, schedule) -> SmootherResult:
        """The trajectories, the retimed schedule, one ``SplineInfo`` per vehicle."""
        self.check_options()
        problem = schedule.problem
        vehicles = problem.vehicles
        V = len(vehicles)
        pieces, a_max, j_max, h_all, paper_cost, options = self.fleet_inputs(schedule)
        t_start = time.perf_counter()
        deadline = None if self.time_limit_s is None else t_start + float(self.time_limit_s)
        budget = QPBudget(deadline, self.work_limit)
        codes = list(boundary_codes(problem, schedule.speed_mps, zones_exact=self.zones_exact))
        times = schedule.times_s
        # per vehicle, the best so far: (relative excess, info, trajectory, speeds or None)
        best: list = [None] * V
        todo, timed_out = np.arange(V), False

        def v_max_of(i):
            return problem.v_max_mps[problem.offsets[i] : problem.offsets[i + 1]]

        def run(grouped, sub, sub_h, idx, opts):
            """The QP for the vehicles ``idx`` (pieces ``grouped`` into the QP's segments),
            the choice per vehicle, and whether the budget cut it."""
            veh = [vehicles[i] for i in idx]
            c = fleet_coefficients(
                grouped,
                np.arange(idx.size),
                veh,
                paper_cost[idx],
                a_max[idx],
                j_max[idx],
                opts,
                budget,
            )
            inf_s, out_s = choose(
                sub,
                sub_h,
                c[0],
                c[1],
                c[2],
                veh,
                paper_cost[idx],
                a_max[idx],
                j_max[idx],
                c[3],
                c[4],
            )
            return inf_s, out_s, c[5]

        for attempt in range(1 + _REPAIRS):
            # The stretches between KEPT boundaries are the QP's "segments": their inner
            # boundaries are free knots, with position rows where they are PASSED or BEFORE.
            # A repair bounds the duration of a segment whose retimed speed left its bounds
            # by its schedule duration (from below if too fast, from above if too slow);
            # the last one keeps every boundary of the stretches that still do.
            lab = stretch_labels(problem, codes)
            sub, sub_h = _sub_pieces(pieces, h_all, todo)
            rows = knot_rows(problem, codes, todo, sub.segment)
            grouped = dataclasses.replace(sub, segment=lab[sub.segment])
            inf_s, out_s, late = run(grouped, sub, sub_h, todo, {**options, "knot_rows": rows})
            timed_out = timed_out or late
            again = []
            # (the paper's trajectory keeps every τ_k, as does a path all KEPT)
            moved = [
                n
                for n, i in enumerate(todo)
                if inf_s[n].source == "spline" and np.any(codes[i] != KEPT)
            ]
            speeds = _retimed_speeds(problem, todo[moved], [out_s[n] for n in moved], codes, times)
            for n, i in enumerate(todo):
                exc = _excess(inf_s[n], a_max[i], j_max[i])
                v_new, bad = speeds.get(int(i)), np.zeros(0, dtype=int)
                if v_new is not None:
                    a, b = problem.offsets[i], problem.offsets[i + 1]
                    bad = np.flatnonzero(
                        ~(
                            np.isfinite(v_new)
                            & (v_new >= problem.v_min_mps[a:b] * (1 - _BOUND_RTOL))
                            & (v_new <= problem.v_max_mps[a:b] * (1 + _BOUND_RTOL))
                        )
                    )
                if bad.size == 0 and (best[i] is None or exc < best[i][0]):
                    best[i] = (exc, inf_s[n], out_s[n], v_new)
                if best[i] is not None and best[i][0] == 0.0:
                    continue
                if bad.size and attempt + 1 < _REPAIRS:
                    codes[i] = _bound_durations(codes[i], bad, v_new[bad] > v_max_of(i)[bad])
                elif bad.size:
                    codes[i] = _keep_stretches(codes[i], bad)
                else:
                    continue  # over the limits within the bounds: the spline below
                again.append(i)
            todo = np.array(again, dtype=int)
            if todo.size == 0 or budget.exhausted:
                break
        # Vehicles with nothing within the bounds, or over their limits: the spline with
        # every τ_k kept, unless the retimed trajectory has the smaller excess.
        redo = np.flatnonzero([x is None or x[0] > 0 for x in best])
        if redo.size:
            sub, sub_h = _sub_pieces(pieces, h_all, redo)
            inf_s, out_s, late = run(sub, sub, sub_h, redo, options)
            timed_out = timed_out or late
            for n, i in enumerate(redo):
                exc = _excess(inf_s[n], a_max[i], j_max[i])
                if best[i] is None or exc < best[i][0]:
                    best[i] = (exc, inf_s[n], out_s[n], None)
        speed = np.array(schedule.speed_mps, dtype=float)
        for i, (_, _, _, v_new) in enumerate(best):
            if v_new is not None:
                speed[problem.offsets[i] : problem.offsets[i + 1]] = v_new
        info = tuple(x[1] for x in best)
        out = tuple(x[2] for x in best)
        if timed_out:  # the excess flags of cut rounds are not final
            info = tuple(
                dataclasses.replace(x, status="time_limit")
                if x.status in ("optimal", "limits_relaxed", "qp_failed")
                else x
                for x in info
            )
        retimed = any(x[3] is not None for x in best)
        new = schedule.with_(speed_mps=speed) if retimed else None
        return SmootherResult(out, info, timed_out, self.continuous, schedule=new)


def _retimed_speeds(problem, vidx, trajectories, codes, times) -> dict:
    """Per vehicle ``i`` of ``vidx`` (with its trajectory), its speeds ``ℓ_k / Δτ'_k`` from
    the passage times, the ``KEPT`` boundaries at their schedule times exactly: one
    vectorised bisection for all of them."""
    parts = []
    for i, tr in zip(vidx, trajectories):
        free = np.flatnonzero(codes[i] != KEPT)
        c, k = np.asarray(tr.coeffs), np.asarray(tr.knots_s)
        pos = problem.vehicles[i].segment_start_m[free]
        j = _piece_of(c, pos)
        parts.append((int(i), free, c[j], np.diff(k)[j], k[j], pos))
    if not parts:
        return {}
    t = np.concatenate([p[4] for p in parts]) + _bisect(
        np.concatenate([p[2] for p in parts]),
        np.concatenate([p[3] for p in parts]),
        np.concatenate([p[5] for p in parts]),
    )
    out, at = {}, 0
    for i, free, *_ in parts:
        tv = np.array(times[problem.time_offsets[i] : problem.time_offsets[i + 1]])
        tv[free], at = t[at : at + free.size], at + free.size
        dt = np.diff(tv)
        a, b = problem.offsets[i], problem.offsets[i + 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            out[i] = np.where(dt > 0, problem.length_m[a:b] / dt, np.nan)
    return out


def _excess(info, a_max: float, j_max: float) -> float:
    """Relative excess of one vehicle's ``SplineInfo`` over its limits (0 within them, as
    :func:`.spline_choice.score` counts: up to a relative 1e-6 over is within)."""
    rel = np.nan_to_num(info.a_excess_mps2 / a_max) + np.nan_to_num(info.j_excess_mps3 / j_max)
    return float(rel) if rel > 1e-6 else 0.0


def _bound_durations(code: np.ndarray, segments: np.ndarray, fast: np.ndarray) -> np.ndarray:
    """``code`` with ``PASSED`` at the entry and ``BEFORE`` at the exit of the ``fast``
    ``segments`` (they take at least their schedule time, so their mean speed is at most
    the schedule's), the reverse for the others (at most their schedule time)."""
    out = code.copy()
    out[segments] |= np.where(fast, PASSED, BEFORE)
    out[segments + 1] |= np.where(fast, BEFORE, PASSED)
    return out


def _kept(code: np.ndarray) -> np.ndarray:
    return np.flatnonzero(code == KEPT)


def _keep_stretches(code: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """``code`` with every boundary of the stretches that hold ``segments`` ``KEPT``:
    those stretches then keep the schedule's times, which are within the speed bounds."""
    kept = _kept(code)
    at = np.searchsorted(kept, segments, side="right")
    out = code.copy()
    for a, b in set(zip(kept[at - 1].tolist(), kept[at].tolist())):
        out[a:b] = KEPT
    return out


def _piece_index(pieces: Pieces, vidx: np.ndarray) -> np.ndarray:
    """Flat indices of the pieces of the vehicles ``vidx``, in that order."""
    offs = pieces.offsets
    counts = offs[vidx + 1] - offs[vidx]
    sub = np.concatenate(([0], np.cumsum(counts)))
    return np.arange(sub[-1]) + np.repeat(offs[vidx] - sub[:-1], counts)


def _sub_pieces(pieces: Pieces, h: np.ndarray, vidx: np.ndarray) -> tuple[Pieces, np.ndarray]:
    """The pieces of the vehicles ``vidx`` alone (and their durations)."""
    counts = pieces.offsets[vidx + 1] - pieces.offsets[vidx]
    sub = np.concatenate(([0], np.cumsum(counts)))
    sel = _piece_index(pieces, vidx)
    return Pieces(
        pieces.knots_s[sel],
        pieces.coeffs[sel],
        pieces.segment[sel],
        pieces.phase[sel],
        sub,
        pieces.t_end_s[vidx],
    ), h[sel]
