"""What a simulation run returns: per task, per run (the ``missions.csv`` row), the logs."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..tms import TickRecord
from .monitor import MonitorReport
from .outputs import csv_row

__all__ = ["POSITION_COLUMNS", "SimResult", "TaskRecord"]

POSITION_COLUMNS = ("t", "vehicle", "x", "y", "v", "a", "j", "lag_s")


@dataclass(frozen=True)
class TaskRecord:
    """What happened to one task (times in seconds, ``nan`` when it did not happen)."""

    id: str
    pickup: str
    drop: str
    vehicle: str | None
    assigned_s: float
    picked_s: float
    done_s: float


@dataclass(frozen=True, eq=False)
class SimResult:
    """The outcome of a run.

    Attributes
    ----------
    mission_time_s
        When the last task was done (fixed itineraries: the last arrival); ``nan`` when the
        run stopped first.
    zones
        The conflict zones of the plan each successful tick put in force
        (:class:`~traffic_opt.sim.zonelog.TickZones`, in time order; drawn by the animation).
    planned_peak_a_mps2, planned_peak_j_mps3
        Peak |a| and |j| of the plans the ticks put in force (over each plan's horizon, as
        the verifier measured them; ``nan`` when no tick planned a move).
    driven_peak_a_mps2, driven_peak_j_mps3
        Peak |a| and |j| the vehicles drove, at every step (physical vehicles: their own,
        exact; ideal ones: ``j`` as the change of ``a`` over a step).
    execution
        ``"physical"`` or ``"ideal"``.
    a_over_share, j_over_share
        Share of the vehicle-steps (vehicles in a plan) whose driven |a| (|j|) is over the
        limit: 0 for physical vehicles except emergency stops.
    mean_lag_s, max_lag_s
        Lag ``t − τ`` of the vehicles in a plan, over their steps.
    """

    n_agvs: int
    mission_time_s: float
    completed: bool
    tasks: tuple[TaskRecord, ...] = field(repr=False)  # (a repr of kB: one entry each)
    monitor: MonitorReport
    ticks: tuple[TickRecord, ...] = field(repr=False)
    positions: list = field(repr=False, default_factory=list)
    events: tuple = field(default=(), repr=False)
    dwell_times_s: tuple = field(default=(), repr=False)
    busiest_problem: object = field(default=None, repr=False)
    trace: list = field(repr=False, default_factory=list)
    zones: tuple = field(default=(), repr=False)
    planned_peak_a_mps2: float = math.nan
    planned_peak_j_mps3: float = math.nan
    driven_peak_a_mps2: float = math.nan
    driven_peak_j_mps3: float = math.nan
    execution: str = "physical"
    a_over_share: float = math.nan
    j_over_share: float = math.nan
    mean_lag_s: float = math.nan
    max_lag_s: float = math.nan

    @property
    def tick_times_s(self) -> np.ndarray:
        return np.array([r.total_s for r in self.ticks if r.n_vehicles])

    @property
    def failed_ticks(self) -> int:
        return sum(not r.ok for r in self.ticks)

    @property
    def within_limits_ticks(self) -> int:
        """Successful ticks whose plan is within every vehicle's a_max and j_max."""
        return sum(r.ok and r.n_vehicles > 0 and r.status != "limits_exceeded" for r in self.ticks)

    @property
    def vehicle_ticks(self) -> tuple[int, int]:
        """``(within, all)``: vehicle-ticks (a vehicle planned by a tick) whose plan is
        within that vehicle's a_max and j_max, and all of them (a failed tick's count as
        not within)."""
        n = sum(r.n_vehicles for r in self.ticks)
        over = sum(r.n_over_limits if r.ok else r.n_vehicles for r in self.ticks)
        return n - over, n

    @property
    def limits_exceeded_ticks(self) -> int:
        """Ticks whose plan exceeds a vehicle's a_max or j_max (status ``limits_exceeded``)."""
        return sum(r.ok and r.status == "limits_exceeded" for r in self.ticks)

    def summary(self) -> dict:
        """One ``missions.csv`` row (floats rounded to 6 decimals, see :func:`csv_number`)."""
        tt = self.tick_times_s
        return csv_row(
            {
                "n_agvs": self.n_agvs,
                "mission_time_s": self.mission_time_s,
                "collisions": len(self.monitor.collisions),
                "deadlocks": len(self.monitor.deadlocks),
                "median_tick_ms": 1e3 * float(np.median(tt)) if tt.size else float("nan"),
                "max_tick_ms": 1e3 * float(tt.max()) if tt.size else float("nan"),
                "tasks_done": sum(np.isfinite(k.done_s) for k in self.tasks),
                "failed_ticks": self.failed_ticks,
                "min_distance_m": self.monitor.min_distance_m,
                "limits_exceeded_ticks": self.limits_exceeded_ticks,
                "planned_peak_a_mps2": self.planned_peak_a_mps2,
                "planned_peak_j_mps3": self.planned_peak_j_mps3,
                "driven_peak_a_mps2": self.driven_peak_a_mps2,
                "driven_peak_j_mps3": self.driven_peak_j_mps3,
                "execution": self.execution,
                "a_over_share": self.a_over_share,
                "j_over_share": self.j_over_share,
                "mean_lag_s": self.mean_lag_s,
                "max_lag_s": self.max_lag_s,
                "within_limits_ticks": self.within_limits_ticks,
                "within_limits_vehicle_ticks": self.vehicle_ticks[0],
                "vehicle_ticks": self.vehicle_ticks[1],
                "p90_tick_ms": 1e3 * float(np.percentile(tt, 90)) if tt.size else float("nan"),
            }
        )

    def positions_frame(self):
        """The position log as a DataFrame: t, vehicle, x, y, v, a, j, lag_s (driven)."""
        import pandas as pd

        return pd.DataFrame(self.positions, columns=list(POSITION_COLUMNS))
