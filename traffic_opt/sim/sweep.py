"""Fleet-sizing sweeps: one pallet mission per (pipeline, fleet size, seed), serially or on Dask.

A :class:`MissionCase` says everything a mission needs (layout, tasks, disturbances, the
TMS's pipeline, the execution), so that a worker process can rebuild and run it alone:
:func:`run_mission` is a plain function of its case. :func:`run_missions` runs a list of
cases in this process (the default), on a ``dask.distributed.LocalCluster`` it starts
(``workers``), or on an existing cluster (``scheduler``), the way ``benchmarks.scaling``
does, and returns the results in the order of the cases whatever the order they finish in.
Every mission is seeded, so a case gives the same result wherever it runs.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["MissionCase", "run_mission", "run_missions"]


@dataclass(frozen=True)
class MissionCase:
    """One pallet mission of a sweep.

    Parameters
    ----------
    n_agvs, seed
        Fleet size and the seed of the tasks and disturbances.
    pipeline
        A label for the ``pipeline`` column (e.g. ``"default"``, ``"drivable"``).
    n_homes, n_aisles, n_loading_gates, pallets
        The layout (``mission_layout(n_homes, ...)``: the largest fleet's, so that every size
        shares it) and the number of pallet tasks.
    formulation, smoother, drivable
        The TMS: ``TMS(pipeline="drivable" if drivable else "paper", formulation=...,
        smoother=...)``.
    period_s, footprint_radius_m
        The TMS's period and footprint.
    disturbances_per_min, t_max_s, ideal
        Disturbance rate per vehicle and minute (0: none), time limit, ideal execution.
    """

    n_agvs: int
    seed: int = 0
    pipeline: str = ""
    n_homes: int | None = None
    n_aisles: int = 10
    n_loading_gates: int = 4
    pallets: int = 10
    formulation: str = "lp"
    smoother: str = "paper"
    drivable: bool = False
    period_s: float = 1.0
    footprint_radius_m: float = 0.6
    disturbances_per_min: float = 0.0
    t_max_s: float = 3600.0
    ideal: bool = False
    record_every_s: float | None = 0.5


def build_mission(case: MissionCase, *, progress: bool = False):
    """The :class:`~traffic_opt.sim.Simulation` of a case (and its layout)."""
    from ..tms import TMS
    from .disturbances import random_disturbances
    from .simulation import SimConfig, Simulation
    from .tasks import make_tasks, mission_layout

    layout = mission_layout(
        case.n_homes or case.n_agvs, n_aisles=case.n_aisles, n_loading_gates=case.n_loading_gates
    )
    tasks = make_tasks(layout, case.pallets, seed=case.seed)
    ids = [f"agv{k}" for k in range(case.n_agvs)]
    dist = (
        random_disturbances(
            ids, case.t_max_s, seed=case.seed, rate_per_min=case.disturbances_per_min
        )
        if case.disturbances_per_min > 0
        else None
    )
    common = {"period_s": case.period_s, "footprint_radius_m": case.footprint_radius_m}
    tms = TMS(
        layout.roadmap,
        pipeline="drivable" if case.drivable else "paper",
        formulation=case.formulation,
        smoother=case.smoother,
        **common,
    )
    config = SimConfig(t_max_s=case.t_max_s, ideal=case.ideal, record_every_s=case.record_every_s)
    sim = Simulation(
        layout, tasks, case.n_agvs, tms=tms, disturbances=dist, config=config, progress=progress
    )
    return sim, layout


def run_mission(case: MissionCase, progress: bool = False):
    """Run one case; returns its :class:`~traffic_opt.sim.SimResult`."""
    sim, _ = build_mission(case, progress=progress)
    return sim.run()


def run_missions(
    cases: Sequence[MissionCase],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = False,
) -> list:
    """Results of ``cases`` in their order: serially, or on Dask (``workers`` processes of a
    new ``LocalCluster``, one thread each, or the cluster at ``scheduler``)."""
    if not workers and not scheduler:
        return [run_mission(c, progress=progress) for c in cases]
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        # worker processes import this package as the parent does
        root = str(Path(__file__).resolve().parents[2])
        path = os.environ.get("PYTHONPATH", "")
        if root not in path.split(os.pathsep):
            os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (root, path) if p)
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
    try:
        futures = [client.submit(run_mission, c, pure=False) for c in cases]
        return client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def mission_figure(rows: Sequence[dict], title: str = ""):
    """Mission time against fleet size: per pipeline the mean over seeds (incomplete runs
    left out) with the spread (min to max) shaded; ideal execution dashed.

    ``rows`` are ``missions.csv`` rows (``n_agvs``, ``mission_time_s``, and optionally
    ``pipeline``, ``execution``).
    """
    import math

    import numpy as np
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.5, 3.8), layout="constrained")
    ax = fig.subplots()
    groups: dict = {}
    for r in rows:
        key = (r.get("pipeline", ""), r.get("execution", "physical"))
        groups.setdefault(key, {}).setdefault(int(r["n_agvs"]), []).append(
            float(r["mission_time_s"])
        )
    for (name, execution), by_n in groups.items():
        n = np.array(sorted(by_n))
        times = [np.array([t for t in by_n[k] if math.isfinite(t)]) for k in n]
        ok = np.array([t.size > 0 for t in times])
        mean = np.array([t.mean() if t.size else np.nan for t in times])
        lo = np.array([t.min() if t.size else np.nan for t in times])
        hi = np.array([t.max() if t.size else np.nan for t in times])
        style = "--" if execution == "ideal" else "-"
        label = f"{name} ({execution})" if name else execution
        (line,) = ax.plot(n[ok], mean[ok], style, marker="o", label=label)
        if any(t.size > 1 for t in times):
            ax.fill_between(n[ok], lo[ok], hi[ok], color=line.get_color(), alpha=0.2)
        if not ok.all():
            ax.plot(n[~ok], np.zeros((~ok).sum()), "x", color=line.get_color())
    ax.set_xlabel("number of AGVs")
    ax.set_ylabel("total mission time [s]")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    return fig
