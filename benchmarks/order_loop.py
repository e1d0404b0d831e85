"""``python -m benchmarks.order_loop``: the crossing-order search in closed loop, per tick.

A diagnosis of the 30-AGV jam (``warehouse_jam``) and pallet missions driven by the default
TMS with and without the order improvement (``order_budget_s`` ``"auto"`` / ``0``), with
physical or ideal execution (``--execution``), for the hysteresis values ``--holds``
(``TMS(order_hold_s=)``) and the jam's ``--shift``. Per run it prints the mission time, the
last vehicle's first step at its goal (``last_reached_s``: also when the run ends without a
mission time), the mean arrival, the tick times, the stops and standing time from the
simulation's trace, and sums of the per-tick figures: the *order churn* (zones known to the
previous plan whose crossing sequence changed), the flips back to the order of two changes
before, flips that make a vehicle yield a zone it can no longer stop before
(``v² / 2 a_max`` beyond its entry), what the order search returned and the travel time it
claimed to gain against the carried-over order, the vehicles' lag behind the previous plan
(planned minus driven position; ``t − τ``), and the arrivals each tick's plan promises (last
and mean). ``--csv`` writes the per-tick rows.

All times are wall times on a shared 2-core machine: tick times are inflated by the load.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
import time

import numpy as np

from traffic_opt.tms import TMS


class RecordingTMS(TMS):
    """The TMS, recording per tick what :func:`run` reports (nothing it plans changes)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.rows: list[dict] = []
        self.history: dict = {}  # zone key -> the crossing sequences it has had, in turn

    def tick(self, t_s, states):
        prev = self.active
        lag_m = []
        if prev is not None:
            for st in states:
                if st.id in prev.ids:
                    i = prev.index(st.id)
                    planned = float(prev.position_m(i, t_s))  # plan time is absolute
                    lag_m.append(planned - st.s_m)
        rec = super().tick(t_s, states)
        cur = self.active
        row = dict(
            t_s=t_s,
            ok=rec.ok,
            n=rec.n_vehicles,
            zones=rec.n_conflicts,
            tick_ms=1e3 * rec.total_s,
            lag_mean_m=float(np.mean(lag_m)) if lag_m else 0.0,
            lag_max_m=float(np.max(lag_m)) if lag_m else 0.0,
            churn=0,
            common=0,
            returned="",
            changes=0,
            flip_backs=0,
            unstoppable=0,
            gain_s=np.nan,
            planned_last_s=np.nan,
            planned_mean_s=np.nan,
        )
        if rec.ok and cur is not None and cur is not prev:
            if prev is not None:
                common = [k for k in cur.order if k in prev.order]
                row["common"] = len(common)
                flips = [k for k in common if cur.order[k] != prev.order[k]]
                row["churn"] = len(flips)
                row["flip_backs"] = sum(
                    len(self.history.get(k, ())) >= 2 and self.history[k][-2] == cur.order[k]
                    for k in flips
                )
                row["unstoppable"] = _unstoppable(cur, flips, self.a_max_mps2 or 1.0)
            for k, v in cur.order.items():
                h = self.history.setdefault(k, [])
                if not h or h[-1] != v:
                    h.append(v)
            extra = cur.plan.schedule.extra
            row["returned"] = extra.get("order_returned", "")
            row["changes"] = int(extra.get("order_changes", 0))
            start = extra.get("order_start_bounds_s", {}).get("warm_start", np.nan)
            row["gain_s"] = start - extra.get("order_relaxation_s", np.nan)
            ends = np.array([tr.t_end for tr in cur.plan.trajectories])
            row["planned_last_s"] = float(ends.max())
            row["planned_mean_s"] = float(ends.mean())
        self.rows.append(row)
        return rec


def _unstoppable(active, flips, a_max: float) -> int:
    """How many vehicles of the flipped zones cross after another (all but the first of the
    zone's sequence) and cannot stop before the zone's entry from their speed at the tick
    (``v² / 2 a_max`` beyond the distance)."""
    p = active.plan.schedule.problem
    if not flips:
        return 0
    entry = active.plan.schedule.times_s[p.occupancy_time_indices()[:, 0]]
    out = 0
    for k in flips:
        z = active.order.zone(k)
        o = np.arange(p.zone_offsets[z], p.zone_offsets[z + 1])
        for j in o[np.argsort(entry[o], kind="stable")][1:].tolist():
            v = p.vehicles[int(p.occupancy_vehicle[j])]
            dist = float(np.sum(v.length_m[: int(p.occupancy_segments[j, 0])]))
            out += v.v0_mps**2 / (2 * a_max) > dist
    return out


