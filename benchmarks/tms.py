"""``python -m benchmarks.tms``: TMS tick times in closed loop on the paper's 30-AGV jam.

The paper's scalability run (§V-1): one vehicle per aisle of a 30-aisle warehouse, each to a
distinct endpoint (:func:`traffic_opt.geometry.warehouse_jam`), re-planned every second; the
paper reports about 100 ms per tick (Step 1 + Step 2). Here the vehicles drive their plans
in the simulation (so every tick starts from mid-segment states) and every tick's wall-clock
time is recorded: zones (only when itineraries change), problem build, Step 1, Step 2 and
verification (``traffic_opt.plan``), all included. Medians over the ticks of the run (the
first tick, which computes the zones, is reported separately). Target (issue 7): median
under 20 ms with ``lp`` + ``paper``.

With ``lp`` in the list a ``lp drivable`` run follows: the kinematic rows, the ``spline``
smoother and ``TMS(continuation=True)`` (``TMS.drivable``: the previous plan kept feasible and
preferred), the
closed loop whose plans stay within a_max and j_max; its ``optimal`` column counts the ticks
whose plan the verifier found within the limits (the others are ``limits_exceeded``).
``--pipeline paper`` runs only the paper's pair, ``--pipeline drivable`` only ``lp drivable``
(``TMS(pipeline="drivable")``); the default, both, ends with the ratios of the drivable
tick's median and p90 to the paper pair's (``lp``) in the same run (issue 21's target:
at most 1.25×), in wall-clock time and in the process's CPU time per tick (less sensitive
to other load on a shared machine).

``--agvs 30,100`` runs the jam at each fleet size in turn (the jam at N AGVs uses N aisles),
each preceded by its first tick's zone counts: zones per place, their occupancies and the
pairs they stand for, against the pairwise zone table of the same itineraries (issue 17's
target: a median tick under 250 ms at 100 AGVs). ``--t-max`` bounds each run's simulated
time (the 100-AGV jam's physical vehicles take about 1 s of wall-clock per simulated 0.1 s).

``--disturbances RATE`` adds seeded stops and slow-downs to the jam (``random_disturbances``,
seed 0). A disturbance is an emergency: the vehicle may brake at up to a_brake = 2.5 m/s²
(with ``--ideal``, a stop ramps the plan clock from 1 to 0 over 1 s: up to 2.25 m/s² at
1.5 m/s), so ticks that plan from such a state cannot all be within the limits.

The vehicles are physical (:class:`traffic_opt.sim.PhysicalVehicle`): they drive within
a_max = 1 m/s² and j_max = 2 m/s³ and lag behind a plan that asks for more; ``--ideal``
executes every plan exactly, as the paper's simulation does.

``--mission N`` runs a pallet mission instead (the Fig. 5 setting: ``N`` AGVs, 10 pallets,
``--seeds`` (default 0), ``--disturbances`` (default none)), once per pipeline (the paper's
pair and the drivable one, or ``--pipeline``'s), and prints per run: mission time, mean and
max lag (``t − τ``, s), the peak |a| and |j| the vehicles drove (every 0.1 s step) and the
share of vehicle-steps over a_max and j_max, the ticks (within the limits, failed), their
median, p90 and longest times, and the vehicle-ticks (a vehicle in a tick's plan) whose
plan is within that vehicle's limits. Itineraries there have several legs joined by dwells,
and every new assignment starts a new itinerary that has no continuation yet.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from traffic_opt.geometry import warehouse_jam
from traffic_opt.sim import SimConfig, Simulation, random_disturbances
from traffic_opt.tms import TMS, Itinerary

from ._timing import machine


def run(formulation: str, smoother: str, n_agvs: int, t_max_s: float, plane_check=True,
        drivable=False, disturbances: float = 0.0, ideal: bool = False,
        cpu_s: list | None = None):
    """One closed-loop jam; ``cpu_s`` (if given) gets the CPU time of every tick that
    planned a vehicle (``time.process_time``)."""
    sc = warehouse_jam(n_agvs)
    its = {vid: Itinerary((p,)) for vid, p in zip(sc.ids, sc.paths)}
    if drivable:
        tms = TMS(sc.roadmap, pipeline="drivable", plane_check=plane_check)
    else:
        tms = TMS(sc.roadmap, formulation=formulation, smoother=smoother,
                  plane_check=plane_check,
                  formulation_options={"time_limit_s": 5.0} if formulation != "lp" else None)
    dist = random_disturbances(sc.ids, t_max_s, seed=0, rate_per_min=disturbances) \
        if disturbances > 0 else None
    if cpu_s is not None:
        wall_tick = tms.tick

        def tick(*args, **kwargs):
            c0 = time.process_time()
            rec = wall_tick(*args, **kwargs)
            if rec.n_vehicles:
                cpu_s.append(time.process_time() - c0)
            return rec

        tms.tick = tick
    res = Simulation.from_itineraries(sc.roadmap, its, tms=tms, disturbances=dist,
                                      config=SimConfig(t_max_s=t_max_s, record_every_s=None,
                                                       ideal=ideal)).run()
    ticks = [r for r in res.ticks if r.n_vehicles]
    return res, ticks


def mission(n_agvs: int, pallets: int = 10, seed: int = 0, ideal: bool = False,
            gate_brake_mps2: float | None = None, pipelines=("paper", "drivable"),
            disturbances: float = 0.0) -> None:
    """The paper and the drivable TMS on one pallet mission, physical vehicles (or
    ``ideal``: every plan executed exactly), their zone gates braking at
    ``gate_brake_mps2`` (``None``: a_max); ``disturbances`` per vehicle and minute
    (``random_disturbances`` with the mission's seed)."""
    from traffic_opt.sim import make_tasks, mission_layout

    layout = mission_layout(n_agvs, n_aisles=10, n_loading_gates=4)
    tasks = make_tasks(layout, pallets, seed=seed)
    execution = "ideal execution" if ideal else "physical vehicles"
    gates = "" if ideal else f", gate braking {gate_brake_mps2 or 'a_max'}"
    noise = f"disturbances {disturbances:g} per vehicle and minute" if disturbances else \
        "no disturbances"
    print(f"pallet mission: {n_agvs} AGVs, {pallets} pallets, seed {seed}, {noise}, "
          f"{execution}{gates}")
    print(MISSION_HEADER)
    ids = [f"agv{k}" for k in range(n_agvs)]
    for name in pipelines:
        dist = random_disturbances(ids, 3600.0, seed=seed, rate_per_min=disturbances) \
            if disturbances > 0 else None
        res = Simulation(layout, tasks, n_agvs, tms=TMS(layout.roadmap, pipeline=name),
                         disturbances=dist,
                         config=SimConfig(t_max_s=3600.0, record_every_s=None, ideal=ideal,
                                          gate_brake_mps2=gate_brake_mps2)).run()
        print(mission_line(name, res))


MISSION_HEADER = (f"{'TMS':9} {'execution':9} {'mission s':>9} {'lag mean':>8} {'lag max':>7} "
                  f"{'peak |a|':>8} {'peak |j|':>8} {'>a_max':>7} {'>j_max':>7} {'ticks':>5} "
                  f"{'within':>6} {'failed':>6} {'median ms':>9} {'p90 ms':>7} "
                  f"{'max ms':>7} {'collisions':>10} {'vehicle-ticks within':>20}")


def mission_line(name: str, res) -> str:
    """One row of the mission table (driven peaks and shares, lag in s, tick times in ms)."""
    s = res.summary()
    within, n = res.vehicle_ticks
    share = 100 * within / n if n else float("nan")
    return (f"{name:9} {res.execution:9} {res.mission_time_s:9.1f} {s['mean_lag_s']:8.3f} "
            f"{s['max_lag_s']:7.2f} {s['driven_peak_a_mps2']:8.2f} {s['driven_peak_j_mps3']:8.2f}"
            f" {100 * s['a_over_share']:6.1f}% {100 * s['j_over_share']:6.1f}% "
            f"{len(res.tick_times_s):5d} {s['within_limits_ticks']:6d} {res.failed_ticks:6d} "
            f"{s['median_tick_ms']:9.2f} {s['p90_tick_ms']:7.2f} {s['max_tick_ms']:7.1f} "
            f"{len(res.monitor.collisions):10d} {within:>11d}/{n:<5d} {share:5.1f}%")


def zone_counts(n_agvs: int) -> str:
    """The zones of the jam's first tick (all vehicles at their starts): places, their
    (vehicle, zone) occupancies and the pairs they stand for, and the pairwise zones."""
    from traffic_opt.tms import VehicleState, zone_table

    sc = warehouse_jam(n_agvs)
    its = [Itinerary((p,)) for p in sc.paths]
    tms = TMS(sc.roadmap)
    t0 = time.perf_counter()
    p = tms.horizon(0.0, [VehicleState(v, it, 0.0) for v, it in zip(sc.ids, its)]).problem
    t_place = time.perf_counter() - t0
    t0 = time.perf_counter()
    pairwise = len(zone_table(its, sc.roadmap, tms.proximity, follow_tile_m=tms.follow_tile_m))
    t_pair = time.perf_counter() - t0
    return (f"first tick: {p.n_zones} zones per place, {p.n_occupancies} occupancies, "
            f"{p.n_conflicts} pairs (zones + rebuild {t_place:.2f} s); pairwise zone table: "
            f"{pairwise} zones ({t_pair:.2f} s)")


def _without_agvs(argv) -> list:
    """The command line without its ``--agvs``."""
    import sys

    argv = list(sys.argv[1:] if argv is None else argv)
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--agvs":
            skip = True
        elif not a.startswith("--agvs="):
            out.append(a)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agvs", default="30",
                    help="fleet size(s) of the jam, comma-separated (e.g. 30,100; the jam at N "
                         "AGVs uses N aisles); each runs in turn, with its zone counts")
    ap.add_argument("--formulations", default="lp,milp,nlp,qp")
    ap.add_argument("--smoother", default="paper")
    ap.add_argument("--t-max", type=float, default=None,
                    help="simulated seconds per run (default: lp to the end, others 10 s)")
    ap.add_argument("--disturbances", type=float, default=0.0, metavar="RATE",
                    help="seeded stops/slow-downs per vehicle and minute "
                         "(random_disturbances; the jam: seed 0; default 0: none)")
    ap.add_argument("--mission", type=int, default=None, metavar="N",
                    help="a pallet mission with N AGVs instead of the jam (both pipelines, "
                         "or --pipeline's)")
    ap.add_argument("--seeds", default="0", metavar="S,S,...",
                    help="--mission: the missions' seeds (tasks and disturbances; default 0)")
    ap.add_argument("--ideal", action="store_true",
                    help="execute every plan exactly (the paper's simulation); default: "
                         "physical vehicles within a_max/j_max")
    ap.add_argument("--gate-brake", type=float, default=None, metavar="A",
                    help="--mission, physical: the deceleration the vehicles keep for their "
                         "zone gates, in [a_max, a_brake] (default a_max)")
    ap.add_argument("--pipeline", choices=("both", "paper", "drivable"), default="both",
                    help="the paper's pair (lp + paper), the drivable pipeline, or both (on "
                         "the jam with their tick-time ratios; default)")
    args = ap.parse_args(argv)
    print(machine())
    if args.mission is not None:
        pipelines = ("paper", "drivable") if args.pipeline == "both" else (args.pipeline,)
        for seed in (int(x) for x in args.seeds.split(",")):
            mission(args.mission, seed=seed, ideal=args.ideal,
                    gate_brake_mps2=args.gate_brake, pipelines=pipelines,
                    disturbances=args.disturbances)
        return
    sizes = [int(x) for x in str(args.agvs).split(",") if x.strip()]
    if args.mission is None and len(sizes) > 1:
        for n in sizes:
            main([*_without_agvs(argv), "--agvs", str(n)])
        return
    args.agvs = sizes[0]
    print(f"closed loop on warehouse_jam({args.agvs}), smoother {args.smoother!r}, period 1 s, "
          f"disturbances {args.disturbances:g} per vehicle and minute, "
          f"{'ideal execution' if args.ideal else 'physical vehicles'}")
    print(zone_counts(args.agvs))
    print(f"{'formulation':17} {'ticks':>5} {'first ms':>9} {'median ms':>9} {'p90 ms':>8} "
          f"{'max ms':>8} {'zones':>6} {'build':>6} {'solve+v':>7} {'smooth':>6} {'failed':>6} "
          f"{'mission s':>9} {'collisions':>10} {'optimal':>7} {'lag mean':>8} {'lag max':>7} "
          f"{'peak |a|':>8} {'>a_max':>7}")
    runs = [(f, True, False) for f in args.formulations.split(",")]
    if "lp" in args.formulations.split(","):
        runs[1:1] = [("lp", False, False), ("lp", True, True)]
    if args.pipeline == "drivable":
        runs = [("lp", True, True)]
    elif args.pipeline == "paper":
        runs = [r for r in runs if not r[2]]
    ratio = {}
    for f, plane, drivable in runs:
        t_max = args.t_max if args.t_max is not None else (3600.0 if f == "lp" else 10.0)
        cpu_s = []
        res, ticks = run(f, args.smoother, args.agvs, t_max, plane, drivable,
                         args.disturbances, args.ideal, cpu_s)
        rest = ticks[1:] or ticks
        name = "lp drivable" if drivable else (f if plane else f"{f} (no plane)")
        tot = np.array([r.total_s for r in rest]) * 1e3
        if f == "lp" and plane:
            cpu = np.array(cpu_s[1:] or cpu_s) * 1e3
            ratio[drivable] = (np.median(tot), np.percentile(tot, 90), np.median(cpu),
                               np.percentile(cpu, 90))
        med = {k: 1e3 * statistics.median(getattr(r, k) for r in rest)
               for k in ("zones_s", "build_s", "solve_s", "smooth_s")}
        print(f"{name:17} {len(ticks):5d} {1e3 * ticks[0].total_s:9.1f} {np.median(tot):9.2f} "
              f"{np.percentile(tot, 90):8.2f} {tot.max():8.1f} {med['zones_s']:6.2f} "
              f"{med['build_s']:6.2f} {med['solve_s']:7.2f} {med['smooth_s']:6.2f} "
              f"{res.failed_ticks:6d} {res.mission_time_s:9.1f} "
              f"{len(res.monitor.collisions):10d} "
              f"{sum(r.status == 'optimal' for r in ticks):7d} {res.mean_lag_s:8.3f} "
              f"{res.max_lag_s:7.2f} {res.driven_peak_a_mps2:8.2f} "
              f"{100 * res.a_over_share:6.1f}%")
        if f == "lp" and plane:  # less sensitive to other load on a shared machine
            print(f"{'':17} CPU time per tick: median {np.median(cpu):.1f} ms, p90 "
                  f"{np.percentile(cpu, 90):.1f} ms")
    if len(ratio) == 2:
        (m1, p1, c1, q1), (m0, p0, c0, q0) = ratio[True], ratio[False]
        print(f"drivable / paper pair, same run: median {m1 / m0:.2f}x, p90 {p1 / p0:.2f}x "
              f"wall-clock; CPU time per tick: median {c1:.1f} / {c0:.1f} ms = "
              f"{c1 / c0:.2f}x, p90 {q1:.1f} / {q0:.1f} ms = {q1 / q0:.2f}x (issue 21 "
              "target: <= 1.25x)")
    print("columns zones/build/solve+v/smooth: medians in ms; solve+v is Step 1 plus the "
          "verifier's checks of schedule and plan (the plane distance check included)")
    print("'no plane': TMS(plane_check=False), the verifier's continuous-time footprint "
          "distance check left out (zone checks kept)")
    print("'lp drivable': kinematic rows + spline + TMS(continuation=True); 'optimal': ticks "
          "whose plan is within a_max and j_max")
    print("target: lp + paper median tick < 20 ms at 30 AGVs (issue 7; the paper: ~100 ms); "
          "< 250 ms at 100 AGVs (issue 17)")


if __name__ == "__main__":
    main()
