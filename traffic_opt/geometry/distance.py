"""Minimum distance between vehicle footprints over continuous time, with a certified bound.

Vehicle ``i`` is at ``path_i(s_i(t))``, where ``s_i`` is its arc length over time (for a plan,
``trajectory(t)``). Before its release it stands at its path start, after its arrival at its
goal. Between two samples ``dt`` apart a vehicle with speed ``|v| ≤ v_i`` moves at most
``v_i dt`` along its path, hence at most that far in the plane, so the distance of a pair
changes at most ``(v_a + v_b) dt`` over the step. The minimum over an interval with sampled
distances ``d_0, d_1`` is therefore at least ``(d_0 + d_1)/2 − (v_a + v_b) dt / 2``: that is
the certified lower bound reported.

The search is coarse-to-fine: all pairs on a coarse grid, then only the (pair, interval)
cells whose coarse lower bound is below the best distance sampled so far are resampled
finely enough for the requested tolerance. Everything is vectorised.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ProblemError
from ..problem import Problem

__all__ = ["FootprintDistance", "min_footprint_distance"]


@dataclass(frozen=True)
class FootprintDistance:
    """Result of :func:`min_footprint_distance`.

    Attributes
    ----------
    distance_m
        Certified lower bound of ``min_t min_pairs (|c_a(t) − c_b(t)| − r_a − r_b)``;
        negative means the footprints may overlap.
    sampled_m
        The smallest sampled value (an upper bound of the true minimum);
        ``sampled_m − distance_m ≤ tolerance_m``.
    vehicles
        The pair attaining ``sampled_m``.
    time_s
        When.
    speed_bound_mps
        The per-vehicle speed bounds the certificate rests on.
    n_evaluations
        Number of pair-distance evaluations made.
    """

    distance_m: float
    sampled_m: float
    vehicles: tuple[str, str]
    time_s: float
    speed_bound_mps: tuple[float, ...]
    n_evaluations: int


def min_footprint_distance(
    problem: Problem,
    position_fn: Sequence[Callable] | Mapping[str, Callable],
    *,
    tolerance_m: float = 0.01,
    t_grid: np.ndarray | None = None,
    arrival_times_s: Sequence[float] | Mapping[str, float] | None = None,
    speed_bound_mps: float | Sequence[float] | None = None,
    coarse_step_m: float = 0.5,
) -> FootprintDistance:
    """Minimum footprint distance of a plan over ``[min release, max arrival]``.

    Parameters
    ----------
    problem
        A problem with a ``geometry`` block.
    position_fn
        Per vehicle (in problem order, or by id), a vectorised callable ``s_i(t)``.
    tolerance_m
        The certified bound is within this of the sampled minimum (fine step
        ``tolerance / (v_a + v_b)``).
    t_grid
        Optional explicit time grid (strictly increasing); it replaces the adaptive search,
        and the bound then follows from its largest step.
    arrival_times_s
        When each vehicle reaches its goal; default: the callable's ``t_end`` attribute.
    speed_bound_mps
        ``max |ds/dt|`` per vehicle (or one for all); default: ``peak_abs(1)`` of the callable
        when it has one (a :class:`~traffic_opt.smoothing.trajectory.Trajectory` does,
        exactly), else the vehicle's largest segment ``v_max``.
    coarse_step_m
        Distance a vehicle may move between coarse samples.

    Raises
    ------
    ProblemError
        Without geometry, or for bad arguments (naming them).
    """
    if problem.geometry is None:
        raise ProblemError("the problem has no geometry block", "geometry")
    if not (math.isfinite(tolerance_m) and tolerance_m > 0):
        raise ProblemError(f"must be finite and > 0, got {tolerance_m}", "tolerance_m")
    ids = problem.vehicle_ids
    nv = len(ids)
    fns = _per_vehicle(position_fn, ids, "position_fn")
    rel = np.array([float(getattr(f, "t_start", r)) for f, r in zip(fns, problem.release_time_s)])
    rel = np.minimum(rel, problem.release_time_s)
    if arrival_times_s is None:
        try:
            arr = np.array([float(f.t_end) for f in fns])
        except AttributeError:
            raise ProblemError("callables without t_end need arrival_times_s",
                               "arrival_times_s") from None
    else:
        arr = np.array(_per_vehicle(arrival_times_s, ids, "arrival_times_s"), dtype=float)
    arr = np.maximum(arr, rel)
    if speed_bound_mps is None:
        vb = np.array([
            float(f.peak_abs(1)) if hasattr(f, "peak_abs") else float(v.v_max_mps.max())
            for f, v in zip(fns, problem.vehicles)
        ])
    else:
        vb = np.broadcast_to(np.asarray(speed_bound_mps, dtype=float), (nv,)).copy()
    if np.any(~np.isfinite(vb) | (vb < 0)):
        raise ProblemError("speed bounds must be finite and >= 0", "speed_bound_mps")
    vb = np.maximum(vb, 1e-12)
    geo = problem.geometry
    paths = [geo.paths[v] for v in ids]
    radius = float(geo.footprint_radius_m)
    lengths = np.array([p.s_m[-1] for p in paths])
    t0, t1 = float(rel.min()), float(arr.max())
    if nv < 2:
        return FootprintDistance(math.inf, math.inf, (ids[0], ids[0]), t0, tuple(vb), 0)

    def positions(v: int, t: np.ndarray) -> np.ndarray:
        tt = np.clip(t, rel[v], arr[v])
        s = np.clip(np.asarray(fns[v](tt), dtype=float), 0.0, lengths[v])
        return paths[v].point(s)

    a_idx, b_idx = np.triu_indices(nv, 1)
    pair_speed = vb[a_idx] + vb[b_idx]
    if t_grid is not None:
        grid = np.asarray(t_grid, dtype=float)
        if grid.ndim != 1 or grid.size < 1 or np.any(np.diff(grid) <= 0):
            raise ProblemError("must be one-dimensional and strictly increasing", "t_grid")
        grid = np.unique(np.concatenate(([t0], grid[(grid > t0) & (grid < t1)], [t1])))
        return _on_grid(grid, positions, ids, a_idx, b_idx, pair_speed, radius, vb)

    # Coarse pass over every pair.
    dt_c = coarse_step_m / float(vb.max())
    n_c = max(1, math.ceil((t1 - t0) / dt_c)) if t1 > t0 else 1
    grid = np.linspace(t0, t1, n_c + 1)
    dt_c = grid[1] - grid[0] if n_c >= 1 and t1 > t0 else 0.0
    xy = np.stack([positions(v, grid) for v in range(nv)])  # (V, T, 2)
    d = np.linalg.norm(xy[a_idx] - xy[b_idx], axis=-1) - 2 * radius  # (P, T)
    n_eval = d.size
    best = np.unravel_index(np.argmin(d), d.shape)
    best_val, best_pair, best_t = float(d[best]), int(best[0]), float(grid[best[1]])
    if n_c == 0 or dt_c == 0.0:
        return FootprintDistance(best_val, best_val, (ids[a_idx[best_pair]], ids[b_idx[best_pair]]),
                                 best_t, tuple(vb), n_eval)
    lb = 0.5 * (d[:, :-1] + d[:, 1:]) - 0.5 * pair_speed[:, None] * dt_c  # (P, T-1)
    cand_p, cand_k = np.nonzero(lb < best_val)
    bound = float(lb[lb >= best_val].min()) if np.any(lb >= best_val) else math.inf

    if cand_p.size:
        # Fine pass on the candidate cells, each cut so that (v_a + v_b) dt <= tolerance.
        n_f = np.maximum(1, np.ceil(pair_speed[cand_p] * dt_c / tolerance_m)).astype(int)
        cell = np.repeat(np.arange(cand_p.size), n_f + 1)
        frac = (np.arange(cell.size) - np.repeat(np.cumsum(n_f + 1) - (n_f + 1), n_f + 1)) \
            / np.repeat(n_f, n_f + 1)
        tf = grid[cand_k[cell]] + frac * dt_c
        va, vbb = a_idx[cand_p[cell]], b_idx[cand_p[cell]]
        pa = np.empty((tf.size, 2))
        pb = np.empty((tf.size, 2))
        for v in range(nv):  # one vectorised call per vehicle
            m = va == v
            if np.any(m):
                pa[m] = positions(v, tf[m])
            m = vbb == v
            if np.any(m):
                pb[m] = positions(v, tf[m])
        df = np.linalg.norm(pa - pb, axis=1) - 2 * radius
        n_eval += df.size
        j = int(np.argmin(df))
        if df[j] < best_val:
            best_val, best_pair, best_t = float(df[j]), int(cand_p[cell[j]]), float(tf[j])
        step = dt_c / n_f[cell]
        pair_lb = 0.5 * (df[:-1] + df[1:]) - 0.5 * pair_speed[cand_p[cell[:-1]]] * step[:-1]
        same = cell[1:] == cell[:-1]
        if np.any(same):
            bound = min(bound, float(pair_lb[same].min()))
    bound = min(bound, best_val)
    return FootprintDistance(bound, best_val, (ids[a_idx[best_pair]], ids[b_idx[best_pair]]),
                             best_t, tuple(vb), n_eval)


def _on_grid(grid, positions, ids, a_idx, b_idx, pair_speed, radius, vb) -> FootprintDistance:
    nv = len(ids)
    xy = np.stack([positions(v, grid) for v in range(nv)])
    d = np.linalg.norm(xy[a_idx] - xy[b_idx], axis=-1) - 2 * radius
    best = np.unravel_index(np.argmin(d), d.shape)
    val = float(d[best])
    if grid.size > 1:
        dt = np.diff(grid)
        lb = 0.5 * (d[:, :-1] + d[:, 1:]) - 0.5 * pair_speed[:, None] * dt[None, :]
        bound = min(val, float(lb.min()))
    else:
        bound = val
    return FootprintDistance(bound, val, (ids[a_idx[best[0]]], ids[b_idx[best[0]]]),
                             float(grid[best[1]]), tuple(vb), int(d.size))


def _per_vehicle(values, ids, name):
    if isinstance(values, Mapping):
        missing = [v for v in ids if v not in values]
        if missing:
            raise ProblemError(f"no entry for vehicle {missing[0]!r}", name)
        return [values[v] for v in ids]
    values = list(values)
    if len(values) != len(ids):
        raise ProblemError(f"expected {len(ids)} entries (one per vehicle), got {len(values)}",
                           name)
    return values
