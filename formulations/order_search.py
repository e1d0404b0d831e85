"""Crossing orders near the optimum within a budget (issue 22): a relaxation and a search.

**The relaxation.** For a fixed crossing order, every row of the ``lp`` program except the
kinematic ratio and dip rows is a *difference constraint* on the segment entry times τ:
``ℓ/v_max ≤ τ_{k+1} − τ_k ≤ ℓ/v_min``, "the first vehicle's exit + clearance + margin ≤ the
second's entry", τ_0 = the release, and the start and end rows of
:func:`~formulations.kinematic_rows.ramp_times` (``τ_{k+1} − τ_0 ≥ t_start``, ``τ_arrival −
τ_k ≥ t_end``). The feasible set of a system of difference constraints is closed under the
pointwise minimum, so it has a least element, which minimises every arrival at once and
hence the mean travel time: the longest-path times from the releases.
:class:`Relaxation` finds them by sweeps that are vectorised over all vehicles (a forward
and a backward cumulative maximum along every path, then one scatter of the order edges,
until nothing moves), in 0.2–1 ms on 20–30 AGVs where the LP takes 20–100 ms. Without
kinematic rows its value *is* the LP's optimum; with them it is a lower bound (the ratio
and dip rows are left out). An infeasible order shows as a release pushed later (a vehicle
that cannot wait long enough) or as a cycle of the order graph (:func:`order_graph_acyclic`).

**The search** (:func:`search`) starts from the best of the given orders (the heuristic's,
FCFS per encounter, the previous tick's; one whose order graph has cycles, as FCFS on some
warehouses, is first repaired: the encounters on a cycle take the best start's order) and
improves the relaxation's value by

1. *flips*: reverse one encounter (all zones of one pair of vehicles that touch, see
   :func:`traffic_opt.precedence.encounters`) whose order edge binds, the most delayed
   waits first, first improvement taken; every evaluation stops as soon as its value,
   which only grows during the sweeps, reaches the current one;
2. *windows* (large-neighbourhood search), when no flip helps: for the vehicles in
   decreasing delay (their own and the waits they cause), free a few encounters around
   it (consecutive zones on its path around a binding one; all its encounters with a late
   vehicle that it precedes; all those where it is late) and solve that small problem
   exactly by branch and bound on the relaxation (an encounter left undecided has no order
   edge: its value is a lower bound that prunes, and a child starts its sweeps from its
   parent's times);

until the budget (a deadline and/or a number of relaxation evaluations) runs out or no move
improves (a local optimum of both neighbourhoods). Every order it returns satisfies the
"already inside goes first" rule (such encounters are never moved) and has a feasible
relaxation, hence an acyclic order graph. The caller (``lp``, ``LP.improve``) solves the
LP of the result and keeps it only if it verifies and is no worse than its start.

Why not the LP itself in the loop: re-solving it after one flip, hot-started (dual simplex
from the previous basis, both rows of every conflict in the model and one pair of row
bounds changed), took 15–40 ms on 20–30-AGV warehouses, about 50 times an evaluation here.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from traffic_opt.precedence import encounters, zone_sequences
from traffic_opt.problem import Problem

from .kinematic_rows import ramp_times
from .timing import SAFETY_MARGIN_S, bounds, first_side, forced_side

__all__ = ["Evaluation", "Relaxation", "SearchResult", "order_graph_acyclic", "search"]

_TOL = 1e-9  # s: a release pushed later than this is infeasible
_CONVERGED = 1e-10  # s: an order edge satisfied to this is satisfied
_IMPROVE = 1e-9  # s: a smaller gain of the mean travel time is no improvement
_QUICK_ROUNDS = 30  # rounds after which an evaluation checks the order graph for a cycle
_HUB = 6  # the largest window: a vehicle's binding encounters solved at once


def order_graph_acyclic(problem: Problem, order_first: np.ndarray) -> bool:
    """Whether the order graph of a crossing order has no cycle.

    Its nodes are the segment entry times of every vehicle (and the arrivals), its edges
    "τ_k before τ_{k+1}" along every path and "the first vehicle's exit before the second's
    entry" in every zone. A feasible order has no cycle (every edge asks for a positive
    time); the converse needs the speed bounds (the LP decides). The *vehicle*-level graph
    of the paper's heuristic may have cycles in an optimal order: two vehicles that meet
    twice can pass in either order each time.
    """
    side = first_side(problem, order_first)
    return not _has_cycle(problem, side)


def _on_cycles(problem: Problem, side: np.ndarray, active: np.ndarray | None = None):
    """Per conflict of ``active`` (all): does its order edge lie on a cycle of the order
    graph (both ends in one strongly connected component of several nodes)?"""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n_t = int(problem.time_offsets[-1])
    chain = problem.segment_slot
    idx = problem.conflict_time_indices()
    c = np.arange(problem.n_conflicts) if active is None else np.flatnonzero(active)
    a, b = idx[c, side[c], 1], idx[c, 1 - side[c], 0]
    src = np.concatenate((chain, a))
    dst = np.concatenate((chain + 1, b))
    g = coo_matrix((np.ones(src.size), (src, dst)), shape=(n_t, n_t)).tocsr()
    _, label = connected_components(g, directed=True, connection="strong")
    size = np.bincount(label)
    out = np.zeros(problem.n_conflicts, dtype=bool)
    out[c] = (label[a] == label[b]) & (size[label[a]] > 1)
    return out


def _has_cycle(problem: Problem, side: np.ndarray, active: np.ndarray | None = None) -> bool:
    return bool(_on_cycles(problem, side, active).any())


@dataclass(frozen=True, eq=False)
class Evaluation:
    """The least solution of the relaxation for one order.

    ``objective_s`` is its mean travel time, ``tau`` the entry times on the padded
    ``(V, max n_i + 1)`` grid of :class:`Relaxation` (``-inf`` in the padding), ``rounds``
    the number of order-edge sweeps it took.
    """

    objective_s: float
    tau: np.ndarray
    rounds: int


class Relaxation:
    """The fixed-order LP of ``lp`` as a system of difference constraints (see the module).

    Parameters
    ----------
    problem
        The problem.
    kinematic, a_max_mps2
        Keep the start and end rows of the ``lp`` kinematic rows (as ``lp``'s parameters);
        the ratio and dip rows are not difference constraints and are left out.
    reference, fixed
        As :func:`formulations.lp.order_lp`: the flat reference x̂ (NaN where none) relaxes
        the start and end rows that lie wholly on reference segments and that it violates to
        its own value, and the segments of ``fixed`` keep x̂'s time (clipped to the bounds).
    """

    def __init__(self, problem: Problem, *, kinematic: bool = False,
                 a_max_mps2: float | None = None, reference: np.ndarray | None = None,
                 fixed: np.ndarray | None = None):
        self.problem = problem
        V = problem.n_vehicles
        tof = problem.time_offsets
        nt = np.diff(tof)
        W = int(nt.max()) if V else 1
        self.shape = (V, W)
        rows = np.repeat(np.arange(V), nt)
        cols = np.arange(int(tof[-1])) - np.repeat(tof[:-1], nt)
        self.cell = rows * W + cols  # flat time index -> cell of the (V, W) grid
        lo, hi = bounds(problem)
        ell = problem.length_m
        fwd, slow = ell * lo, ell * hi
        xr = None
        if reference is not None:
            xr = np.asarray(reference, dtype=float)
            if fixed is not None:
                fix = np.asarray(fixed, dtype=bool) & np.isfinite(xr)
                held = ell * np.clip(np.where(fix, xr, lo), lo, hi)
                fwd, slow = np.where(fix, held, fwd), np.where(fix, held, slow)
        after = self.cell[problem.segment_slot] + 1  # cell of τ_{k+1}
        grid = np.zeros(self.shape)
        grid.ravel()[after] = fwd
        self.fwd_sum = np.cumsum(grid, axis=1)
        grid = np.zeros(self.shape)
        grid.ravel()[after] = slow
        self.slow_sum = np.cumsum(grid, axis=1)
        self.release = problem.release_time_s.astype(float)
        self.lower = np.full(self.shape, -np.inf)
        self.lower[:, 0] = self.release
        self.to_goal = np.full(self.shape, -np.inf)  # τ_arrival ≥ τ_k + to_goal[k]
        if kinematic:
            t_start, t_end = ramp_times(problem, a_max_mps2)
            if xr is not None:
                t_start, t_end = _relax_ramps(problem, xr, t_start, t_end)
            veh = problem.segment_vehicle
            self.lower.ravel()[after] = np.maximum(self.lower.ravel()[after],
                                                   self.release[veh] + t_start)
            self.to_goal.ravel()[self.cell[problem.segment_slot]] = t_end
        self.has_goal_rows = bool(np.isfinite(self.to_goal).any())
        self.arrival = nt - 1
        idx = problem.conflict_time_indices()
        self.entry, self.exit = self.cell[idx[:, :, 0]], self.cell[idx[:, :, 1]]
        self.gap_s = problem.clearance_time_s + SAFETY_MARGIN_S
        self.forced = forced_side(problem)
        self._rows = np.arange(V)
        self.n_evaluations = 0
        free = self._sweep(self.lower.copy())
        self.free_flow = free  # the least times without any order edge (None: infeasible)

    def inverse_speeds(self, ev: Evaluation) -> np.ndarray:
        """The flat inverse speeds ``(τ_{k+1} − τ_k) / ℓ_k`` of an evaluation's times."""
        flat, k = ev.tau.ravel()[self.cell], self.problem.segment_slot
        return (flat[k + 1] - flat[k]) / self.problem.length_m

    def _sweep(self, tau: np.ndarray, rows=slice(None)) -> np.ndarray | None:
        """Close the ``rows`` of ``tau`` under the path rows (forward, to the goal,
        backward); ``None`` if a release has to move."""
        f, s = self.fwd_sum[rows], self.slow_sum[rows]
        tau = f + np.maximum.accumulate(tau - f, axis=1)
        if self.has_goal_rows:
            at = (np.arange(tau.shape[0]), self.arrival[rows])
            tau[at] = np.maximum(tau[at], np.max(tau + self.to_goal[rows], axis=1))
        tau = s + np.maximum.accumulate((tau - s)[:, ::-1], axis=1)[:, ::-1]
        if np.any(tau[:, 0] > self.release[rows] + _TOL):
            return None
        return tau

    def edges(self, side: np.ndarray, active: np.ndarray | None = None):
        """Cells of the order edges (first's exit, second's entry) of ``side`` (0: the
        conflict's first-named vehicle first), for the ``active`` conflicts (all)."""
        c = np.arange(side.size) if active is None else np.flatnonzero(active)
        return c, self.exit[c, side[c]], self.entry[c, 1 - side[c]]

    def evaluate(self, side: np.ndarray, active: np.ndarray | None = None,
                 max_rounds: int | None = None, start: Evaluation | None = None,
                 cutoff: float | None = None) -> Evaluation | None:
        """The least solution for the order ``side`` (per conflict 0/1: which of its two
        vehicles goes first), with only the ``active`` conflicts' edges (default all).

        ``None`` when the order is infeasible for the relaxation (hence for the LP), or when
        it did not settle within ``max_rounds`` sweeps (default: enough for any feasible
        order). ``start``, the least solution of a subset of these edges (e.g. with fewer
        conflicts active), is a lower bound to start the sweeps from (default: free flow).
        ``None`` too as soon as the mean travel time reaches ``cutoff``: the sweeps only
        raise the times, so every intermediate value is a lower bound of the result.
        """
        self.n_evaluations += 1
        if self.free_flow is None:
            return None
        _, src, dst = self.edges(side, active)
        cap = max_rounds if max_rounds is not None else src.size + self.shape[0] + 5
        tau = (self.free_flow if start is None else start.tau).copy()
        flat = tau.ravel()
        width = self.shape[1]
        # the edges grouped by the vehicle they leave: after the first sweep only those of
        # the vehicles that moved are looked at again
        by_src = np.argsort(src // width, kind="stable")
        src, dst = src[by_src], dst[by_src]
        start = np.searchsorted(src // width, np.arange(self.shape[0] + 1))
        look = np.arange(src.size)
        for rounds in range(cap + 1):
            need = flat[src[look]] + self.gap_s
            late = flat[dst[look]] < need - _CONVERGED
            if not late.any():
                arr = tau[np.arange(self.shape[0]), self.arrival]
                return Evaluation(float(np.mean(arr - self.release)), tau, rounds)
            if rounds == _QUICK_ROUNDS and _has_cycle(self.problem, side, active):
                return None
            cells = dst[look[late]]
            np.maximum.at(flat, cells, need[late])
            rows = np.unique(cells // width)  # only the vehicles that wait more
            swept = self._sweep(tau[rows], rows)
            if swept is None:
                return None
            tau[rows] = swept
            if cutoff is not None and np.mean(
                    tau[self._rows, self.arrival] - self.release) >= cutoff:
                return None
            look = np.concatenate([np.arange(start[r], start[r + 1]) for r in rows])
        return None


def _relax_ramps(problem: Problem, xr: np.ndarray, t_start: np.ndarray, t_end: np.ndarray):
    """The start/end times of :func:`ramp_times` with ``order_lp``'s reference rule: a row
    wholly on reference segments that the reference violates takes the reference's value."""
    has = np.isfinite(xr)
    spent = problem.length_m * np.where(has, xr, 0.0)
    t_start, t_end = t_start.copy(), t_end.copy()
    for i in range(problem.n_vehicles):
        a, b = problem.offsets[i], problem.offsets[i + 1]
        pre_ok = np.cumsum(~has[a:b]) == 0
        pre = np.cumsum(spent[a:b])
        suf_ok = np.cumsum((~has[a:b])[::-1])[::-1] == 0
        suf = np.cumsum(spent[a:b][::-1])[::-1]
        t_start[a:b] = np.where(pre_ok, np.minimum(t_start[a:b], pre), t_start[a:b])
        t_end[a:b] = np.where(suf_ok, np.minimum(t_end[a:b], suf), t_end[a:b])
    return t_start, t_end


@dataclass(frozen=True, eq=False)
class SearchResult:
    """What :func:`search` found.

    Attributes
    ----------
    order_first
        The best order found (first vehicle per conflict), or ``None`` if no start is
        feasible for the relaxation.
    objective_s
        Its relaxation value (the LP's optimum without kinematic rows, else a lower bound).
    start
        The label of the start it improved.
    start_bounds
        The relaxation value of every start (NaN where infeasible): a lower bound of the
        LP of that order.
    evaluations, moves
        Relaxation evaluations spent and improving moves made.
    time_s
        Wall time of the search.
    stopped
        ``"local optimum"``, ``"budget"`` (the deadline) or ``"evaluations"``.
    history
        ``(elapsed s, evaluations, objective, move)`` at the start and after every
        improving move (``"start"``, ``"flip"``, ``"window k"``).
    x
        The inverse speeds (flat, per segment) of the relaxation's least solution for
        ``order_first`` (``None`` with it): ``lp`` takes the kinematic rows it violates
        into a large LP from the start (:func:`formulations.lp.order_lp`, ``lazy_hint``).
    """

    order_first: np.ndarray | None
    objective_s: float
    start: str
    start_bounds: dict
    evaluations: int
    moves: int
    time_s: float
    stopped: str
    history: tuple
    x: np.ndarray | None = None


class _OutOfBudget(Exception):
    pass


class _Search:
    """The state of one search: the current order and its evaluation, and the budget."""

    def __init__(self, relax: Relaxation, deadline, max_evaluations, window, t0):
        self.relax = relax
        p = relax.problem
        self.veh = p.conflict_vehicles
        self.deadline, self.max_evaluations, self.window = deadline, max_evaluations, window
        self.t0 = t0
        self.evaluations = 0
        self.history: list = []

    # The encounters and their members are built on first use: a search whose starts
    # already took the budget (300 jam AGVs: 45,000 encounters) never needs them.
    @cached_property
    def enc(self) -> np.ndarray:
        return encounters(self.relax.problem)

    @cached_property
    def members(self) -> list:
        by_enc = np.argsort(self.enc, kind="stable")
        return np.split(by_enc, np.flatnonzero(np.diff(self.enc[by_enc])) + 1) \
            if self.enc.size else []

    @cached_property
    def movable(self) -> np.ndarray:
        fixed = np.zeros(int(self.enc.max()) + 1 if self.enc.size else 0, dtype=bool)
        fixed[self.enc[self.relax.forced >= 0]] = True
        return ~fixed

    def out_of_time(self) -> bool:
        return self.deadline is not None and time.perf_counter() >= self.deadline

    def evaluate(self, side, active=None, max_rounds=None, start=None, cutoff=None):
        if self.max_evaluations is not None and self.evaluations >= self.max_evaluations:
            raise _OutOfBudget("evaluations")
        if self.deadline is not None and time.perf_counter() >= self.deadline:
            raise _OutOfBudget("budget")
        self.evaluations += 1
        return self.relax.evaluate(side, active, max_rounds, start, cutoff)

    def accept(self, side, ev, kind="start"):
        self.side, self.ev = side, ev
        self.history.append((time.perf_counter() - self.t0, self.evaluations, ev.objective_s,
                             kind))

    def repaired(self, side, base, rounds: int = 20):
        """``side`` with every encounter that lies on a cycle of its order graph set as in
        ``base`` (feasible), until none is left; ``None`` if it keeps cycling."""
        side = side.copy()
        p = self.relax.problem
        for _ in range(rounds):
            bad = _on_cycles(p, side)
            if not bad.any():
                return side
            redo = np.isin(self.enc, np.unique(self.enc[bad]))
            side[redo] = base[redo]
        return None

    def flipped(self, side, e):
        """``side`` with encounter ``e`` won by the vehicle that lost it (most of it)."""
        m = self.members[e]
        a = self.veh[m, 0]
        first = np.where(side[m] == 0, a, self.veh[m, 1])
        winner = int(np.bincount(first).argmax())
        new = side.copy()
        new[m] = np.where(self.veh[m, 0] == winner, 1, 0)
        return new

    def binding(self):
        """Per conflict: does its order edge bind, and how late is its second vehicle there
        against free flow (the priority of a move)."""
        r = self.relax
        _, src, dst = r.edges(self.side)
        flat = self.ev.tau.ravel()
        tight = flat[dst] <= flat[src] + r.gap_s + 1e-7
        delay = flat[dst] - r.free_flow.ravel()[dst]
        return tight, delay

    def rounds_cap(self):
        return self.ev.rounds + 8

    # -- moves ------------------------------------------------------------------------------

    def flip_pass(self) -> bool:
        tight, delay = self.binding()
        pick = tight & self.movable[self.enc]
        if not pick.any():
            return False
        prio = np.full(len(self.members), -np.inf)
        np.maximum.at(prio, self.enc[pick], delay[pick])
        cand = np.flatnonzero(np.isfinite(prio))
        cand = cand[np.argsort(-prio[cand], kind="stable")]
        for e in cand:
            new = self.flipped(self.side, e)
            ev = self.evaluate(new, max_rounds=self.rounds_cap(),
                               cutoff=self.ev.objective_s - _IMPROVE)
            if ev is not None and ev.objective_s < self.ev.objective_s - _IMPROVE:
                self.accept(new, ev, "flip")
                return True
        return False

    def windows(self):
        """Windows of encounters to solve exactly, most promising first: per vehicle in
        decreasing score (its delay at the goal and the waits it causes), a few
        consecutive encounters on its path around each binding one (``window``), then its
        encounters with a late vehicle where it goes first, and those where it is late
        (up to ``_HUB`` each, the largest waits first): a vehicle that should yield to
        several others, or pass several, at once."""
        if self.window <= 0:
            return []
        r = self.relax
        tight, delay = self.binding()
        V = r.shape[0]
        # a vehicle's score: its own delay at the goal and the waits it causes where it
        # goes first (a vehicle that never waits can still be the one that should yield)
        score = self.ev.tau[np.arange(V), r.arrival] - r.free_flow[np.arange(V), r.arrival]
        c = np.arange(self.side.size)
        np.add.at(score, self.veh[c, self.side][tight], delay[tight])
        p = r.problem
        idx = p.conflict_time_indices()
        entry_t = p.free_flow_times()  # for the order of zones along a path
        out = []
        for v in np.argsort(-score, kind="stable"):
            if score[v] <= _IMPROVE:
                break
            mine = np.flatnonzero((self.veh == v).any(axis=1) & self.movable[self.enc])
            if mine.size == 0:
                continue
            side_v = np.where(self.veh[mine, 0] == v, 0, 1)
            when = entry_t[idx[mine, side_v, 0]]
            encs, first_at = [], {}
            for c in mine[np.argsort(when, kind="stable")]:
                e = int(self.enc[c])
                if e not in first_at:
                    first_at[e] = len(encs)
                    encs.append(e)
            hot = sorted({first_at[int(self.enc[c])] for c in mine[tight[mine]]},
                         key=lambda k: -float(np.max(delay[self.members[encs[k]]])))
            for k in hot:
                lo = max(0, k - 1)
                out.append(tuple(encs[lo:lo + self.window]))
            # where v goes first before a late vehicle (yield?), and where v is late
            # behind another (pass?): a wait need not bind to be worth removing
            late = delay[mine] > 1e-6
            for where in (late & (side_v == self.side[mine]), late & (side_v != self.side[mine])):
                ranked = mine[where][np.argsort(-delay[mine][where], kind="stable")]
                hub = list(dict.fromkeys(int(e) for e in self.enc[ranked]))[:_HUB]
                if len(hub) > 1:
                    out.append(tuple(sorted(hub)))
        return out

    def window_pass(self, tried: set) -> bool:
        for w in self.windows():
            key = (w, self.side[np.concatenate([self.members[e] for e in w])].tobytes())
            if key in tried:
                continue
            tried.add(key)
            if self.solve_window(list(w)):
                return True
        return False

    def solve_window(self, w: list) -> bool:
        """Branch and bound over the orders of the encounters ``w`` (the others fixed)."""
        best = self.ev.objective_s - _IMPROVE
        found = None
        active = np.ones(self.side.size, dtype=bool)
        for e in w:
            active[self.members[e]] = False
        cap = self.rounds_cap() + 2 * len(w)
        root = self.evaluate(self.side, active, cap, cutoff=best)
        if root is None or root.objective_s >= best:
            return False
        stack = [(0, self.side, active, root)]
        while stack:
            depth, side, act, parent = stack.pop()
            if parent.objective_s >= best:
                continue
            e = w[depth]
            children = []
            for new in (side, self.flipped(side, e)):
                a = act.copy()
                a[self.members[e]] = True
                # the parent (fewer edges) is a lower bound to start from
                ev = self.evaluate(new, a, cap, parent, cutoff=best)
                if ev is None or ev.objective_s >= best:
                    continue
                if depth + 1 == len(w):
                    best, found = ev.objective_s, (new, ev)
                else:
                    children.append((new, a, ev))
            for new, a, ev in sorted(children, key=lambda t: -t[2].objective_s):
                stack.append((depth + 1, new, a, ev))  # the lower bound first
        if found is None:
            return False
        self.accept(*found, f"window {len(w)}")
        return True


def _links(problem: Problem, side: np.ndarray) -> np.ndarray:
    """The conflicts whose edges give the same least solution as all of them: the
    consecutive links of every zone whose order is a sequence, all pairs of the others
    (:func:`traffic_opt.precedence.zone_sequences`; the rest follow along the paths, as in
    ``lp``'s rows). A start's evaluation on them costs O(occupancies), not O(pairs)."""
    veh = problem.conflict_vehicles
    order = veh[np.arange(problem.n_conflicts), side]
    active = np.zeros(problem.n_conflicts, dtype=bool)
    active[zone_sequences(problem, order).links] = True
    return active


def search(problem: Problem, relax: Relaxation, starts: dict, *, deadline: float | None = None,
           max_evaluations: int | None = None, window: int = 4) -> SearchResult:
    """Improve the best of ``starts`` (``{label: order_first}``) on the relaxation ``relax``.

    Stops at the ``perf_counter`` value ``deadline``, after ``max_evaluations`` relaxation
    evaluations (the deterministic budget; the starts, always evaluated, count), or at a
    local optimum of the flips and of the windows (``window`` consecutive encounters; 0:
    flips only), whichever comes first.
    """
    t0 = time.perf_counter()
    st = _Search(relax, deadline, max_evaluations, int(window), t0)
    bounds_: dict = {}
    best = None
    forced = relax.forced
    stopped = "local optimum"
    try:
        for label, order in starts.items():  # (always evaluated, whatever the budget)
            side = first_side(problem, order)
            side = np.where(forced >= 0, forced, side)  # already inside goes first
            st.evaluations += 1
            ev = relax.evaluate(side, _links(problem, side))
            bounds_[label] = np.nan if ev is None else ev.objective_s
            if ev is not None and (best is None or ev.objective_s < best[2].objective_s):
                best = (label, side, ev)
        if best is None:
            return SearchResult(None, np.nan, "", bounds_, st.evaluations, 0,
                                time.perf_counter() - t0, stopped, ())
        for label, order in starts.items():  # a start with cycles, repaired after the best
            if np.isfinite(bounds_[label]):
                continue
            if st.out_of_time():  # a repair is an improvement, within the budget only
                stopped = "budget"
                break
            side = st.repaired(np.where(forced >= 0, forced, first_side(problem, order)),
                               best[1])
            if side is not None:
                st.evaluations += 1
                ev = relax.evaluate(side, _links(problem, side))
                if ev is not None and ev.objective_s < best[2].objective_s:
                    best = (f"{label}+repair", side, ev)
        st.accept(best[1], best[2])
        tried: set = set()
        while stopped == "local optimum":
            if st.out_of_time():
                raise _OutOfBudget("budget")
            if st.flip_pass():
                continue
            if not st.window_pass(tried):
                break
    except _OutOfBudget as exc:
        stopped = str(exc)
    for label in starts:
        bounds_.setdefault(label, np.nan)
    if best is None:
        return SearchResult(None, np.nan, "", bounds_, st.evaluations, 0,
                            time.perf_counter() - t0, stopped, ())
    veh = problem.conflict_vehicles
    order = veh[np.arange(problem.n_conflicts), st.side]
    return SearchResult(order, st.ev.objective_s, best[0], bounds_, st.evaluations,
                        len(st.history) - 1, time.perf_counter() - t0, stopped,
                        tuple(st.history), relax.inverse_speeds(st.ev))

