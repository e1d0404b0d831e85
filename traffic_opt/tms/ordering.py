"""Crossing orders for the TMS: the cascade of orders it tries (first-come-first-served per
encounter, :func:`~traffic_opt.precedence.fcfs_order`, lives with the other order rules in
:mod:`traffic_opt.precedence` and is re-exported here)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

import formulations

from .. import api
from ..errors import InfeasibleError, ProblemError, SolverError
from ..precedence import fcfs_order, heuristic_order
from ..problem import Problem
from ..schedule import Schedule, Status
from .zones import crossing_sequences, sequence_ranks

__all__ = [
    "ORDER_RULES",
    "BackgroundSearch",
    "OrderCascade",
    "executed_order",
    "fcfs_order",
    "switch_pays",
]


def _inside(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Per conflict: which vehicle is inside the zone now (range from segment 0), ``(C, 2)``,
    and whether exactly one is (that one must go first)."""
    inside = problem.conflict_segments[:, :, 0] == 0
    return inside, inside.any(axis=1) & ~inside.all(axis=1)


ORDER_RULES = ("fcfs", "heuristic")  # the values of ``TMS(order_rule=...)``


def executed_order(problem: Problem, keys: Sequence, previous: dict | None) -> np.ndarray:
    """Per pairwise conflict, the vehicle (index) that the previous plan's order
    ``previous`` (``{zone key: occupancy identities in crossing order}``, see
    :attr:`ActivePlan.order <traffic_opt.tms.ActivePlan.order>`) sends first there, or −1
    where it has none (a zone it did not know, or an occupancy new to it): the order the
    vehicles are executing. ``keys`` are the problem's zone keys, a
    :class:`~traffic_opt.tms.zones.ZoneKeys` (its ``occupancies`` name the occupancies).
    O(occupancies) lookups and O(pairs) numpy."""
    out = np.full(problem.n_conflicts, -1, dtype=int)
    if not previous or not keys or out.size == 0:
        return out
    rank = sequence_ranks(problem, keys, previous)
    p, q = problem.pair_occupancies[:, 0], problem.pair_occupancies[:, 1]
    known = (rank[p] >= 0) & (rank[q] >= 0)
    veh = problem.conflict_vehicles
    first = np.where(rank[p] < rank[q], veh[:, 0], veh[:, 1])
    out[known] = first[known]
    return out


def switch_pays(held: Schedule, new: Schedule, executed: np.ndarray, hold_s: float) -> bool:
    """Whether the crossing order of ``new`` saves enough travel time against ``held`` (the
    schedule of the carried-over order) to pay for switching to it.

    ``executed`` is the order being executed (:func:`executed_order`, −1 on new zones). A
    vehicle of a zone where ``held`` keeps the executed order and ``new`` reverses it must
    change what it is doing, which a physical vehicle cannot follow at once (a stop it was
    not braking for, or a start: about ``v / a_max`` lost against a plan that assumes any
    acceleration). So the switch is taken only if the total travel time falls by at least
    ``hold_s`` per such vehicle: ``Σ travel(held) − Σ travel(new) ≥ hold_s × n_changed``.
    Changes on zones the previous plan did not know, or where ``held`` already departs
    from it, cost nothing (``n_changed = 0``: any order no worse than ``held`` is taken).
    Without the rule the search flipped zones of the 30-AGV jam back and forth from tick
    to tick for gains of 0.02–0.2 s of mean travel time, and the physically driven jam
    took longer than without the search (``benchmarks.order_loop``).
    """
    if held.order_first is None or new.order_first is None:
        return True
    old, now = np.asarray(held.order_first), np.asarray(new.order_first)
    changed = (executed >= 0) & (old == executed) & (now != executed)
    n_changed = np.unique(held.problem.conflict_vehicles[changed]).size
    gain = float(np.sum(held.travel_times_s) - np.sum(new.travel_times_s))
    return gain >= hold_s * n_changed - 1e-9


