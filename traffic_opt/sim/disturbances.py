"""Seeded disturbances: vehicles whose real progress lags behind their plan for a while.

A :class:`Disturbance` scales a vehicle's *plan clock rate* ``ρ ∈ [0, 1]`` (a human walking by:
``factor`` 0.3 means the vehicle advances along its plan at 30 % of the planned pace;
``factor`` 0 is a stop). The change is ramped in and out over ``ramp_s`` with a C¹ smoothstep,
so that speed stays continuous and acceleration bounded. Since ``ρ ≤ 1``, a disturbed vehicle
is only ever *behind* its plan, never ahead of it: this is what the TMS's safety argument
rests on (see :mod:`traffic_opt.sim.simulation`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ProblemError

__all__ = ["Disturbance", "Disturbances", "random_disturbances"]


@dataclass(frozen=True)
class Disturbance:
    """One event: ``vehicle`` runs at ``factor`` × its planned pace on ``[start, start + dur]``."""

    vehicle: str
    start_s: float
    duration_s: float
    factor: float = 0.0
    ramp_s: float = 1.0

    def __post_init__(self):
        if not (0.0 <= self.factor <= 1.0):
            raise ProblemError(f"must be in [0, 1], got {self.factor}", "factor")
        if not (self.duration_s > 0 and self.ramp_s > 0 and math.isfinite(self.start_s)):
            raise ProblemError("duration and ramp must be > 0 and start finite", "duration_s")

    @property
    def kind(self) -> str:
        return "stop" if self.factor == 0.0 else "slowdown"


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class Disturbances:
    """A fixed list of events; :meth:`rate` gives every vehicle's free clock rate at ``t``."""

    events: tuple[Disturbance, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "events", tuple(sorted(self.events, key=lambda e: e.start_s)))

    def rate(self, ids: Sequence[str], t_s: float) -> np.ndarray:
        """Free plan-clock rate ``ρ`` of each vehicle at time ``t_s`` (1 when undisturbed)."""
        out = np.ones(len(ids))
        if not self.events:
            return out
        index = {v: i for i, v in enumerate(ids)}
        for e in self.events:
            if e.start_s > t_s:
                break
            i = index.get(e.vehicle)
            if i is None or t_s > e.start_s + e.duration_s + e.ramp_s:
                continue
            w = min(_smoothstep((t_s - e.start_s) / e.ramp_s),
                    1.0 - _smoothstep((t_s - e.start_s - e.duration_s) / e.ramp_s))
            out[i] = min(out[i], 1.0 - (1.0 - e.factor) * w)
        return out

    def __len__(self) -> int:
        return len(self.events)


def random_disturbances(ids: Sequence[str], horizon_s: float, seed: int = 0, *,
                        rate_per_min: float = 0.5, stop_share: float = 0.3,
                        duration_s: tuple[float, float] = (3.0, 10.0),
                        factor: tuple[float, float] = (0.2, 0.6),
                        ramp_s: float = 1.0) -> Disturbances:
    """Poisson events per vehicle (``rate_per_min`` on average), seeded.

    Each event is a stop with probability ``stop_share``, else a slow-down with a factor drawn
    uniformly from ``factor``; durations are uniform on ``duration_s``.
    """
    rng = np.random.default_rng(seed)
    events = []
    for vid in ids:
        t = 0.0
        while True:
            t += rng.exponential(60.0 / rate_per_min) if rate_per_min > 0 else math.inf
            if t >= horizon_s:
                break
            stop = rng.random() < stop_share
            events.append(Disturbance(vid, float(t), float(rng.uniform(*duration_s)),
                                      0.0 if stop else float(rng.uniform(*factor)), ramp_s))
    return Disturbances(tuple(events))
