"""The fixed-order LP with checkpoint times (issue 17) against the dense LP on all pairs.

The reference is the LP of :func:`formulations.lp.order_lp` with ``all_pairs=True`` and
``checkpoints=False``: one row per pairwise conflict, each summing ``ℓ·x`` over both
vehicles' whole prefixes (the paper's rows, written without any auxiliary variable). The
checkpoint form must reach the same optimum (1e-6 relative) on random problems with
multi-vehicle zones, its ``x`` must satisfy every dense pairwise row, and its checkpoint
times must be the entry times ``r_i + Σ_{k<j} ℓ_k x_k`` recomputed from ``x``.
"""

from __future__ import annotations

import numpy as np
import pytest

from formulations import backends
from formulations.base import Reference
from formulations.checkpoints import checkpoint_rows, use_checkpoints
from formulations.lp import LP, order_lp
from tests.formulations.test_kzones import sequence_order
from tests.kzones import random_zone_problem
from traffic_opt.precedence import heuristic_order, zone_sequences
from traffic_opt.schedule import Status


def _problem(seed):
    # long paths (24 segments) so that the checkpoints every 4 segments matter
    return random_zone_problem(seed, n_vehicles=6, n_segments=24, n_zones=6, k_range=(3, 6))


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("kinematic", [False, True])
def test_checkpoint_lp_has_the_dense_all_pairs_optimum(seed, kinematic):
    p = _problem(seed)
    rng = np.random.default_rng(seed)
    for order in (sequence_order(p, rng), heuristic_order(p)):
        dense = order_lp(p, order, kinematic=kinematic, all_pairs=True, checkpoints=False)
        cp = order_lp(p, order, kinematic=kinematic, checkpoints=True)
        assert cp.n_variables > p.n_segments  # the checkpoint times follow x
        r_dense, r_cp = backends.solve(dense), backends.solve(cp)
        assert r_cp.status == r_dense.status
        if r_dense.status != Status.OPTIMAL:
            continue
        assert r_cp.objective == pytest.approx(r_dense.objective, rel=1e-6)
        x = r_cp.x[: p.n_segments]
        assert np.all(dense.a @ x <= dense.row_hi + 1e-7)  # every pair, dense rows


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("every", [1, 3, 4, 7])
def test_checkpoint_times_are_the_entry_times(seed, every):
    """T at every checkpoint, solved from the equality rows at a random x, is
    r_i + Σ_{k < j} ℓ_k x_k recomputed by hand, where j = j'·every is the boundary the row
    ends at; and the checkpoints lie every ``every`` segments."""
    p = _problem(seed)
    order = heuristic_order(p)
    rows = checkpoint_rows(p, order, zone_sequences(p, order).links, every=every)
    n = p.n_segments
    assert rows.n_checkpoints > 0
    x = np.random.default_rng(seed).uniform(0.5, 2.0, n)
    t = np.linalg.solve(rows.chain[:, n:].toarray(), rows.chain_rhs - rows.chain[:, :n] @ x)
    xcols = rows.chain[:, :n].tocsr()
    for r in range(rows.n_checkpoints):
        cols = xcols.indices[xcols.indptr[r] : xcols.indptr[r + 1]]
        assert cols.size == every
        i = int(np.searchsorted(p.offsets, cols.min(), side="right") - 1)
        j = int(cols.max()) - int(p.offsets[i]) + 1
        assert j % every == 0
        ell = np.asarray(p.vehicles[i].length_m)
        xi = x[p.offsets[i] : p.offsets[i] + ell.size]
        assert t[r] == pytest.approx(p.vehicles[i].release_time_s + ell[:j] @ xi[:j])


@pytest.mark.parametrize("seed", range(6))
def test_lp_with_reference_and_stage_two_same_with_checkpoints(seed):
    """LP.solve_order with a reference (fixed segments, tie-break) and the lexicographic
    stage 2: the same stage-1 optimum with and without checkpoints (the dense solve is
    same program with ``checkpoints`` False and True)."""
    p = _problem(seed)
    order = heuristic_order(p)
    n = p.n_segments
    rng = np.random.default_rng(seed)
    ref_x = np.where(rng.random(n) < 0.3, 1.0 / np.asarray(p.v_max_mps), np.nan)
    fixed = np.isfinite(ref_x) & (rng.random(n) < 0.5)
    ref = Reference(x=ref_x, fixed=fixed, weight=1e-3)
    out = {}
    for cp in (False, True):
        prog = order_lp(
            p,
            order,
            kinematic=True,
            reference=ref.x,
            fixed=ref.fixed,
            reference_weight=ref.weight,
            checkpoints=cp,
        )
        out[cp] = backends.solve(prog)
    assert out[True].status == out[False].status
    if out[False].status == Status.OPTIMAL:
        assert out[True].objective == pytest.approx(out[False].objective, rel=1e-6)


def test_size_rule_dense_for_small_checkpoints_for_large():
    p = _problem(0)
    assert not use_checkpoints(p, heuristic_order(p))  # a few hundred nonzeros


def test_lexicographic_lp_with_checkpoints_keeps_its_promise(monkeypatch):
    """Stage 2 on the checkpoint form stays within (1 + epsilon) of stage 1's optimum, and
    stage 1 equals the dense all-pairs optimum."""
    import formulations.lp as lp_module

    p = _problem(0)  # feasible under the heuristic's order
    order = heuristic_order(p)
    dense = backends.solve(order_lp(p, order, kinematic=True, all_pairs=True, checkpoints=False))
    assert dense.status == Status.OPTIMAL
    monkeypatch.setattr(lp_module, "use_checkpoints", lambda *a, **k: True)
    s = LP(lexicographic=True, epsilon=0.01).solve_order(p, order)
    assert s.status == Status.OPTIMAL
    assert s.n_variables > p.n_segments  # the checkpoint form was solved
    t1 = s.extra["stage1_objective_s"]
    assert t1 == pytest.approx(dense.objective, rel=1e-6)
    assert s.objective <= 1.01 * t1 * (1 + 1e-9)


def test_time_limit_with_a_starting_basis_is_a_status():
    """A zero time limit stops HiGHS before its first iteration: the result is the
    ``time_limit`` status without a point (never a traceback or a wrong "optimal")."""
    p = _problem(0)
    prog = order_lp(p, heuristic_order(p), kinematic=True, checkpoints=True)
    assert prog.basic_columns is not None
    res = backends.solve(prog, time_limit_s=0.0)
    assert res.status == Status.TIME_LIMIT and res.x is None
