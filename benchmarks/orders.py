"""``python -m benchmarks.orders``: crossing orders near the optimum (issue 22).

Three parts, each writing CSV files into ``--out`` (``benchmarks/results/orders``), then
``table.md`` and ``budget.png`` from whatever CSV files are there:

``gaps`` (``gaps.csv``)
    Per case (random warehouses ``make_scenario("random", N, seed)``, with their kinematic
    rows, and crossing-lane grids ``crossing_lanes``, as in ``benchmarks.scaling``): the
    paper's LP (``ordering="heuristic"``), the default ``lp`` (its order search within the
    default 0.2 s budget; ``--repeats`` runs, since the wall-clock budget makes it machine
    dependent), ``lp`` searching to its local optimum (``budget_s=None``, deterministic) and
    ``milp`` within ``--milp-time-limit`` (started from the improved order), with its proven
    bound. The best known objective of a case is the least of all of them; every gap is
    relative to it, and to the bound.
``budget`` (``budget.csv``)
    The default ``lp`` for budgets from 0 (the heuristic) to 1 s: its gap to the best known
    objective of ``gaps.csv`` against the budget (``budget.png``) and its wall time.
``loop`` (``loop.csv``)
    Closed loop: pallet missions (``mission_layout``, 10 pallets, seeds) and the 30-AGV jam,
    with the default TMS (``lp`` + ``paper``; the order improvement within 15 % of the 1 s
    period, the previous tick's order first) against ``order_budget_s=0`` (the cascade's
    first feasible order, as before): mission time and tick times.

All times are wall times on this machine (2 cores, shared with other jobs): ``uptime`` is
recorded in ``machine.txt`` at the start and end of every part, and timings are noisy.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ._timing import machine

OUT = Path("benchmarks/results/orders")
RANDOM = [(n, s) for n in (20, 30) for s in range(10)]
GRID = [(n, s) for n in (10, 15, 20, 30, 40) for s in range(3)]
BUDGETS = [0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0]
QUICK = dict(random=[(20, 0), (20, 1)], grid=[(10, 0), (20, 0)], budgets=[0.0, 0.05, 0.2],
             missions=[(3, 0)], jam=[], milp_time_limit=20.0, repeats=1)


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return f"load average {os.getloadavg()}"


def problem_of(kind: str, n: int, seed: int):
    if kind == "grid":
        from traffic_opt.synthetic import crossing_lanes

        from .scaling import SPREAD_S, grid_segments

        return crossing_lanes(n, n_segments=grid_segments(n), release_spread_s=SPREAD_S,
                              seed=seed)
    from traffic_opt.geometry import make_scenario

    return make_scenario(kind, n_agvs=n, seed=seed).to_problem()


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def _write(path: Path, rows: list[dict]) -> None:
    if not rows:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        names = list(dict.fromkeys(k for r in rows for k in r))  # rows of earlier runs too
        w = csv.DictWriter(f, fieldnames=names)
        w.writeheader()
        w.writerows(rows)


def _read(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open() as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k, v in r.items():
            try:
                r[k] = float(v) if k not in ("kind", "status", "milp_status", "tms") else v
            except ValueError:
                pass
    return rows


# ---- gaps ---------------------------------------------------------------------------------


def gap_case(kind: str, n: int, seed: int, milp_limit: float, repeats: int,
             old: dict | None = None) -> dict:
    import traffic_opt as to
    from formulations.lp import LP
    from formulations.milp import MILP

    p = problem_of(kind, n, seed)
    LP().solve(p)  # warm-up (imports, HiGHS instance)
    heur, t_heur = _timed(lambda: to.solve(p, LP(ordering="heuristic")))
    runs = [_timed(lambda: to.solve(p, LP())) for _ in range(max(1, repeats))]
    local, t_local = _timed(lambda: to.solve(p, LP(budget_s=None)))
    if old is None:
        exact, t_milp = _timed(lambda: to.solve(p, MILP(backend="direct",
                                                        time_limit_s=milp_limit)))
        m_obj, m_status, bound = exact.objective, exact.status.value, exact.objective_bound
    else:  # --reuse-milp: the MILP's figures of an earlier run of this case
        m_obj, m_status, bound, t_milp = (old["milp"], old["milp_status"], old["bound"],
                                          old["t_milp_s"])
    objs = [s.objective for s, _ in runs]
    best = min([heur.objective, local.objective, m_obj, *objs])

    def gap(x):
        return 100.0 * (x - best) / best

    def gap_b(x):
        return 100.0 * (x - bound) / bound if math.isfinite(bound) else math.nan

    return dict(
        kind=kind, n_agvs=n, seed=seed, n_segments=p.n_segments, n_conflicts=p.n_conflicts,
        heuristic=heur.objective, improved=statistics.median(objs), improved_worst=max(objs),
        local=local.objective, milp=m_obj, milp_status=m_status,
        bound=bound, best=best,
        gap_heuristic=gap(heur.objective), gap_improved=gap(statistics.median(objs)),
        gap_improved_worst=gap(max(objs)), gap_local=gap(local.objective),
        gap_milp=gap(m_obj), bound_gap_heuristic=gap_b(heur.objective),
        bound_gap_improved=gap_b(statistics.median(objs)), bound_gap_local=gap_b(local.objective),
        bound_gap_milp=gap_b(m_obj),
        t_heuristic_s=t_heur, t_improved_s=statistics.median(t for _, t in runs),
        t_improved_max_s=max(t for _, t in runs), t_local_s=t_local, t_milp_s=t_milp,
        local_evaluations=local.extra.get("order_evaluations", 0),
        improved_evaluations=statistics.median(
            s.extra.get("order_evaluations", 0) for s, _ in runs),
    )


def run_gaps(cases, milp_limit: float, repeats: int, out: Path, log,
             reuse_milp: bool = False) -> list[dict]:
    path = out / "gaps.csv"
    previous = {(r["kind"], int(r["n_agvs"]), int(r["seed"])): r for r in _read(path)}
    rows = [] if reuse_milp else list(previous.values())
    done = set() if reuse_milp else set(previous)
    for kind, n, seed in cases:
        if (kind, n, seed) in done:
            continue
        r = gap_case(kind, n, seed, milp_limit, repeats,
                     previous.get((kind, n, seed)) if reuse_milp else None)
        rows.append(r)
        _write(path, rows)
        log(f"gaps {kind} N={n} seed {seed}: heuristic +{r['gap_heuristic']:.2f} %, lp "
            f"+{r['gap_improved']:.2f} % ({1e3 * r['t_improved_s']:.0f} ms), local "
            f"+{r['gap_local']:.2f} %, milp {r['milp_status']} +{r['gap_milp']:.2f} % "
            f"({r['t_milp_s']:.1f} s), its gap to the bound {r['bound_gap_milp']:.3f} %")
    return rows


# ---- budget -------------------------------------------------------------------------------


def run_budget(cases, budgets, out: Path, log) -> list[dict]:
    import traffic_opt as to
    from formulations.lp import LP

    best = {(r["kind"], int(r["n_agvs"]), int(r["seed"])): r["best"]
            for r in _read(out / "gaps.csv")}
    rows = []
    for kind, n, seed in cases:
        if (kind, n, seed) not in best:
            continue
        p = problem_of(kind, n, seed)
        LP().solve(p)
        for b in budgets:
            s, t = _timed(lambda p=p, b=b: to.solve(p, LP(budget_s=b)))
            ref = best[kind, n, seed]
            rows.append(dict(kind=kind, n_agvs=n, seed=seed, budget_s=b, wall_s=t,
                             objective=s.objective, best=ref,
                             gap=100.0 * (s.objective - ref) / ref,
                             evaluations=s.extra.get("order_evaluations", 0)))
        log(f"budget {kind} N={n} seed {seed}: " + ", ".join(
            f"{1e3 * r['budget_s']:.0f} ms +{r['gap']:.2f} %" for r in rows[-len(budgets):]))
        _write(out / "budget.csv", rows)
    return rows


# ---- closed loop --------------------------------------------------------------------------


def _loop_stats(res, tms, label: dict) -> dict:
    ticks = [r for r in res.ticks if r.n_vehicles]
    tot = np.array([r.total_s for r in ticks])
    arrived = [t for t, _, what, _ in res.events if what == "arrived"]
    return dict(**label, mission_s=res.mission_time_s,
                mean_arrival_s=statistics.fmean(arrived) if label["kind"] == "jam" and arrived
                else math.nan, flips=int(sum(r["churn"] for r in tms.rows)),
                ticks=len(ticks),
                failed=res.failed_ticks, collisions=len(res.monitor.collisions),
                tick_median_ms=1e3 * float(np.median(tot)),
                tick_p90_ms=1e3 * float(np.percentile(tot, 90)),
                tick_max_ms=1e3 * float(tot.max()), period_ms=1e3 * tms.period_s,
                over_period=int(np.sum(tot > tms.period_s)))


def run_loop(missions, jam, out: Path, log, jam_repeats: int = 3) -> list[dict]:
    from traffic_opt.geometry import warehouse_jam
    from traffic_opt.sim import SimConfig, Simulation, make_tasks, mission_layout
    from traffic_opt.tms import Itinerary

    from .order_loop import RecordingTMS as TMS  # the TMS, counting order flips per tick

    # the rows of an earlier run for the cases not run now (e.g. ``--missions ""``)
    now = {("mission", n, s) for n, s in missions} | {("jam", n, s) for n, s in jam}
    rows = [r for r in _read(out / "loop.csv")
            if (r["kind"], int(r["n_agvs"]), int(r["seed"])) not in now]
    for n, seed in missions:
        layout = mission_layout(n, n_aisles=10, n_loading_gates=4)
        tasks = make_tasks(layout, 10, seed=seed)
        for name, budget in (("cascade", 0), ("improved", "auto")):
            tms = TMS(layout.roadmap, order_budget_s=budget)
            res = Simulation(layout, tasks, n, tms=tms,
                             config=SimConfig(t_max_s=3600.0, record_every_s=None)).run()
            rows.append(_loop_stats(res, tms, dict(kind="mission", n_agvs=n, seed=seed,
                                                   tms=name)))
            log(f"loop mission N={n} seed {seed} {name}: {rows[-1]['mission_s']:.1f} s, "
                f"tick median {rows[-1]['tick_median_ms']:.1f} ms, max "
                f"{rows[-1]['tick_max_ms']:.0f} ms")
            _write(out / "loop.csv", rows)
    for n, shift in jam:
        # the seed column of a jam row is its shift (0: warehouse_jam's default, n // 2)
        sc = warehouse_jam(n, shift=shift or None)
        its = {vid: Itinerary((p,)) for vid, p in zip(sc.ids, sc.paths)}
        # the cascade is deterministic; the search's wall-clock budget is not: repeats, and
        # the hysteresis on the default jam only
        runs = [("cascade", 0, "auto")] + [("improved", "auto", "auto")] * max(1, jam_repeats)
        if not shift:
            runs += [("improved, order_hold_s=1", "auto", 1.0)] * max(1, jam_repeats)
        for name, budget, hold in runs:
            tms = TMS(sc.roadmap, order_budget_s=budget, order_hold_s=hold)
            res = Simulation.from_itineraries(
                sc.roadmap, its, tms=tms,
                config=SimConfig(t_max_s=3600.0, record_every_s=None)).run()
            rows.append(_loop_stats(res, tms, dict(kind="jam", n_agvs=n, seed=shift,
                                                   tms=name)))
            log(f"loop jam N={n} shift {shift} {name}: {rows[-1]['mission_s']:.1f} s, tick "
                f"median {rows[-1]['tick_median_ms']:.1f} ms, max "
                f"{rows[-1]['tick_max_ms']:.0f} ms")
            _write(out / "loop.csv", rows)
    return rows


# ---- report -------------------------------------------------------------------------------


def _mean(xs):
    xs = [x for x in xs if isinstance(x, float) and math.isfinite(x)]
    return statistics.fmean(xs) if xs else math.nan


def write_report(out: Path, header: str) -> None:
    gaps, budget, loop = (_read(out / f) for f in ("gaps.csv", "budget.csv", "loop.csv"))
    lines = ["# Crossing orders near the optimum (issue 22)\n", header, ""]
    if gaps:
        lines += [
            "## Gap to the best known objective\n",
            "Per scenario and N, over the seeds: the mean (and worst) gap in % of the mean "
            "travel time to the best known objective of the case (the least of all columns), "
            "and in brackets the mean gap to the `milp`'s proven lower bound. *heuristic*: "
            "the paper's LP; *lp*: the default (order search within 0.2 s, median of the "
            "runs); *local*: the search to its local optimum (`budget_s=None`); *milp*: "
            "`time_limit_s` as in the header, started from the improved order.\n",
            "| scenario | N | seeds | heuristic % | lp % | local % | milp % | milp proven "
            "| lp ms (median, max) | local ms | milp s |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
        keys = sorted({(r["kind"], int(r["n_agvs"])) for r in gaps})
        for kind, n in keys:
            g = [r for r in gaps if r["kind"] == kind and int(r["n_agvs"]) == n]

            def cell(col, bcol=None, g=g):
                xs = [r[col] for r in g]
                txt = f"{_mean(xs):.2f} ({max(xs):.2f})"
                if bcol is not None:
                    txt += f" [{_mean([r[bcol] for r in g]):.2f}]"
                return txt

            proven = sum(r["milp_status"] == "optimal" for r in g)
            t_lp = [r["t_improved_s"] for r in g]
            lines.append(
                f"| {kind} | {n} | {len(g)} | {cell('gap_heuristic', 'bound_gap_heuristic')} "
                f"| {cell('gap_improved', 'bound_gap_improved')} "
                f"| {cell('gap_local', 'bound_gap_local')} | {cell('gap_milp', 'bound_gap_milp')} "
                f"| {proven}/{len(g)} | {1e3 * statistics.median(t_lp):.0f}, "
                f"{1e3 * max(r['t_improved_max_s'] for r in g):.0f} "
                f"| {1e3 * statistics.median(r['t_local_s'] for r in g):.0f} "
                f"| {statistics.median(r['t_milp_s'] for r in g):.1f} |")
        lines += ["", "Mean travel time (s) per family, over the seeds: "
                  + "; ".join(
                      f"{kind} {n}: heuristic {_mean([r['heuristic'] for r in gaps if r['kind'] == kind and int(r['n_agvs']) == n]):.2f}, "  # noqa: E501
                      f"lp {_mean([r['improved'] for r in gaps if r['kind'] == kind and int(r['n_agvs']) == n]):.2f}, "  # noqa: E501
                      f"best {_mean([r['best'] for r in gaps if r['kind'] == kind and int(r['n_agvs']) == n]):.2f}"  # noqa: E501
                      for kind, n in keys) + ".", ""]
    if budget:
        budgets = sorted({r["budget_s"] for r in budget})
        lines += ["## Gap against the budget\n",
                  "The default `lp` with `budget_s` = each column (0: the heuristic's "
                  "schedule), mean gap % to the best known objective (worst in brackets), "
                  "and the median wall time of the solve in ms below it. See `budget.png`.\n",
                  "| scenario | N | " + " | ".join(f"{1e3 * b:.0f} ms" for b in budgets) + " |",
                  "|---|---|" + "---|" * len(budgets)]
        for kind, n in sorted({(r["kind"], int(r["n_agvs"])) for r in budget}):
            g = [r for r in budget if r["kind"] == kind and int(r["n_agvs"]) == n]
            cells = []
            for b in budgets:
                xs = [r["gap"] for r in g if r["budget_s"] == b]
                ts = [r["wall_s"] for r in g if r["budget_s"] == b]
                cells.append(f"{_mean(xs):.2f} ({max(xs):.2f}), "
                             f"{1e3 * statistics.median(ts):.0f} ms")
            lines.append(f"| {kind} | {n} | " + " | ".join(cells) + " |")
        lines.append("")
    if loop:
        lines += ["## Closed loop\n",
                  "The default TMS (`lp` + `paper`, period 1 s), with the order improvement "
                  "(`order_budget_s=\"auto\"`: 15 % of the period, the previous tick's order "
                  "first) and without (`0`: the cascade's first feasible order), driving "
                  "physical vehicles (within a_max/j_max, the simulation's default since "
                  "issue 20). Missions: 10 pallets, `mission_layout(N, n_aisles=10, "
                  "n_loading_gates=4)`. The jam runs the improvement several times, since "
                  "its wall-clock budget makes every run differ, and as often with "
                  "`order_hold_s=1` (the hysteresis, off by default); *mean arrival*: of "
                  "the jam's vehicles; *order flips*: zones whose first vehicle changed "
                  "against the previous tick's plan, summed over the ticks (– where the "
                  "run predates the column). For the jam the seed column is "
                  "`warehouse_jam`'s `shift` (0: its default, N // 2 = 15, the paper's). "
                  "See benchmarks/README.md for the jam, tick by tick.\n",
                  "| scenario | N | seed | TMS | mission s | mean arrival s | order flips | "
                  "ticks | failed | collisions | tick median ms | p90 ms | max ms | "
                  "ticks over the period |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in loop:
            arrival = r.get("mean_arrival_s", math.nan)
            arrival = f"{arrival:.1f}" if isinstance(arrival, float) and math.isfinite(
                arrival) else "–"
            flips = r.get("flips", "")
            flips = f"{int(flips)}" if isinstance(flips, float) else "–"
            lines.append(f"| {r['kind']} | {int(r['n_agvs'])} | {int(r['seed'])} | {r['tms']} "
                         f"| {r['mission_s']:.1f} | {arrival} | {flips} | {int(r['ticks'])} | "
                         f"{int(r['failed'])} | "
                         f"{int(r['collisions'])} | {r['tick_median_ms']:.1f} | "
                         f"{r['tick_p90_ms']:.1f} | {r['tick_max_ms']:.0f} | "
                         f"{int(r['over_period'])} |")
        lines.append("")
        cases = dict.fromkeys((r["kind"], int(r["n_agvs"]), int(r["seed"])) for r in loop)
        summary = []
        for kind, n, seed in cases:
            g = [r for r in loop if (r["kind"], int(r["n_agvs"]), int(r["seed"])) ==
                 (kind, n, seed)]
            base = [r["mission_s"] for r in g if r["tms"] == "cascade"]
            imp = [r["mission_s"] for r in g if r["tms"] == "improved"]
            if base and imp:
                med = statistics.median(imp)
                summary.append(f"{kind} {n} seed {seed}: {100 * (med / base[0] - 1):+.1f} %"
                               + (f" (median of {len(imp)} runs)" if len(imp) > 1 else ""))
        if summary:
            lines += ["Mission time of the improvement against the cascade: "
                      + "; ".join(summary) + ".", ""]
    (out / "table.md").write_text("\n".join(lines) + "\n")
    if budget:
        write_plot(budget, out / "budget.png", header)


def write_plot(budget: list[dict], path: Path, header: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=False)
    for ax, kinds in zip(axes, (("random",), ("grid",))):
        for kind, n in sorted({(r["kind"], int(r["n_agvs"])) for r in budget
                               if r["kind"] in kinds}):
            g = [r for r in budget if r["kind"] == kind and int(r["n_agvs"]) == n]
            bs = sorted({r["budget_s"] for r in g})
            mean = [_mean([r["gap"] for r in g if r["budget_s"] == b]) for b in bs]
            worst = [max(r["gap"] for r in g if r["budget_s"] == b) for b in bs]
            x = [max(1e3 * b, 1.0) for b in bs]  # 0 ms drawn at 1 ms (log axis)
            line, = ax.plot(x, mean, "-o", ms=4, label=f"{kind} N={n} (mean)")
            ax.plot(x, worst, ":", color=line.get_color(), lw=1, label=f"{kind} N={n} (worst)")
        ax.set_xscale("log")
        ax.set_yscale("symlog", linthresh=0.1)  # linear below 0.1 %
        ax.set_ylim(bottom=0.0)
        ax.set_xlabel("budget_s [ms] (0 = the heuristic, drawn at 1 ms)")
        ax.set_ylabel("gap to the best known mean travel time [%]")
        ax.axhline(2.0 if kinds == ("random",) else 1.0, color="k", lw=0.8, ls="--")
        ax.set_title(("random warehouses (target 2 %)" if kinds == ("random",)
                      else "crossing-lane grids (target 1 %)"), fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.text(0.01, 0.005, header.replace("\n", " "), fontsize=5.5, wrap=True)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=130)
    plt.close(fig)


# ---- command line -------------------------------------------------------------------------


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.orders",
                                 description=__doc__.splitlines()[0].split(": ", 1)[-1])
    ap.add_argument("--parts", default="gaps,budget,loop", help="gaps,budget,loop,report")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--milp-time-limit", type=float, default=120.0)
    ap.add_argument("--repeats", type=int, default=3, help="runs of the default lp per case")
    ap.add_argument("--random", default=None, help="N:seed,... (default N 20, 30, seeds 0-9)")
    ap.add_argument("--grid", default=None, help="N:seed,... (default 10-40, seeds 0-2)")
    ap.add_argument("--budget-cases", default=None,
                    help="kind:N:seed,... (default random 20/30 seeds 0-4, grid 20-40 0-2)")
    ap.add_argument("--missions", default="3:0,3:1,3:2,6:0,6:1,6:2,10:0,10:1,10:2")
    ap.add_argument("--jam", default="30",
                    help="N[:shift],... (warehouse_jam; shift 0 or none: its default N // 2)")
    ap.add_argument("--jam-repeats", type=int, default=3,
                    help="runs of the improved TMS on the jam (its wall-clock budget varies)")
    ap.add_argument("--quick", action="store_true", help="a small subset, to /tmp by default")
    ap.add_argument("--reuse-milp", action="store_true",
                    help="gaps: rerun the LPs, keep the MILP figures of the gaps.csv there")
    args = ap.parse_args(argv)

    def pairs(text):
        return [tuple(int(x) for x in item.split(":")) for item in text.split(",") if item]

    random_cases = pairs(args.random) if args.random else RANDOM
    grid_cases = pairs(args.grid) if args.grid else GRID
    budgets, missions = BUDGETS, pairs(args.missions)
    jam = [(int(x.split(":")[0]), int(x.split(":")[1]) if ":" in x else 0)
           for x in args.jam.split(",") if x]
    limit, repeats = args.milp_time_limit, args.repeats
    out = Path(args.out)
    if args.quick:
        random_cases, grid_cases = QUICK["random"], QUICK["grid"]
        budgets, missions, jam = QUICK["budgets"], QUICK["missions"], QUICK["jam"]
        limit, repeats = QUICK["milp_time_limit"], QUICK["repeats"]
        if args.out == str(OUT):
            out = Path("/tmp/orders_quick")
    out.mkdir(parents=True, exist_ok=True)
    cases = [("random", n, s) for n, s in random_cases] + [("grid", n, s) for n, s in grid_cases]
    if args.budget_cases:
        bcases = [(k, int(n), int(s)) for k, n, s in
                  (item.split(":") for item in args.budget_cases.split(","))]
    else:
        bcases = [c for c in cases if (c[0] == "random" and c[2] < 5) or
                  (c[0] == "grid" and c[1] >= 20)]
    mpath = out / "machine.txt"

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    def note(msg):
        with mpath.open("a") as f:
            f.write(msg + "\n")

    header = (f"{machine()}; milp time limit {limit:g} s; default lp runs per case "
              f"{repeats}")
    if not mpath.exists():
        note(header)
    parts = args.parts.split(",")
    for part, fn in (("gaps", lambda: run_gaps(cases, limit, repeats, out, log,
                                               args.reuse_milp)),
                     ("budget", lambda: run_budget(bcases, budgets, out, log)),
                     ("loop", lambda: run_loop(missions, jam, out, log, args.jam_repeats))):
        if part in parts:
            note(f"{part}: start, {uptime()}")
            fn()
            note(f"{part}: end, {uptime()}")
    write_report(out, header + "\n\n" + "Load during the runs (`uptime`):\n\n" + "\n".join(
        f"    {line}" for line in mpath.read_text().splitlines()[1:]))
    log(f"-> {out}")


if __name__ == "__main__":
    main()