def _stops(trace, dt_s: float, v_stop_mps: float = 0.05) -> dict:
    """Per vehicle from the simulation's trace ``(t, vehicle, s)``: how often it comes to
    a stop (speed below ``v_stop_mps`` after moving) before its goal, and how long it
    stands; summed over the fleet."""
    by: dict = {}
    times: dict = {}
    for t, vid, s in trace:
        if s == s:  # not NaN: on its itinerary
            by.setdefault(vid, []).append(s)
            times.setdefault(vid, []).append(t)
    stops, standing, reached = 0, 0.0, 0.0
    for vid, s in by.items():
        s_arr = np.asarray(s)
        reached = max(reached, times[vid][int(np.argmax(s_arr >= s_arr.max() - 1e-6))])
        v = np.diff(np.asarray(s)) / dt_s
        moving = v >= v_stop_mps
        started = np.flatnonzero(moving)
        if started.size == 0:
            continue
        v = v[started[0] :]
        still = v < v_stop_mps
        stops += int(np.sum(still[1:] & ~still[:-1]))
        standing += float(np.sum(still) * dt_s)
    # the last vehicle's first step at its final position: the mission time also when the
    # run ends without one (a vehicle stopped within 1e-6 m of its goal before its plan's
    # end is left out of the ticks but never marked arrived)
    return dict(stops=stops, standing_s=standing, last_reached_s=reached)


def run(
    kind: str,
    n: int,
    seed: int,
    budget,
    ideal: bool,
    log=print,
    hold="auto",
    shift: int | None = None,
) -> dict:
    from traffic_opt.geometry import warehouse_jam
    from traffic_opt.sim import SimConfig, Simulation, make_tasks, mission_layout
    from traffic_opt.tms import Itinerary

    cfg = SimConfig(t_max_s=3600.0, record_every_s=None, ideal=ideal, trace=True)
    t0 = time.perf_counter()
    if kind == "jam":
        sc = warehouse_jam(n, shift=shift)
        its = {vid: Itinerary((p,)) for vid, p in zip(sc.ids, sc.paths)}
        tms = RecordingTMS(sc.roadmap, order_budget_s=budget, order_hold_s=hold)
        res = Simulation.from_itineraries(sc.roadmap, its, tms=tms, config=cfg).run()
    else:
        layout = mission_layout(n, n_aisles=10, n_loading_gates=4)
        tms = RecordingTMS(layout.roadmap, order_budget_s=budget, order_hold_s=hold)
        res = Simulation(layout, make_tasks(layout, 10, seed=seed), n, tms=tms, config=cfg).run()
    wall = time.perf_counter() - t0
    arrived = {vid: t for t, vid, what, _ in res.events if what == "arrived"}
    rows = tms.rows
    busy = [r for r in rows if r["n"]]
    ticks = np.array([r["tick_ms"] for r in busy])
    churn = np.array([r["churn"] for r in busy])
    common = np.array([r["common"] for r in busy])
    last = res.mission_time_s
    promised = np.array([r["planned_last_s"] for r in busy])
    out = dict(
        kind=kind,
        n=n,
        seed=seed,
        shift=shift,
        budget=budget,
        hold=tms.order_hold_s,
        ideal=ideal,
        mission_s=last,
        mean_arrival_s=statistics.fmean(arrived.values()) if arrived else np.nan,
        ticks=len(busy),
        failed=res.failed_ticks,
        collisions=len(res.monitor.collisions),
        tick_median_ms=float(np.median(ticks)),
        tick_max_ms=float(ticks.max()),
        over_period=int(np.sum(ticks > 1e3 * tms.period_s)),
        churn_total=int(churn.sum()),
        churn_ticks=int(np.sum(churn > 0)),
        churn_share=float(churn.sum() / max(common.sum(), 1)),
        searched=sum(r["returned"] == "search" for r in busy),
        lag_mean_m=float(np.mean([r["lag_mean_m"] for r in busy])),
        lag_max_m=float(np.max([r["lag_max_m"] for r in busy])),
        mean_lag_s=res.mean_lag_s,
        max_lag_s=res.max_lag_s,
        promised_first_s=float(promised[0]) if promised.size else np.nan,
        promised_growth_s=float(np.nanmax(promised) - promised[0]) if promised.size else np.nan,
        wall_s=wall,
    )
    out.update(_stops(res.trace, cfg.dt_s))
    log(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in out.items()))
    return out, rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.order_loop",
        description=__doc__.splitlines()[0].split(": ", 1)[-1],
    )
    ap.add_argument("--kind", default="jam", choices=("jam", "mission"))
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0, help="missions: the tasks' seed")
    ap.add_argument(
        "--shift",
        type=int,
        default=None,
        help="jam: vehicle i drives to aisle i + shift (default N // 2)",
    )
    ap.add_argument("--budgets", default="0,auto", help="order_budget_s values, comma-separated")
    ap.add_argument("--execution", default="physical,ideal")
    ap.add_argument(
        "--holds",
        default="auto",
        help="order_hold_s values, comma-separated (with a budget other than 0)",
    )
    ap.add_argument("--csv", default=None, help="write the per-tick rows here")
    args = ap.parse_args(argv)
    rows_out = []
    for execution in args.execution.split(","):
        for b in args.budgets.split(","):
            budget = b if b == "auto" else float(b)
            for h in args.holds.split(",") if budget != 0 else ["auto"]:
                hold = h if h == "auto" else float(h)
                _, rows = run(
                    args.kind,
                    args.n,
                    args.seed,
                    budget,
                    execution == "ideal",
                    log=lambda m: print(m, flush=True),
                    hold=hold,
                    shift=args.shift,
                )
                rows_out += [dict(execution=execution, budget=b, hold=h, **r) for r in rows]
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows_out[0]))
            w.writeheader()
            w.writerows(rows_out)
        print(f"-> {args.csv}", file=sys.stderr)


if __name__ == "__main__":
    main()