@dataclass(frozen=True)
class OrderCascade:
    """The crossing orders the TMS tries in turn, each only if the one before failed.

    1. First-come-first-served per encounter (:func:`fcfs_order`), with ``rule="fcfs"``;
    2. the previous plan's order on the zones it knew, FCFS on new ones (:meth:`held_order`);
    3. the precedence-graph heuristic (:func:`~traffic_opt.precedence.heuristic_order`);
    4. as a last resort the exact MILP, to its first solution within ``milp_time_limit_s``
       (:meth:`exact`; the TMS runs it in the background, :class:`BackgroundSearch`).

    :meth:`candidates` yields 1–3, each built only when asked for (the heuristic costs
    milliseconds on thousands of zones), or with ``held_first`` the held order first (a
    formulation that improves orders then starts from the previous tick's, so that the
    improvement accumulates over the receding horizon); :meth:`feasible` is the cheap test
    an order passes before a formulation that chooses its own order is started from it.

    Parameters
    ----------
    rule
        ``"fcfs"`` or ``"heuristic"`` (no FCFS candidate: the heuristic's order, after the
        held one).
    milp_time_limit_s
        Budget of the MILP's search.
    """

    rule: str = "fcfs"
    milp_time_limit_s: float = 0.5

    def __post_init__(self):
        if self.rule not in ORDER_RULES:
            raise ProblemError(f"expected 'fcfs' or 'heuristic', got {self.rule!r}",
                               "order_rule")

    def candidates(self, problem: Problem, keys: Sequence = (),
                   previous: dict | None = None, *, held_first: bool = False
                   ) -> Iterator[np.ndarray]:
        """Crossing orders to try, best guess first.

        ``keys`` name the problem's zones across ticks and ``previous`` is the previous
        plan's ``{zone key: first vehicle id}`` (see :meth:`held_order`); ``held_first``
        puts the held order before FCFS.
        """
        fcfs = fcfs_order(problem) if self.rule == "fcfs" else None
        held = self.held_order(problem, keys, fcfs, previous) if held_first else None
        if held is not None:
            yield held
        if fcfs is not None:
            yield fcfs
        if not held_first:
            held = self.held_order(problem, keys, fcfs, previous)
            if held is not None:
                yield held
        try:
            yield heuristic_order(problem)
        except InfeasibleError:
            return

    @staticmethod
    def held_order(problem: Problem, keys: Sequence, base: np.ndarray | None,
                   previous: dict | None) -> np.ndarray | None:
        """The previous plan's order on the zones it knew, ``base`` (FCFS) on new ones.

        After a new assignment FCFS can contradict itself across the encounters of a long
        itinerary; the previous plan's order was feasible and the vehicles have been
        executing it, so holding it is the natural receding-horizon guess. A vehicle
        inside a zone still goes first. ``keys`` are the zones' identities across ticks (one
        per zone, with its occupancies' identities, see
        :class:`~traffic_opt.tms.horizon.Horizon`), ``previous`` the previous plan's
        ``{zone key: occupancy identities in crossing order}``: on every pair of
        occupancies both known to the previous sequence of their zone, the one earlier
        there goes first. ``None`` when there is nothing to hold (or it is ``base``
        itself).
        """
        if not previous or not keys:
            return None
        if base is None:
            base = fcfs_order(problem)
        held = executed_order(problem, keys, previous)
        ok = (held >= 0) & ~_inside(problem)[1]  # the forced order stays
        if not ok.any():
            return None
        out = base.copy()
        out[ok] = held[ok]
        return None if np.array_equal(out, base) else out

    @staticmethod
    def feasible(problem: Problem, order: np.ndarray) -> bool:
        """A cheap test of a crossing order: the paper's LP (no kinematic rows) for it is
        feasible. Without the infeasibility diagnosis (seconds on large problems)."""
        lp = formulations.create("lp", {"kinematic": False, "diagnose": False})
        return lp.solve(problem, order=order).status == Status.OPTIMAL

    def exact(self, problem: Problem, *, kinematic: bool = False
              ) -> tuple[Schedule | None, str]:
        """The MILP's schedule (it chooses the order), or ``None`` and why there is none.

        For when no candidate order is feasible (e.g. a precedence cycle after a new
        assignment). ``kinematic``: with the ``lp`` kinematic rows. Within
        :attr:`milp_time_limit_s`; the TMS runs it in the background
        (:class:`BackgroundSearch`) so that no tick waits for it past its period. HiGHS is
        called directly: through cvxpy, the first call of a process would spend about 0.4 s
        importing cvxpy alone. The search stops at its first solution
        (``max_solutions=1``): any feasible order ends the wait, and the order search
        improves it from the next tick on.
        """
        why = "it found none within its time limit"
        try:
            exact = api.solve(problem, "milp", fallback=False, diagnose=False,  # not read
                              time_limit_s=self.milp_time_limit_s, kinematic=kinematic,
                              backend="direct", max_solutions=1, start="heuristic")
        except InfeasibleError:
            return None, "it proves that none exists"
        except SolverError as exc:
            return None, f"it failed ({exc})"
        return (exact, why) if exact.ok else (None, why)


