"""A fake ``time.perf_counter`` that every spline QP solve advances: a slow machine."""

from __future__ import annotations

import types

from traffic_opt.smoothing import spline, spline_budget, spline_qp


def slow_solves(monkeypatch, step_s: float, *modules) -> list:
    """Make every ``solve_qp`` call advance the clock of ``spline``, ``spline_budget`` (which
    reads it to cut a solve) and ``modules`` by ``step_s``; returns the clock, ``[t]``."""
    real = spline_qp.solve_qp
    clock = [0.0]

    def slow(*args, **kw):
        clock[0] += step_s
        return real(*args, **kw)

    fake = types.SimpleNamespace(perf_counter=lambda: clock[0])
    monkeypatch.setattr(spline_qp, "solve_qp", slow)
    for module in (spline, spline_budget, *modules):
        monkeypatch.setattr(module, "time", fake)
    return clock
