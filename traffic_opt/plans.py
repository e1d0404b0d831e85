"""Step-2 results: a Schedule plus one smooth trajectory per vehicle, verified.

JSON format ``traffic_opt.plan/1`` (see docs/formats.md).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ProblemError
from .jsonio import check_format, check_keys, did_you_mean, field_of, number_list, read_document
from .problem import Problem
from .schedule import Schedule, Status

if TYPE_CHECKING:
    from .trajectory import Trajectory
    from .verification import Report

FORMAT = "traffic_opt.plan/1"

__all__ = ["FORMAT", "Plan", "PlanStatus", "load_plan"]


class PlanStatus(StrEnum):
    """Outcome of a plan: the schedule's :class:`~traffic_opt.Status`, or a Step-2 verdict.

    The members compare equal to their strings (``plan.status == "optimal"``), and the JSON
    document holds the strings.

    ``OPTIMAL`` … ``ERROR``
        The schedule's status (same names and values as :class:`~traffic_opt.Status`).
    ``LIMITS_EXCEEDED``
        Safe, but the verifier found a vehicle over its acceleration or jerk limit.
    ``INVALID``
        A plan loaded from JSON that failed verification.
    """

    OPTIMAL = "optimal"
    LOCALLY_OPTIMAL = "locally_optimal"
    TIME_LIMIT = "time_limit"
    FALLBACK = "fallback"
    INFEASIBLE = "infeasible"
    LOCALLY_INFEASIBLE = "locally_infeasible"
    ERROR = "error"
    LIMITS_EXCEEDED = "limits_exceeded"
    INVALID = "invalid"


@dataclass(frozen=True, eq=False)
class Plan:
    """A verified two-step plan.

    Parameters
    ----------
    schedule
        The Step-1 schedule (piecewise-constant speeds).
    trajectories
        One piecewise-polynomial ``s(t)`` per vehicle, in the problem's vehicle order.
    smoother
        Name of the Step-2 smoother.
    smooth_time_s
        Wall-clock time of Step 2.
    status
        A :class:`PlanStatus` (a string given here is converted): the schedule's status, or
        ``limits_exceeded`` when the verifier found a vehicle over its acceleration or jerk
        limit, or ``invalid`` for a plan loaded from JSON that failed verification. Empty:
        the schedule's status. A status unknown to :class:`PlanStatus` is kept as given (a
        plain ``str``); the ``plan/1`` reader rejects one.
    report
        The verifier's report (``None`` only for a plan that was never verified).
    extra
        Free-form figures for people; no code reads them.
    continuous
        Whether s, v and a are continuous along the trajectories (the smoother says so);
        the verifier checks the jumps at the knots and the boundary states only then.
    stored_times_s
        For a plan read from JSON, the segment entry times the file states, one array per
        vehicle (the verifier checks that they follow from the speeds); otherwise ``None``.
    smoother_timed_out
        Whether the smoother stopped at its time budget.
    smoother_info
        The smoother's diagnostics (:attr:`SmootherResult.info
        <traffic_opt.smoothing.SmootherResult.info>`): for ``spline`` one ``SplineInfo``
        per vehicle, for ``paper`` a dict; ``None`` if it has none.
    """

    schedule: Schedule
    trajectories: tuple[Trajectory, ...]
    smoother: str = "none"
    smooth_time_s: float = 0.0
    status: PlanStatus | str = ""
    report: Report | None = None
    extra: dict = field(default_factory=dict)
    continuous: bool = True
    stored_times_s: tuple[np.ndarray, ...] | None = None
    smoother_timed_out: bool = False
    smoother_info: Any = None

    def __post_init__(self):
        object.__setattr__(self, "trajectories", tuple(self.trajectories))
        status = self.status or self.schedule.status.value
        try:
            status = PlanStatus(status)
        except ValueError:  # a status this version does not know, read from a file: kept
            status = str(status)
        object.__setattr__(self, "status", status)
        if self.stored_times_s is not None:
            object.__setattr__(self, "stored_times_s", tuple(self.stored_times_s))

    @property
    def problem(self) -> Problem:
        return self.schedule.problem

    @property
    def ok(self) -> bool:
        """True when the plan passed every check of the verifier."""
        return self.report is not None and self.report.ok

    def trajectory(self, vehicle: int | str) -> Trajectory:
        i = self.problem.vehicle_index(vehicle) if isinstance(vehicle, str) else int(vehicle)
        return self.trajectories[i]

    def with_(self, **changes) -> Plan:
        return replace(self, **changes)

    def __repr__(self) -> str:
        # one line, as the Schedule's (the dataclass default printed every trajectory)
        s = self.schedule
        if self.report is None:
            checked = "not verified"
        elif self.report.ok:
            checked = "verified"
        else:
            checked = f"fails verification ({len(self.report.safety_violations)} violations)"
        return (
            f"Plan({s.formulation or '?'}[{s.backend or '?'}] + {self.smoother}: "
            f"{self.status}, {self.problem.n_vehicles} vehicles, mean travel time "
            f"{s.mean_travel_time_s:.3f} s, {checked})"
        )

    # ---- metrics ---------------------------------------------------------------------------

    def metrics(self):
        """Per-vehicle drivability figures as a pandas DataFrame.

        Columns: vehicle, travel_time_s, peak_abs_a_mps2, peak_abs_j_mps3,
        max_speed_jump_mps and max_accel_jump_mps2 (the largest jump of v and of a at a
        knot, from the initial state at the release and to rest at the arrival; 0 for a
        smoothed plan), jerk_cost (∫ j² dt, m²/s⁵), first_order_peak_a_mps2 (the peak |a|
        of a first-order speed loop with a 0.2 s time constant tracking the raw Step-1
        profile, for comparison: the paper's robot saw about 3× higher peaks without
        smoothing), a_max_mps2, j_max_mps3 (``nan``: no limit).

        In a discontinuous plan (the ``none`` smoother) a speed jump is an impulse of
        acceleration: peak |a|, peak |j| and the jerk cost are then ``inf``, never the 0
        that the pieces' own polynomials give; a jump of a alone makes |j| and the jerk cost
        ``inf``.
        """
        import pandas as pd

        from .smoothing.metrics import first_order_peak_accel, knot_jumps

        p = self.problem
        lag = first_order_peak_accel(self.schedule, tau_s=0.2)
        rows = []
        for i, (v, traj) in enumerate(zip(p.vehicles, self.trajectories)):
            jv, ja = np.abs(knot_jumps(traj, v.v0_mps, v.a0_mps2)).max(axis=1)
            impulse_a = not self.continuous and jv > 0
            impulse_j = not self.continuous and (jv > 0 or ja > 0)
            rows.append(
                {
                    "vehicle": v.id,
                    "travel_time_s": float(traj.t_end - v.release_time_s),
                    "peak_abs_a_mps2": np.inf if impulse_a else traj.peak_abs(2),
                    "peak_abs_j_mps3": np.inf if impulse_j else traj.peak_abs(3),
                    "max_speed_jump_mps": float(jv),
                    "max_accel_jump_mps2": float(ja),
                    "jerk_cost": np.inf if impulse_j else traj.jerk_cost(),
                    "first_order_peak_a_mps2": float(lag[i]),
                    "a_max_mps2": np.nan if v.a_max_mps2 is None else v.a_max_mps2,
                    "j_max_mps3": np.nan if v.j_max_mps3 is None else v.j_max_mps3,
                }
            )
        return pd.DataFrame(rows)

    # ---- JSON ------------------------------------------------------------------------------

    def to_json(self, path: str | os.PathLike | None = None, *, indent: int | None = None):
        """The ``traffic_opt.plan/1`` document as a dict; written to ``path`` if given."""
        s = self.schedule
        p = self.problem
        vehicles = []
        for i, v in enumerate(p.vehicles):
            vehicles.append(
                {
                    "id": v.id,
                    "speeds": s.vehicle_speeds(i).tolist(),
                    "times": s.vehicle_times(i).tolist(),
                    "trajectory": self.trajectories[i].to_json(),
                }
            )
        doc = {
            "format": FORMAT,
            "formulation": s.formulation,
            "smoother": self.smoother,
            "status": self.status,
            "objective": s.objective if np.isfinite(s.objective) else None,
            "solve_time_s": s.solve_time_s,
            "build_time_s": s.build_time_s,
            "smooth_time_s": self.smooth_time_s,
            "backend": s.backend,
            "vehicles": vehicles,
            "order": s.order(),
        }
        if path is not None:
            Path(path).write_text(json.dumps(doc, indent=indent))
        return doc

    @classmethod
    def from_json(cls, source: str | os.PathLike | Mapping[str, Any], problem: Problem) -> Plan:
        """Read a ``traffic_opt.plan/1`` document for ``problem`` (not yet verified).

        Raises
        ------
        ProblemError
            For a bad document, or one that does not belong to ``problem`` (other vehicles,
            other segment counts, another number of zones), naming the JSON path of the
            offending field (and, for a path, starting with the file name).
        """
        return read_document(source, lambda doc: _plan_from_dict(cls, doc, problem))


# The fields of each object of the format (any other key, unless an ``x-`` extension, is an
# error, as in problem/1).
_TOP = ("format", "formulation", "smoother", "status", "objective", "solve_time_s",
        "build_time_s", "smooth_time_s", "backend", "vehicles", "order")
_VEHICLE = ("id", "speeds", "times", "trajectory")
_ORDER = ("conflict", "first")
_NOT_THIS_PROBLEM = "the plan does not belong to this problem: "


def _plan_from_dict(cls, doc: Mapping, problem: Problem) -> Plan:
    """The plan of a parsed ``plan/1`` document for ``problem`` (see :meth:`Plan.from_json`)."""
    from .trajectory import Trajectory

    check_format(doc, FORMAT)
    check_keys(doc, _TOP, "")
    vehicles = field_of(doc, "vehicles", "", "list")
    _check_vehicles_belong(vehicles, problem)
    speeds, trajectories, stored_times = [], [], []
    for i, vd in enumerate(vehicles):
        path = f"vehicles[{i}]"
        speeds.append(_speeds(vd["speeds"], f"{path}.speeds"))
        trajectories.append(
            Trajectory.from_json(field_of(vd, "trajectory", path, "list"), f"{path}.trajectory")
        )
        stored_times.append(number_list(field_of(vd, "times", path, "list"), f"{path}.times"))
    status = field_of(doc, "status", "", "str", "")
    if status in _NO_PLAN:
        raise ProblemError(f"a plan cannot have status {status!r} (that outcome has no "
                           "schedule)", "status")
    if status and status not in _KNOWN_STATUSES:
        raise ProblemError(f"unknown status {status!r}" + did_you_mean(status, _KNOWN_STATUSES),
                           "status")
    try:
        sched_status = Status(status)
    except ValueError:
        sched_status = Status.OPTIMAL if status == "limits_exceeded" else Status.FALLBACK
    objective = doc.get("objective")
    schedule = Schedule(
        problem,
        sched_status,
        speed_mps=np.concatenate(speeds),
        order_first=_order(doc, problem),
        objective=np.nan if objective is None else field_of(doc, "objective", "", "number"),
        formulation=field_of(doc, "formulation", "", "str", ""),
        backend=field_of(doc, "backend", "", "str", ""),
        solve_time_s=_optional_number(doc, "solve_time_s"),
        build_time_s=_optional_number(doc, "build_time_s"),
    )
    smoother = field_of(doc, "smoother", "", "str", "none")
    return cls(
        schedule,
        tuple(trajectories),
        smoother=smoother,
        smooth_time_s=_optional_number(doc, "smooth_time_s"),
        status=status,
        continuous=_smoother_is_continuous(smoother),
        stored_times_s=tuple(stored_times),
    )


# The statuses a plan/1 document may have: a plan's, not the Step-1 outcomes without speeds.
_NO_PLAN = frozenset({Status.INFEASIBLE, Status.LOCALLY_INFEASIBLE, Status.ERROR})
_KNOWN_STATUSES = frozenset(s.value for s in PlanStatus) - _NO_PLAN


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _show_ids(ids) -> str:
    """A problem's vehicle ids for a message: all of a few, else the first two and the last."""
    shown = ", ".join(map(repr, ids)) if len(ids) <= 4 else (
        f"{ids[0]!r}, {ids[1]!r}, …, {ids[-1]!r}")
    return f"{_count(len(ids), 'vehicle')}: {shown}"


def _check_vehicles_belong(vehicles: list, problem: Problem) -> None:
    """The plan's vehicles are the problem's, in its order, with its segment counts.

    Checked before anything else of the vehicles, so that a plan for another problem says
    so instead of pointing at the first entry that happens to differ.
    """
    if len(vehicles) != problem.n_vehicles:
        raise ProblemError(
            f"{_NOT_THIS_PROBLEM}the plan has {_count(len(vehicles), 'vehicle')}, the problem "
            f"{problem.n_vehicles}", "vehicles")
    ids = problem.vehicle_ids
    known, seen = set(ids), {}
    for i, (vd, v) in enumerate(zip(vehicles, problem.vehicles)):
        path = f"vehicles[{i}]"
        if not isinstance(vd, dict):
            raise ProblemError(f"expected an object, got {type(vd).__name__}", path)
        check_keys(vd, _VEHICLE, path)
        vid = field_of(vd, "id", path, "str")
        if vid not in known:
            raise ProblemError(f"{_NOT_THIS_PROBLEM}vehicle {vid!r} of the plan is not in the "
                               f"problem ({_show_ids(ids)})", f"{path}.id")
        if vid in seen:
            raise ProblemError(f"duplicate vehicle id {vid!r} (also vehicles[{seen[vid]}])",
                               f"{path}.id")
        seen[vid] = i
        if vid != v.id:
            raise ProblemError(f"expected vehicle {v.id!r} here, got {vid!r} (the plan lists "
                               "the problem's vehicles in another order)", f"{path}.id")
        n = len(field_of(vd, "speeds", path, "list"))
        if n != v.n_segments:
            raise ProblemError(f"{_NOT_THIS_PROBLEM}vehicle {vid!r} has {_count(n, 'segment')} "
                               f"in the plan and {v.n_segments} in the problem", f"{path}.speeds")


def _speeds(values: list, path: str) -> np.ndarray:
    """A vehicle's speeds: numbers (``NaN`` and infinities pass: the verifier reports them)."""
    out = np.empty(len(values))
    for k, x in enumerate(values):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise ProblemError(f"expected a number, got {type(x).__name__}", f"{path}[{k}]")
        try:
            out[k] = x
        except OverflowError:  # json.loads keeps a 400-digit integer exact
            raise ProblemError("an integer too large for a float", f"{path}[{k}]") from None
    return out


def _order(doc: Mapping, problem: Problem) -> list[int] | None:
    """The stated first vehicle of every conflict (indices), or ``None`` if none is stated."""
    order = doc.get("order")
    if order is None:
        return None
    if not isinstance(order, list):
        raise ProblemError(f"expected a list, got {type(order).__name__}", "order")
    if not order:
        return None
    if len(order) != problem.n_conflicts:
        raise ProblemError(f"{_NOT_THIS_PROBLEM}the plan states the order of "
                           f"{_count(len(order), 'zone')}, the problem has "
                           f"{_count(problem.n_conflicts, 'conflict')}", "order")
    first, known = [], set(problem.vehicle_ids)
    ids = problem.vehicle_ids
    for c, od in enumerate(order):
        path = f"order[{c}]"
        if not isinstance(od, dict):
            raise ProblemError(f"expected an object, got {type(od).__name__}", path)
        check_keys(od, _ORDER, path)
        stated = od.get("conflict", c)
        if isinstance(stated, bool) or not isinstance(stated, int) or stated != c:
            # Entries are matched by position: a reordered list would swap the zones.
            raise ProblemError(f"entry {c} is for conflict {stated!r}: the entries "
                               "must list the conflicts in the problem's order",
                               f"{path}.conflict")
        vid = field_of(od, "first", path, "str")
        if vid not in known:
            raise ProblemError(f"unknown vehicle id {vid!r}", f"{path}.first")
        a, b = (ids[i] for i in problem.conflict_vehicles[c])
        if vid not in (a, b):
            zone = int(problem.pair_zone[c])
            where = "" if zone == c else f" (a pair of zone {zone})"
            raise ProblemError(f"vehicle {vid!r} is not in conflict {c}{where} (between "
                               f"{a!r} and {b!r})", f"{path}.first")
        first.append(problem.vehicle_index(vid))
    return first


def _smoother_is_continuous(name: str) -> bool:
    """Whether the registered smoother ``name`` makes continuous trajectories (an unknown
    name: True, so that the verifier checks continuity rather than skip it)."""
    from . import smoothing

    try:
        return bool(smoothing.get(name).continuous)
    except KeyError:
        return True


def _optional_number(doc: Mapping, key: str) -> float:
    """A duration that may be missing or null (then 0), else a finite number >= 0."""
    if doc.get(key) is None:
        return 0.0
    value = field_of(doc, key, "", "number")
    if value < 0:
        raise ProblemError(f"must be >= 0, got {value}", key)
    return value


def load_plan(path: str | os.PathLike, problem: Problem) -> Plan:
    """Load a ``traffic_opt.plan/1`` file for ``problem`` (check it with ``traffic_opt.verify``)."""
    return Plan.from_json(Path(path), problem)
