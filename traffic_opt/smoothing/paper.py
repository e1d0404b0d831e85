"""The ``paper`` smoother: FixFix per segment, three-phase where FixFix would reverse (§IV).

Reading of §IV-B (the paper's boundary conditions, made precise)
----------------------------------------------------------------
* Segment ``k`` of a vehicle starts with the end state of segment ``k − 1``; the first one
  starts from the vehicle's ``(v0, a0)`` at its release time.
* It ends at the Step-1 speed of segment ``k + 1`` ("the initial velocity of the next
  segment") with zero acceleration; the last segment ends at rest (``v = a = 0``).
* At a rest node (:attr:`Vehicle.stop_boundaries <traffic_opt.problem.Vehicle.stop_boundaries>`,
  a stop-and-turn at a kink) the segment before it ends, and the segment after it starts,
  at rest (``v = a = 0``).
* With ``cap_boundaries`` (not the paper's reading; the TMS sets it, see
  :class:`PaperSmoother`) a segment ends at ``min(v_{k+1}, v_max_k)``: never above its own
  bound, where the next segment is faster than this one may be.
* So every boundary state is known before any quintic is built: the segments are
  independent, and FixFix runs vectorised over all segments of all vehicles at once.
* Where the FixFix speed dips below zero, the segment is rebuilt by
  :func:`~traffic_opt.smoothing.three_phase.three_phase` (up to three pieces).

Segment times are the schedule's ``τ_k`` exactly: they are the knots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ProblemError
from ..polynomials import piece_range, poly_derivative
from ..trajectory import Trajectory
from . import fixfix
from .base import Smoother, SmootherResult
from .three_phase import V_TOL_MPS, three_phase

__all__ = ["PaperSmoother", "Pieces", "paper_boundary_states", "paper_pieces"]


# Bernstein coefficients of a quartic on [0, ½] and [½, 1] from its power coefficients: all
# ≥ 0 is a cheap sufficient test for v ≥ 0 (convex hull) that clears almost every segment
# without root finding (splitting in two removes ~3/4 of the inconclusive cases).
def _bernstein_halves() -> np.ndarray:
    deg = 4
    to_bern = np.array(
        [
            [math.comb(i, m) / math.comb(deg, m) if m <= i else 0.0 for m in range(deg + 1)]
            for i in range(deg + 1)
        ]
    )
    blocks = []
    for a in (0.0, 0.5):  # p(a + x/2) in powers of x, then Bernstein
        shift = np.array(
            [
                [math.comb(j, i) * a ** (j - i) * 0.5**i if i <= j else 0.0 for j in range(deg + 1)]
                for i in range(deg + 1)
            ]
        )
        blocks.append(to_bern @ shift)
    return np.vstack(blocks).T


_BERN = _bernstein_halves()


@dataclass(frozen=True, eq=False)
class Pieces:
    """All quintic pieces of all vehicles, flat (the smoothers' common currency).

    Attributes
    ----------
    knots_s
        Piece start times, ``(P,)``; vehicle ``i`` owns ``offsets[i]:offsets[i+1]``.
    coeffs
        ``(P, 6)`` ascending coefficients in local time, ``s`` from the path start.
    segment
        Flat segment index of every piece.
    phase
        0 for a whole-segment FixFix, 1/2/3 for three-phase a)/b)/c).
    offsets
        ``(V+1,)`` piece offsets per vehicle.
    t_end_s
        ``(V,)`` arrival times (the last knot of each vehicle).
    """

    knots_s: np.ndarray
    coeffs: np.ndarray
    segment: np.ndarray
    phase: np.ndarray
    offsets: np.ndarray
    t_end_s: np.ndarray

    def vehicle_knots(self, i: int) -> np.ndarray:
        a, b = self.offsets[i], self.offsets[i + 1]
        return np.append(self.knots_s[a:b], self.t_end_s[i])

    def trajectories(self) -> tuple[Trajectory, ...]:
        """One :class:`Trajectory` per vehicle (validated once, on the flat arrays)."""
        nxt = self.knots_s[1:].copy()
        last = self.offsets[1:] - 1
        nxt = np.append(nxt, 0.0)
        nxt[last] = self.t_end_s
        valid = np.all(nxt > self.knots_s) and np.all(np.isfinite(self.coeffs))
        make = Trajectory.unchecked if valid else Trajectory
        return tuple(
            make(self.vehicle_knots(i), self.coeffs[self.offsets[i] : self.offsets[i + 1]])
            for i in range(self.t_end_s.size)
        )


def paper_boundary_states(schedule, *, cap_boundaries: bool = False):
    """Flat ``(v_start, a_start, v_end, a_end)`` per segment under the §IV-B reading
    (with ``cap_boundaries``, an inner boundary's speed is at most the bound of the segment
    it ends)."""
    p = schedule.problem
    v = schedule.speed_mps
    first, last = p.offsets[:-1], p.offsets[1:] - 1
    v_start = v.copy()
    if cap_boundaries:
        v_start[1:] = np.minimum(v[1:], p.v_max_mps[:-1])
    v_start[first] = [veh.v0_mps for veh in p.vehicles]
    a_start = np.zeros_like(v)
    a_start[first] = [veh.a0_mps2 for veh in p.vehicles]
    v_end = np.empty_like(v)
    v_end[:-1] = v_start[1:] if cap_boundaries else v[1:]
    v_end[last] = 0.0
    rest = p.stop_segments  # the segment after each rest node starts at rest
    v_start[rest] = 0.0
    v_end[rest - 1] = 0.0
    return v_start, a_start, v_end, np.zeros_like(v)


def _segment_starts(p) -> np.ndarray:
    return np.concatenate([veh.segment_start_m[:-1] for veh in p.vehicles])


def paper_pieces(schedule, *, use_three_phase: bool = True,
                 cap_boundaries: bool = False) -> tuple[Pieces, dict]:
    """Build the paper smoother's pieces; also returns diagnostics.

    Returns
    -------
    (Pieces, dict)
        The pieces, and ``{"three_phase_segments": flat indices, "three_phase_ok": mask,
        "min_speed_mps": per-segment exact minimum speed or nan where not computed}``.
    """
    p = schedule.problem
    times = schedule.times_s
    slot = p.segment_slot
    t0 = times[slot]
    T = times[slot + 1] - t0
    L = p.length_m
    vs, as_, ve, ae = paper_boundary_states(schedule, cap_boundaries=cap_boundaries)
    c = fixfix.coefficients(L, T, vs, as_, ve, ae)
    c[:, 0] = _segment_starts(p)

    # v ≥ 0 check: Bernstein first, exact roots only where it is inconclusive
    q = poly_derivative(c, 1)[:, :5] * T[:, None] ** np.arange(5)
    unsure = np.flatnonzero((q @ _BERN).min(axis=1) < 0)
    min_v = np.full(L.size, np.nan)
    bad = np.empty(0, dtype=int)
    if unsure.size:
        lo, _ = piece_range(c[unsure], T[unsure], 1)
        min_v[unsure] = lo
        bad = unsure[lo < -V_TOL_MPS] if use_three_phase else bad
    info = {"three_phase_segments": bad, "three_phase_ok": np.ones(0, bool), "min_speed_mps": min_v}

    n_pieces = np.ones(L.size, dtype=int)
    phase = np.zeros(L.size, dtype=np.int8)
    if bad.size == 0:
        knots, coeffs, seg = t0, c, np.arange(L.size)
    else:
        tp = three_phase(L[bad], T[bad], vs[bad], as_[bad], ve[bad], ae[bad])
        info["three_phase_ok"] = tp.ok
        info["three_phase"] = tp
        # phases shorter than 1e-12·T would give (numerically) repeated knots: drop them,
        # which moves s, v, a at the join by at most ~1e-12·T·v
        present = tp.durations_s > 1e-12 * T[bad, None]
        n_pieces[bad] = present.sum(axis=1)
        seg = np.repeat(np.arange(L.size), n_pieces)
        first = np.concatenate(([0], np.cumsum(n_pieces)[:-1]))
        knots = t0[seg].copy()
        coeffs = c[seg].copy()
        phase = np.zeros(seg.size, dtype=np.int8)
        # scatter the present phases of the split segments into their slots
        rows, cols = np.nonzero(present)
        rank = np.cumsum(present, axis=1)[rows, cols] - 1
        dest = first[bad[rows]] + rank
        start_in_seg = np.concatenate(
            [np.zeros((bad.size, 1)), np.cumsum(tp.durations_s, axis=1)[:, :2]], axis=1
        )
        knots[dest] = t0[bad[rows]] + start_in_seg[rows, cols]
        cc = tp.coeffs[rows, cols].copy()
        cc[:, 0] += c[bad[rows], 0]
        coeffs[dest] = cc
        phase[dest] = cols + 1
    offsets = np.searchsorted(seg, p.offsets)
    t_end = times[p.time_offsets[1:] - 1]
    if bad.size:
        # The knots are absolute times, so a piece lasts fl(t0 + d1) − fl(t0 + d0), not the
        # phase duration it was built for: ~1e-14 s apart, which on a sub-millisecond piece
        # (jerk ~1e6 m/s³) moves its end acceleration by ~1e-7 m/s². Rebuild phases a) and
        # c) for the durations the knots actually give (both are FixFix quintics).
        nxt = np.append(knots[1:], 0.0)
        nxt[offsets[1:] - 1] = t_end
        h = nxt[dest] - knots[dest]
        sb = bad[rows]
        L_a = tp.coeffs[rows, 2, 0]
        is_a, is_c = cols == 0, cols == 2
        ca = fixfix.coefficients(L_a[is_a], h[is_a], vs[sb][is_a], as_[sb][is_a], 0.0, 0.0)
        ca[:, 0] = c[sb[is_a], 0]
        coeffs[dest[is_a]] = ca
        cz = fixfix.coefficients(L[sb][is_c] - L_a[is_c], h[is_c], 0.0, 0.0, ve[sb][is_c],
                                 ae[sb][is_c])
        cz[:, 0] = c[sb[is_c], 0] + L_a[is_c]
        coeffs[dest[is_c]] = cz
    return Pieces(knots, coeffs, seg, phase, offsets, t_end), info


class PaperSmoother(Smoother):
    """The paper's Step 2 (§IV): FixFix per segment, three-phase where it would reverse.

    Parameters
    ----------
    three_phase
        Rebuild segments whose FixFix speed dips below zero with the three-phase
        construction (the paper's method). ``False`` keeps plain FixFix everywhere, which
        can reverse.
    cap_boundaries
        End each segment at ``min(v_{k+1}, v_max_k)`` instead of the next segment's Step-1
        speed (the paper's reading, the default). The TMS sets it: under the paper's
        reading a vehicle at rest before a slow segment (a 0.2 m/s lane) followed by a
        faster one must end the slow segment at the fast speed, so its three-phase piece
        stands still first and drives later. A receding horizon that re-plans every period
        from that same resting state then never moves. Capped, the slow segment ends at its
        own bound and the vehicle sets off at once. Travel times (the ``τ_k``) are the same.

    The result's ``info`` is the dict of :func:`paper_pieces`: ``three_phase_segments``
    (flat segment indices), ``three_phase_ok`` (whether each met ``v ≥ 0``), ...
    """

    name = "paper"
    continuous = True

    def __init__(self, *, three_phase: bool = True, cap_boundaries: bool = False):
        self.three_phase = three_phase
        self.cap_boundaries = cap_boundaries

    def smooth(self, schedule) -> SmootherResult:
        for name in ("three_phase", "cap_boundaries"):
            if not isinstance(getattr(self, name), bool):
                raise ProblemError(f"expected True or False, got {getattr(self, name)!r}", name)
        pieces, info = paper_pieces(schedule, use_three_phase=self.three_phase,
                                    cap_boundaries=bool(self.cap_boundaries))
        return SmootherResult(pieces.trajectories(), info, continuous=self.continuous)
