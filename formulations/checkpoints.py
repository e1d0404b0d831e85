"""Sparse order rows for the fixed-order LP: checkpoint times every few segments (issue 17).

An order row of :func:`formulations.timing.order_constraints` says ``exit_first + clearance
+ margin ≤ entry_second``, where each time is ``r_i + Σ_{k<K} ℓ_k x_k`` over the vehicle's
segments up to the zone: its nonzeros grow with the path length, 50 million at 200 jam AGVs,
where HiGHS runs out of memory. Here every vehicle gets a *checkpoint time* ``T_{i,j}``, a
free variable equal to its entry time into segment ``j·every`` (only as far along its path
as an order row needs), through one equality row per checkpoint::

    T_{i,j} − T_{i,j−1} − Σ_{(j−1)·every ≤ k < j·every} ℓ_k x_k = 0    (T_{i,0} ≡ r_i)

and an order row reads the last checkpoint before the zone plus fewer than ``every``
segments: at most ``every + 1`` nonzeros a side instead of the whole prefix. The equalities
only name the prefix sums, so the feasible set in ``x`` and the optimum are those of the
dense rows exactly (a test compares them on random multi-vehicle-zone problems).

The checkpoints cost one pivot each in the dual simplex if it has to find them. The basis in
which they are basic, their equality rows at their bound and every ``x`` at its lower bound
is dual feasible (its duals are zero, the reduced costs are the costs ``c ≥ 0``), so the
program carries it as a starting basis (``LinearProgram.basic_columns`` and
``nonbasic_rows``); the dual simplex then takes about the dense form's iterations at a
fraction of their cost (jam, 100 AGVs: 0.45–1.0 s against 1.5–5 s for the dense rows,
HiGHS 1.16, one shared 2-core machine; 200 AGVs: under 1.2 s).

:func:`use_checkpoints` is the size rule :func:`formulations.lp.order_lp` applies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from traffic_opt.problem import Problem

from .timing import SAFETY_MARGIN_S, first_side

__all__ = [
    "CHECKPOINT_EVERY",
    "DENSE_MAX_NNZ",
    "CheckpointRows",
    "checkpoint_rows",
    "dense_order_nnz",
    "use_checkpoints",
]

CHECKPOINT_EVERY = 4  # segments between checkpoints (4–16 measured alike at 100 jam AGVs)
# The dense rows are kept up to this many nonzeros: below it both forms solve alike (jam, 30
# AGVs: 0.19 million, 0.05–0.08 s either way) and the dense one needs no extra variables.
DENSE_MAX_NNZ = 250_000


@dataclass(frozen=True)
class CheckpointRows:
    """The order rows over ``[x, T]`` and the checkpoints' equality rows.

    ``a @ [x, T] ≤ b`` are the order rows (one per pair asked for, in that order) and
    ``chain @ [x, T] = chain_rhs`` define the ``n_checkpoints`` checkpoint times ``T``,
    appended after the ``problem.n_segments`` columns of ``x``.
    """

    a: sp.csr_matrix
    b: np.ndarray
    chain: sp.csr_matrix
    chain_rhs: np.ndarray
    n_checkpoints: int


def _sides(problem: Problem, order_first: np.ndarray, pairs: np.ndarray | None):
    """Per order row: the first vehicle and its exit boundary, the second and its entry."""
    side = first_side(problem, order_first)
    c = np.arange(problem.n_conflicts) if pairs is None else np.asarray(pairs, dtype=int)
    side = side[c]
    veh, seg = problem.conflict_vehicles[c], problem.conflict_segments[c]
    r = np.arange(c.size)
    return veh[r, side], seg[r, side, 1] + 1, veh[r, 1 - side], seg[r, 1 - side, 0]


def dense_order_nnz(
    problem: Problem, order_first: np.ndarray, pairs: np.ndarray | None = None
) -> int:
    """Nonzeros of the dense order rows (:func:`formulations.timing.order_constraints`)."""
    _, kf, _, ks = _sides(problem, order_first, pairs)
    return int(kf.sum() + ks.sum())


def use_checkpoints(
    problem: Problem, order_first: np.ndarray, pairs: np.ndarray | None = None
) -> bool:
    """The size rule: checkpoint rows when the dense order rows would have more than
    :data:`DENSE_MAX_NNZ` nonzeros (jam: from about 40 AGVs on), else the dense rows."""
    return dense_order_nnz(problem, order_first, pairs) > DENSE_MAX_NNZ


def _runs(start: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row ids and column ids ``start[r] … start[r] + count[r] − 1`` of every row ``r``."""
    rows = np.repeat(np.arange(count.size), count)
    ptr = np.concatenate(([0], np.cumsum(count)))
    return rows, np.repeat(start, count) + np.arange(ptr[-1]) - np.repeat(ptr[:-1], count)


def checkpoint_rows(
    problem: Problem,
    order_first: np.ndarray,
    pairs: np.ndarray | None = None,
    every: int = CHECKPOINT_EVERY,
    margin_s: float = SAFETY_MARGIN_S,
) -> CheckpointRows:
    """The order rows of ``order_first`` (all pairs, or the pairwise conflicts ``pairs``) in
    checkpoint form, with the checkpoints every ``every`` segments (see the module)."""
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    vf, kf, vs, ks = _sides(problem, order_first, pairs)
    n, nv = problem.n_segments, problem.n_vehicles
    off, ell, rel = problem.offsets, problem.length_m, problem.release_time_s
    need = np.zeros(nv, dtype=int)  # the farthest boundary any row reads, per vehicle
    np.maximum.at(need, vf, kf)
    np.maximum.at(need, vs, ks)
    m = need // every
    first_cp = np.concatenate(([0], np.cumsum(m)))
    p = int(first_cp[-1])
    cv = np.repeat(np.arange(nv), m)
    cj = np.arange(p) - np.repeat(first_cp[:-1], m)  # 0-based: checkpoint cj is T_{cj+1}
    rows, cols = _runs(off[cv] + cj * every, np.full(p, every))
    later = np.flatnonzero(cj > 0)
    chain = sp.csr_matrix(
        (
            np.concatenate((-ell[cols], np.ones(p), -np.ones(later.size))),
            (
                np.concatenate((rows, np.arange(p), later)),
                np.concatenate((cols, n + np.arange(p), n + later - 1)),
            ),
        ),
        shape=(p, n + p),
    )
    chain_rhs = np.where(cj > 0, 0.0, rel[cv])

    def time_of(v, k, sign):
        """Triplets and constant of ``sign · τ_v[k]`` (checkpoint plus the rest)."""
        j = k // every
        has = j > 0
        xr, xc = _runs(off[v] + j * every, k - j * every)
        r = np.concatenate((np.flatnonzero(has), xr))
        c = np.concatenate((n + first_cp[v[has]] + j[has] - 1, xc))
        val = sign * np.concatenate((np.ones(int(has.sum())), ell[xc]))
        return r, c, val, sign * np.where(has, 0.0, rel[v])

    f, s = time_of(vf, kf, 1.0), time_of(vs, ks, -1.0)
    a = sp.csr_matrix(
        (
            np.concatenate((f[2], s[2])),
            (np.concatenate((f[0], s[0])), np.concatenate((f[1], s[1]))),
        ),
        shape=(vf.size, n + p),
    )
    b = -problem.clearance_time_s - margin_s - f[3] - s[3]
    return CheckpointRows(a, b, chain, chain_rhs, p)
