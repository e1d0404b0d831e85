"""Verified candidate points, warm starts and failure reports, shared by the formulations.

A *candidate* is a point x = 1/v whose speeds pass :func:`traffic_opt.verification.verify`,
labelled by where it came from (the warm start, a polished LP, the solver's raw point).
``qp``, ``nlp`` and ``milp`` collect candidates and return the best; when their solver fails
they report it with :func:`failure`, the best candidate riding along as
``Schedule.incumbent``. Nothing here needs a nonlinear solver.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from traffic_opt.problem import Problem
from traffic_opt.schedule import Schedule, Status
from traffic_opt.verification import verify

from . import backends
from .lp import order_lp
from .timing import bounds, objective_vector, order_from_x

__all__ = [
    "Candidate",
    "WarmStart",
    "best_candidate",
    "failure",
    "free_flow_point",
    "order_lp_point",
    "remaining",
    "verified",
    "warm_start_point",
]


@dataclass(frozen=True)
class Candidate:
    """A verified point: inverse speeds, the order they realise, their mean travel time."""

    label: str
    x: np.ndarray
    order_first: np.ndarray
    objective: float


def order_lp_point(
    problem: Problem, order_first: np.ndarray, backend: str, time_limit_s: float | None,
    kinematic: bool = False,
) -> tuple[np.ndarray | None, Status, str]:
    """Solve the fixed-order LP (with the kinematic rows if asked); returns (x or None, LP
    status, solver message)."""
    prog = order_lp(problem, order_first, kinematic=kinematic)
    res = backends.solve(prog, backend, time_limit_s=time_limit_s)
    x = None
    n = problem.n_segments  # checkpoint times may follow x (formulations.checkpoints)
    if res.status == Status.OPTIMAL and res.x is not None:
        x = np.clip(res.x[:n], prog.lo[:n], prog.hi[:n])
    return x, res.status, f"{res.status.value}: {res.message}"


def verified(
    problem: Problem, label: str, x: np.ndarray | None, order_first=None
) -> Candidate | None:
    """A :class:`Candidate` if the speeds 1/x pass ``traffic_opt.verify``, else ``None``.

    The order is read off x (so a stated order can never contradict the times).
    """
    if x is None or not np.all(np.isfinite(x)) or np.any(x <= 0):
        return None
    order = order_from_x(problem, x) if order_first is None else np.asarray(order_first)
    sched = Schedule(problem, Status.LOCALLY_OPTIMAL, speed_mps=1.0 / x, order_first=order)
    if not verify(problem, sched).ok:
        return None
    return Candidate(label, x, order, float(objective_vector(problem) @ x))


@dataclass(frozen=True)
class WarmStart:
    """The start point of an IPOPT solve and where it came from."""

    x0: np.ndarray | None  # None when the fixed-order LP admits no schedule
    candidate: Candidate | None  # the start point, if it verifies
    source: str  # "schedule" or "lp"
    lp_status: Status
    lp_message: str


def warm_start_point(
    problem: Problem, order_first: np.ndarray, warm_start, lp_backend: str
) -> WarmStart:
    """The given schedule's x if it has speeds, else the LP of the order (shared by qp/nlp)."""
    if warm_start is not None and warm_start.ok:
        x0 = 1.0 / warm_start.speed_mps
        return WarmStart(
            x0, verified(problem, "warm_start", x0), "schedule", Status.OPTIMAL, ""
        )
    x0, status, msg = order_lp_point(problem, order_first, lp_backend, None)
    return WarmStart(x0, verified(problem, "warm_start", x0, order_first), "lp", status, msg)


def remaining(deadline: float | None) -> float | None:
    """Seconds left before ``deadline`` (a ``perf_counter`` value), or ``None``."""
    if deadline is None:
        return None
    return max(deadline - time.perf_counter(), 1e-3)


def free_flow_point(problem: Problem) -> np.ndarray:
    """x at full speed (a start point when no feasible warm start exists)."""
    return bounds(problem)[0].copy()


def best_candidate(
    candidates: list[Candidate], preference: tuple[str, ...]
) -> Candidate | None:
    """The lowest mean travel time; ties within round-off go to the earlier label."""
    if not candidates:
        return None
    low = min(c.objective for c in candidates)
    ties = [c for c in candidates if c.objective <= low + 1e-9 * max(1.0, abs(low))]
    return min(ties, key=lambda c: preference.index(c.label))


def failure(
    problem: Problem,
    status: Status,
    detail: str,
    best: Candidate | None,
    extra: dict,
    common: dict,
    why: str | None = None,
) -> Schedule:
    """A schedule without speeds that says why, with the best verified point as incumbent.

    ``traffic_opt.solve`` returns its ``Schedule.incumbent`` with status ``fallback``.
    """
    if status in (Status.OPTIMAL, Status.LOCALLY_OPTIMAL):
        status = Status.ERROR
        why = why or "IPOPT converged but the result did not pass verification"
    why = why or {
        Status.TIME_LIMIT: "IPOPT stopped at its time or iteration limit",
        Status.LOCALLY_INFEASIBLE: "IPOPT converged to a point of local infeasibility",
    }.get(status, "IPOPT failed")
    msg = f"{why} ({detail})"
    incumbent = None
    if best is not None:
        incumbent = Schedule(
            problem,
            Status.FALLBACK,
            speed_mps=1.0 / best.x,
            order_first=best.order_first,
            objective=best.objective,
            message=f"{best.label} point after: {msg}",
            extra={"incumbent_of": best.label},
            **common,
        )
        msg += f"; incumbent: the verified {best.label} point"
    return Schedule(problem, status, message=msg, extra=extra, incumbent=incumbent, **common)
