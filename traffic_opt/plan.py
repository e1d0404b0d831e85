"""Step-2 results: a Schedule plus one smooth trajectory per vehicle, verified.

JSON format ``traffic_opt.plan/1`` (see DESIGN.md).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ProblemError
from .problem import Problem, _number_list, _read_json, check_format, field_of
from .schedule import Schedule, Status

if TYPE_CHECKING:
    from .smoothing.trajectory import Trajectory
    from .verify import Report

FORMAT = "traffic_opt.plan/1"

__all__ = ["FORMAT", "Plan", "load_plan"]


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
        ``schedule.status.value``, or ``"limits_exceeded"`` when the verifier found a
        vehicle over its acceleration or jerk limit, or ``"invalid"`` for a plan loaded from
        JSON that failed verification.
    report
        The verifier's report (``None`` only for a plan that was never verified).
    """

    schedule: Schedule
    trajectories: tuple[Trajectory, ...]
    smoother: str = "none"
    smooth_time_s: float = 0.0
    status: str = ""
    report: Report | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "trajectories", tuple(self.trajectories))
        if not self.status:
            object.__setattr__(self, "status", self.schedule.status.value)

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

    # ---- metrics ---------------------------------------------------------------------------

    def metrics(self):
        """Per-vehicle drivability figures as a pandas DataFrame.

        Columns: vehicle, travel_time_s, peak_abs_a_mps2, peak_abs_j_mps3, jerk_cost
        (∫ j² dt, m²/s⁵), first_order_peak_a_mps2 (the peak |a| of a first-order speed loop
        with a 0.2 s time constant tracking the raw Step-1 profile, for comparison: the
        paper's robot saw about 3× higher peaks without smoothing), a_max_mps2, j_max_mps3.
        """
        import pandas as pd

        from .smoothing.metrics import first_order_peak_accel

        p = self.problem
        lag = first_order_peak_accel(self.schedule, tau_s=0.2)
        rows = []
        for i, (v, traj) in enumerate(zip(p.vehicles, self.trajectories)):
            rows.append(
                {
                    "vehicle": v.id,
                    "travel_time_s": float(traj.t_end - v.release_time_s),
                    "peak_abs_a_mps2": traj.peak_abs(2),
                    "peak_abs_j_mps3": traj.peak_abs(3),
                    "jerk_cost": traj.jerk_cost(),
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
        """Read a ``traffic_opt.plan/1`` document for ``problem`` (not yet verified)."""
        from .smoothing.trajectory import Trajectory

        doc = _read_json(source)
        check_format(doc, FORMAT)
        vehicles = field_of(doc, "vehicles", "", "list")
        if len(vehicles) != problem.n_vehicles:
            raise ProblemError(
                f"the plan has {len(vehicles)} vehicles, the problem {problem.n_vehicles}",
                "vehicles",
            )
        speeds, trajectories = [], []
        for i, (vd, v) in enumerate(zip(vehicles, problem.vehicles)):
            path = f"vehicles[{i}]"
            if not isinstance(vd, dict):
                raise ProblemError(f"expected an object, got {type(vd).__name__}", path)
            vid = field_of(vd, "id", path, "str")
            if vid != v.id:
                raise ProblemError(f"expected vehicle {v.id!r}, got {vid!r}", f"{path}.id")
            sp = field_of(vd, "speeds", path, "list")
            if len(sp) != v.n_segments:
                raise ProblemError(
                    f"expected {v.n_segments} speeds, got {len(sp)}", f"{path}.speeds"
                )
            for k, x in enumerate(sp):
                if isinstance(x, bool) or not isinstance(x, (int, float)):
                    raise ProblemError("expected a number", f"{path}.speeds[{k}]")
            speeds.append(np.array(sp, dtype=float))
            trajectories.append(
                Trajectory.from_json(field_of(vd, "trajectory", path, "list"), f"{path}.trajectory")
            )
        order = doc.get("order") or []
        first = None
        if order:
            if not isinstance(order, list) or len(order) != problem.n_conflicts:
                raise ProblemError(f"expected {problem.n_conflicts} entries", "order")
            first = []
            for c, od in enumerate(order):
                if not isinstance(od, dict):
                    raise ProblemError("expected an object", f"order[{c}]")
                vid = field_of(od, "first", f"order[{c}]", "str")
                if vid not in problem.vehicle_ids:
                    raise ProblemError(f"unknown vehicle id {vid!r}", f"order[{c}].first")
                first.append(problem.vehicle_index(vid))
        status = doc.get("status", "")
        try:
            sched_status = Status(status)
        except ValueError:
            sched_status = Status.OPTIMAL if status == "limits_exceeded" else Status.FALLBACK
        schedule = Schedule(
            problem,
            sched_status,
            speed_mps=np.concatenate(speeds),
            order_first=first,
            objective=(
                field_of(doc, "objective", "", "number")
                if doc.get("objective") is not None
                else np.nan
            ),
            formulation=str(doc.get("formulation", "")),
            backend=str(doc.get("backend", "")),
            solve_time_s=_optional_number(doc, "solve_time_s"),
            build_time_s=_optional_number(doc, "build_time_s"),
        )
        stored_times = [
            _number_list(field_of(vd, "times", f"vehicles[{i}]", "list"), f"vehicles[{i}].times")
            for i, vd in enumerate(vehicles)
        ]
        return cls(
            schedule,
            tuple(trajectories),
            smoother=str(doc.get("smoother", "none")),
            smooth_time_s=_optional_number(doc, "smooth_time_s"),
            status=str(status),
            extra={"stored_times": stored_times},
        )


def _optional_number(doc: Mapping, key: str) -> float:
    """A number field that may be missing or null (then 0)."""
    if doc.get(key) is None:
        return 0.0
    return field_of(doc, key, "", "number")


def load_plan(path: str | os.PathLike, problem: Problem) -> Plan:
    """Load a ``traffic_opt.plan/1`` file for ``problem`` (check it with ``traffic_opt.verify``)."""
    return Plan.from_json(Path(path), problem)
