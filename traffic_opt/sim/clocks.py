"""The plan clocks under the local controllers' zone-sequencing limits, the zone gates of
the physical vehicles (see :mod:`traffic_opt.sim.simulation` for the argument), and a
roadmap helper of the loop."""

from __future__ import annotations

import numpy as np

from ..tms import GATE_MARGIN_M

__all__ = ["advance_clocks", "gates_of", "place_of"]


def place_of(roadmap, node: str) -> str:
    """The named location (gate, home, ...) a node belongs to, else the node itself."""
    for name, nodes in roadmap.locations.items():
        if node in nodes:
            return name
    return node


def advance_clocks(tau, free, dt, prec, exit_first, entry_second, gain):
    """One step of the plan clocks ``tau`` with free rates ``free`` under the zone-sequencing
    rows ``prec`` (first, second) with plan times ``exit_first`` and ``entry_second``: the
    smooth approach of gain ``gain`` and the hard limit, by relaxation sweeps."""
    if prec.size == 0:
        return tau + free * dt
    f, g = prec[:, 0], prec[:, 1]
    gap = entry_second - exit_first
    on = tau[f] < exit_first  # a has not left the zone yet
    f, g, gap = f[on], g[on], gap[on]
    if f.size == 0:
        return tau + free * dt
    rho = free.copy()
    margin = tau[f] + gap - tau[g]
    for _ in range(tau.size):
        lim = np.maximum(0.0, rho[f] + gain * margin)
        new = rho.copy()
        np.minimum.at(new, g, lim)
        if np.array_equal(new, rho):
            break
        rho = new
    out = tau + rho * dt
    for _ in range(tau.size):
        new = out.copy()
        np.minimum.at(new, g, out[f] + gap)
        if np.array_equal(new, out):
            break
        out = new
    return np.maximum(out, tau)


def gates_of(active) -> tuple:
    """The active plan's gates: per zone-sequencing row (two consecutive occupancies of
    different vehicles in a zone's crossing sequence) the first vehicle, the first's exit
    time ``X_a`` and the second's gate, :data:`~traffic_opt.tms.GATE_MARGIN_M` before its
    entry ``s0_b + s_b(E_b)``, with the rows grouped by the second vehicle: those of plan
    vehicle ``i`` are ``offsets[i]:offsets[i + 1]`` (so that each step slices them instead of
    masking every row once per vehicle). Each vehicle's trajectory is evaluated once, at
    all its entries."""
    n = 0 if active is None else len(active.ids)
    if active is None or active.precedence.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0), np.zeros(0), np.zeros(n + 1, dtype=int)
    order = np.argsort(active.precedence[:, 1], kind="stable")
    first, second = active.precedence[order, 0], active.precedence[order, 1]
    entry = np.asarray(active.entry_second_s)[order]
    offsets = np.searchsorted(second, np.arange(n + 1))
    trajs = active.plan.trajectories
    where = np.empty(entry.size)
    for g in np.flatnonzero(np.diff(offsets)).tolist():
        lo, hi = offsets[g], offsets[g + 1]
        where[lo:hi] = active.s0_m[g] + np.asarray(trajs[g](entry[lo:hi]), dtype=float)
    return first, np.asarray(active.exit_first_s)[order], where - GATE_MARGIN_M, offsets
