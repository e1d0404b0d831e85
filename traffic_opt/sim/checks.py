"""Checks of a simulation's parameters, made before it runs (bad input is a
:class:`~traffic_opt.errors.ProblemError` naming the parameter, never a run that silently
does something else)."""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ProblemError

if TYPE_CHECKING:
    from .tasks import MissionLayout

__all__ = ["check_braking", "check_config", "check_gate_spacing", "check_period"]


def check_config(config) -> None:
    """A :class:`~traffic_opt.sim.SimConfig`'s figures: a zero or negative step or horizon
    used to give an empty run that "completed"."""
    for name, strict in (("dt_s", True), ("t_max_s", True), ("coupling_gain_1ps", False),
                         ("abort_after_deadlock_s", False)):
        x = getattr(config, name)
        if not (isinstance(x, (int, float)) and math.isfinite(x)
                and (x > 0 if strict else x >= 0)):
            raise ProblemError(f"must be finite and {'>' if strict else '>='} 0, got {x!r}",
                               name)
    r = config.record_every_s
    if r is not None and not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
        raise ProblemError(f"must be None or finite and > 0, got {r!r}", "record_every_s")
    if not (isinstance(config.deadlock_ticks, int) and config.deadlock_ticks >= 1):
        raise ProblemError(f"must be an integer >= 1, got {config.deadlock_ticks!r}",
                           "deadlock_ticks")


def check_period(period_s: float, dt_s: float) -> None:
    """The TMS ticks every ``round(period / dt)`` steps: a period that is not a whole number
    of steps would silently become another one."""
    steps = period_s / dt_s
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
        raise ProblemError(f"the TMS period {period_s:g} s is not a whole number of "
                           f"simulation steps (dt_s = {dt_s:g} s)", "period_s")


def check_gate_spacing(layout: MissionLayout, n_agvs: int, radius_m: float) -> None:
    """Raise :class:`ProblemError` (field ``layout``) if two of the gates that ``n_agvs``
    vehicles use are closer than two footprints of radius ``radius_m``.

    Vehicles park at their homes and dwell at the loading gates: such gates would make
    every parked neighbour a collision (a warehouse with too many gates for its width).
    :class:`~traffic_opt.sim.Simulation` checks it; a caller can check it before building a
    TMS (which takes long on a large roadmap).
    """
    rm = layout.roadmap
    names = [*layout.homes[:n_agvs], *layout.loading_gates]
    xy = np.array([rm.position(g) for g in names], dtype=float)
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    if d[i, j] < 2 * radius_m:
        raise ProblemError(
            f"gates {names[i]} and {names[j]} are {d[i, j]:.2f} m apart, closer than two "
            f"footprints ({2 * radius_m:.2f} m): parked vehicles would collide; use a wider "
            "warehouse (more aisles) or fewer vehicles or loading gates", "layout")


def check_braking(tms, limits, gate_brake_mps2) -> None:
    """Warn when physical vehicles brake for their gates less than the TMS's commit rule
    assumes (:mod:`~traffic_opt.sim.simulation`, "Exclusive occupancy whatever the lag"):
    the rule may then order second a vehicle that can no longer stop before the zone, and
    exclusive occupancy is no longer guaranteed, only measured by the monitor."""
    a_tms, j_tms = tms.brake_mps2 or tms.a_max_mps2, tms.j_max_mps3
    if a_tms is None:
        warnings.warn("the TMS has no a_max_mps2, so its commit rule is off: exclusive zone "
                      "occupancy of physical vehicles is not guaranteed", stacklevel=3)
        return
    a_gate = gate_brake_mps2 or limits.a_max_mps2
    if a_gate < a_tms - 1e-12 or (j_tms is not None and limits.j_max_mps3 < j_tms - 1e-12):
        warnings.warn(f"the vehicles brake for their gates at {a_gate:g} m/s² and "
                      f"{limits.j_max_mps3:g} m/s³, less than the TMS's commit rule assumes "
                      f"({a_tms:g} m/s², {j_tms} m/s³): exclusive zone occupancy is not "
                      "guaranteed", stacklevel=3)