class BackgroundSearch:
    """The MILP of last resort in a worker thread, so that no tick waits past its period.

    When no candidate order of a tick is feasible, :meth:`start` runs
    :meth:`OrderCascade.exact` in a thread (HiGHS releases the GIL) and the tick waits for it
    only as long as its period allows (:meth:`wait`). If the search outlives the tick, the
    tick fails (the previous plan stays, or the vehicles stay at rest) and the search goes
    on; the first tick after it has finished takes its crossing order, named by zone keys,
    as its first candidate (:meth:`take_order`): the order, not the schedule, is carried
    over, so that tick re-solves it for the vehicles' new states and verifies it as any
    candidate. One search runs at a time.
    """

    def __init__(self):
        self._pool: ThreadPoolExecutor | None = None
        self._future: Future | None = None
        self._problem: Problem | None = None
        self._keys: tuple = ()

    @property
    def pending(self) -> bool:
        """A search has been started and its result not yet taken."""
        return self._future is not None

    def start(self, cascade: OrderCascade, problem: Problem, keys: Sequence, *,
              kinematic: bool) -> None:
        """Start :meth:`OrderCascade.exact` on ``problem`` (zones named ``keys``)."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tms-milp")
        self._problem, self._keys = problem, keys
        self._future = self._pool.submit(cascade.exact, problem, kinematic=kinematic)

    def wait(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for the pending search; whether it has finished."""
        if self._future is None:
            return False
        try:
            self._future.result(timeout=max(timeout_s, 0.0))
        except TimeoutError:
            return False
        return True

    def take_result(self, problem: Problem) -> tuple[Schedule | None, str] | None:
        """The finished search's ``(schedule or None, why)`` if it was started on
        ``problem`` itself (then it is taken), else ``None``."""
        if self._future is None or not self._future.done() or self._problem is not problem:
            return None
        return self._take()

    def take_order(self) -> dict | None:
        """The finished search's order, ``{zone key: occupancy identities in crossing
        order}`` (its schedule's sequences), taken once; ``None`` if none has finished with
        a schedule."""
        if self._future is None or not self._future.done():
            return None
        keys = self._keys
        schedule = self._take()[0]
        if schedule is None:
            return None
        return crossing_sequences(schedule.problem, schedule.times_s, keys)[0]

    def _take(self) -> tuple[Schedule | None, str]:
        future, self._future, self._problem = self._future, None, None
        return future.result()

    def __getstate__(self):  # a TMS is picklable (e.g. to a Dask worker); the search is not
        return {"_pool": None, "_future": None, "_problem": None, "_keys": ()}
