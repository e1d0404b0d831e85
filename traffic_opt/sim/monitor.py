"""The safety monitor: plain geometry from the vehicles' actual positions, independent of the TMS.

At every simulation step it computes the minimum footprint distance over all pairs of vehicles
(``|c_a − c_b| − 2 r``, discs of radius ``r``) and records every *contact episode* (a pair whose
footprints overlap, from the first step to the last) as a :class:`Collision`. At every tick it
checks progress: when tasks are pending and no vehicle moved more than ``progress_m`` over the
last ``deadlock_ticks`` ticks, it records a :class:`Deadlock` naming the vehicles with work.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Collision", "Deadlock", "MonitorReport", "SafetyMonitor"]


@dataclass(frozen=True)
class Collision:
    """Footprints of ``vehicles`` overlapped on ``[t_start_s, t_end_s]`` (min distance < 0)."""

    vehicles: tuple[str, str]
    t_start_s: float
    t_end_s: float
    min_distance_m: float


@dataclass(frozen=True)
class Deadlock:
    """No progress for the monitor's window, ending at ``t_s``, with ``vehicles`` busy."""

    t_s: float
    vehicles: tuple[str, ...]


@dataclass(frozen=True)
class MonitorReport:
    collisions: tuple[Collision, ...]
    deadlocks: tuple[Deadlock, ...]
    min_distance_m: float
    min_pair: tuple[str, str] | None
    min_time_s: float
    n_steps: int

    @property
    def ok(self) -> bool:
        return not self.collisions and not self.deadlocks


class SafetyMonitor:
    """Watches a fleet; call :meth:`step` every simulation step and :meth:`tick` every tick.

    Parameters
    ----------
    footprint_radius_m
        Vehicle disc radius.
    deadlock_ticks
        Window (in ticks) of the no-progress test.
    progress_m
        Total movement of all vehicles over the window below which there is no progress.
    tolerance_m
        Distances below ``-tolerance_m`` count as collisions.
    """

    def __init__(self, footprint_radius_m: float = 0.6, *, deadlock_ticks: int = 30,
                 progress_m: float = 0.01, tolerance_m: float = 1e-6):
        self.radius = float(footprint_radius_m)
        self.deadlock_ticks = int(deadlock_ticks)
        self.progress_m = float(progress_m)
        self.tolerance_m = float(tolerance_m)
        self._open: dict[tuple[str, str], list] = {}
        self._collisions: list[Collision] = []
        self._deadlocks: list[Deadlock] = []
        self._window: deque = deque(maxlen=self.deadlock_ticks)
        self._in_deadlock = False
        self.min_distance_m = np.inf
        self.min_pair: tuple[str, str] | None = None
        self.min_time_s = np.nan
        self.n_steps = 0

    def step(self, t_s: float, ids: Sequence[str], xy_m: np.ndarray) -> float:
        """Check one instant; returns its minimum footprint distance."""
        self.n_steps += 1
        n = len(ids)
        if n < 2:
            return np.inf
        a, b = np.triu_indices(n, 1)
        d = np.hypot(*(xy_m[a] - xy_m[b]).T) - 2 * self.radius
        k = int(np.argmin(d))
        if d[k] < self.min_distance_m:
            self.min_distance_m = float(d[k])
            self.min_pair = (ids[a[k]], ids[b[k]])
            self.min_time_s = float(t_s)
        hit = set()
        for m in np.flatnonzero(d < -self.tolerance_m):
            pair = (ids[a[m]], ids[b[m]])
            hit.add(pair)
            ep = self._open.get(pair)
            if ep is None:
                self._open[pair] = [t_s, t_s, float(d[m])]
            else:
                ep[1] = t_s
                ep[2] = min(ep[2], float(d[m]))
        for pair in [p for p in self._open if p not in hit]:
            t0, t1, dm = self._open.pop(pair)
            self._collisions.append(Collision(pair, t0, t1, dm))
        return float(d[k])

    def tick(self, t_s: float, moved_m: float, pending: bool, busy: Sequence[str]) -> bool:
        """Record the movement since the last tick; True when a deadlock is (still) on."""
        self._window.append(float(moved_m))
        full = len(self._window) == self.deadlock_ticks
        stuck = pending and full and sum(self._window) < self.progress_m
        if stuck and not self._in_deadlock:
            self._deadlocks.append(Deadlock(float(t_s), tuple(busy)))
        self._in_deadlock = stuck
        return stuck

    def report(self) -> MonitorReport:
        cols = list(self._collisions) + [Collision(p, e[0], e[1], e[2])
                                         for p, e in self._open.items()]
        return MonitorReport(tuple(sorted(cols, key=lambda c: c.t_start_s)),
                             tuple(self._deadlocks), float(self.min_distance_m), self.min_pair,
                             self.min_time_s, self.n_steps)
