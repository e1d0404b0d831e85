"""``python -m benchmarks.places``: zones per place on the jam and random scenarios, 30–300
AGVs (issue 17).

Per case (``--kinds`` × ``--agvs``; the jam at N AGVs uses N aisles, ``warehouse_jam``'s
default) it builds the scenario and times, once each (a case at 300 AGVs takes minutes):

* ``paths_s``: routes and segmented paths (random tasks on ``max(30, N)`` aisles, so that N
  well-formed tasks fit) (the lane proximity table is built here, once per
  roadmap);
* ``zones_s``: :meth:`Scenario.to_problem` on the cached paths: the conflict zones
  (``follow_zones``, default ``place``), the problem's validation and pairwise expansion;
* ``plan_s``: :func:`traffic_opt.plan` with the defaults (Step 1 ``lp`` with its order
  search and kinematic rows, Step 2, the verifier with the plane distance check), and its
  stages as the schedule reports them: ``order_s`` (heuristic, FCFS and the order search),
  ``lp_build_s``, ``lp_solve_s``, ``smooth_s``, the rest is verification and overheads;
* the zone count, occupancies, pairwise conflicts, the order rows of the fixed-order LP
  (between consecutive occupancies of each zone; ``order_nnz``: their nonzeros in the
  dense form), the variables and rows of the LP solved (``lp_variables`` above the
  segment count are the checkpoint times of :mod:`formulations.checkpoints`, used above
  250,000 dense nonzeros), the objective and the plan's status,
  whether it verified and the smallest footprint gap in the plane (``min_gap_m``);
  ``over_limits``: the vehicles whose smoothed trajectory exceeds a_max or j_max (the
  reason of a ``limits_exceeded`` status) and ``worst_excess`` the largest peak over its
  limit among them (1.02: 2 % over).

``--pair`` adds the cases with ``follow_zones="pair"`` (one zone per tile per vehicle pair,
the earlier default) for comparison. Outputs in ``--out``: ``places.csv``, ``places.md`` (the
table, with ``end_to_end_s = zones_s + plan_s``), and ``places.png``: end-to-end time against
fleet size, log–log, one line per kind, with the fitted slope.

All times are single wall-clock runs on whatever machine runs this; the project's is a
2-core machine shared with other jobs, so compare ratios within one run.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

import traffic_opt as to
from traffic_opt.geometry import make_scenario
from traffic_opt.precedence import heuristic_order, zone_sequences

COLUMNS = (
    "kind",
    "n_agvs",
    "follow_zones",
    "zones",
    "occupancies",
    "pairs",
    "order_rows",
    "order_nnz",
    "lp_variables",
    "lp_rows",
    "paths_s",
    "zones_s",
    "plan_s",
    "end_to_end_s",
    "order_s",
    "lp_build_s",
    "lp_solve_s",
    "smooth_s",
    "objective_s",
    "status",
    "verified",
    "min_gap_m",
    "over_limits",
    "worst_excess",
)


def measure(
    kind: str,
    n: int,
    follow_zones: str = "place",
    seed: int = 0,
    plan: bool = True,
    repeats: int = 1,
) -> dict:
    """One case; with ``plan=False`` only the zones and the order rows (their count and
    nonzeros: a row sums ``ℓ x`` over both vehicles' segments up to the zone, so its
    nonzeros grow with the path length). With ``repeats > 1`` the zones and the plan are
    timed that many times and the run of median end-to-end time is reported."""
    if repeats > 1:
        runs = [measure(kind, n, follow_zones, seed, plan) for _ in range(repeats)]
        runs.sort(key=lambda r: (r["end_to_end_s"], r["zones_s"]))
        return runs[(len(runs) - 1) // 2]
    t0 = time.perf_counter()
    extra = {"n_aisles": max(30, n)} if kind == "random" else {}  # room for N random tasks
    sc = make_scenario(kind, n, seed, follow_zones=follow_zones, **extra)
    _ = sc.paths  # routes and segments (cached on the scenario)
    t1 = time.perf_counter()
    p = sc.to_problem()
    t2 = time.perf_counter()
    order = heuristic_order(p)
    links = zone_sequences(p, order).links
    seg, veh = p.conflict_segments[links], p.conflict_vehicles[links]
    side = (veh[:, 0] != order[links]).astype(int)
    r = np.arange(links.size)
    nnz = int(np.sum(seg[r, side, 1] + 1 + seg[r, 1 - side, 0]))
    row = dict(
        kind=kind,
        n_agvs=n,
        follow_zones=follow_zones,
        zones=p.n_zones,
        occupancies=p.n_occupancies,
        pairs=p.n_conflicts,
        order_rows=int(links.size),
        order_nnz=nnz,
        paths_s=t1 - t0,
        zones_s=t2 - t1,
    )
    nan = float("nan")
    row.update(
        lp_variables=0,
        lp_rows=0,
        plan_s=nan,
        end_to_end_s=nan,
        order_s=nan,
        lp_build_s=nan,
        lp_solve_s=nan,
        smooth_s=nan,
        objective_s=nan,
        status="plan not run",
        verified=False,
        min_gap_m=nan,
        over_limits=0,
        worst_excess=nan,
    )
    if not plan:
        return row
    t2 = time.perf_counter()
    result = to.plan(p)
    t3 = time.perf_counter()
    s = result.schedule
    rep = result.report
    row.update(
        lp_variables=int(s.n_variables or 0),
        lp_rows=int(s.n_constraints or 0),
        plan_s=t3 - t2,
        end_to_end_s=row["zones_s"] + (t3 - t2),
        order_s=s.heuristic_time_s,
        lp_build_s=s.build_time_s,
        lp_solve_s=s.solve_time_s,
        smooth_s=result.smooth_time_s,
        objective_s=s.extra.get("stage1_objective_s", s.objective),
        status=str(getattr(result.status, "value", result.status)),
        verified=bool(rep is not None and rep.ok),
        min_gap_m=(rep.figures.get("min_distance_m", nan) if rep else nan),
    )
    # Why a plan is ``limits_exceeded``: how many vehicles exceed a_max or j_max, and the
    # largest ratio of a peak to its limit among them.
    over = [v for v in (rep.limit_violations if rep else ())
            if v.kind in ("limit_a", "limit_j") and v.limit > 0]
    row["over_limits"] = len({v.vehicle for v in over})
    row["worst_excess"] = max((v.value / v.limit for v in over), default=nan)
    return row


def _parse(text: str):
    """A CSV cell back to int, float, bool or str."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"True": True, "False": False}.get(text, text)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 1000 else f"{v:.1f}"
    return str(v)


def write_table(rows: list[dict], path: Path, slopes: dict | None = None) -> None:
    head = [
        "# Zones per place: jam and random scenarios, 30–300 AGVs (issue 17)",
        "",
        "Written by `python -m benchmarks.places` (one run per case unless `--repeats`; see"
        " its docstring for the columns). `end_to_end_s` = `zones_s` + `plan_s`"
        " (`traffic_opt.plan` with the defaults). Fleets above `--plan-max` get the zones"
        " and the order rows only. `order_nnz` is the nonzeros the LP's order rows would"
        " have in the dense form (each sums ℓ·x over both vehicles' segments up to the"
        " zone); `lp_variables` above the segment count are the checkpoint times of the"
        " sparse form (`formulations/checkpoints.py`) that replaces it above 250,000.",
        "",
    ]
    if slopes:
        head += [
            "Log–log slope of end-to-end time against N (`places.png`): "
            + ", ".join(f"{k} {v:.2f}" for k, v in slopes.items()),
            "",
        ]
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in COLUMNS) + " |" for r in rows]
    path.write_text("\n".join(head + lines) + "\n")


def slope(rows: list[dict]) -> float:
    """Least-squares slope of log(end-to-end time) against log(N)."""
    n = np.log([r["n_agvs"] for r in rows])
    t = np.log([r["end_to_end_s"] for r in rows])
    return float(np.polyfit(n, t, 1)[0]) if len(rows) >= 2 else float("nan")


def write_plot(rows: list[dict], path: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    slopes = {}
    for kind in sorted({r["kind"] for r in rows}):
        mine = sorted(
            (
                r
                for r in rows
                if r["kind"] == kind
                and r["follow_zones"] == "place"
                and np.isfinite(r["end_to_end_s"])
            ),
            key=lambda r: r["n_agvs"],
        )
        if not mine:
            continue
        k = slope(mine)
        slopes[kind] = k
        ax.loglog(
            [r["n_agvs"] for r in mine],
            [r["end_to_end_s"] for r in mine],
            "o-",
            label=f"{kind} (slope {k:.2f})",
        )
    ax.set_xlabel("AGVs")
    ax.set_ylabel("zones + plan, wall time (s)")
    ax.set_title("zones per place: end-to-end time (log–log)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return slopes


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", default="jam,random")
    ap.add_argument("--agvs", default="30,100,200,300")
    ap.add_argument("--pair", default="30", help="sizes also run with follow_zones='pair'")
    ap.add_argument(
        "--plan-max",
        type=int,
        default=300,
        help="larger fleets get only the zones and the order rows",
    )
    ap.add_argument("--repeats", type=int, default=1,
                    help="runs per case; the run of median end-to-end time is reported")
    ap.add_argument("--out", default="benchmarks/results")
    ap.add_argument("--append", action="store_true", help="keep the rows already in --out")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cases = [(k, int(n), "place") for k in args.kinds.split(",") for n in args.agvs.split(",")]
    cases += [
        (k, int(n), "pair")
        for k in args.kinds.split(",")
        for n in filter(None, args.pair.split(","))
    ]
    rows = []
    if args.append and (out / "places.csv").exists():
        with open(out / "places.csv", newline="") as f:
            for r in csv.DictReader(f):
                rows.append({c: _parse(r.get(c) or "nan") for c in COLUMNS})
        rows = [r for r in rows if (r["kind"], r["n_agvs"], r["follow_zones"]) not in cases]
    for kind, n, fz in cases:
        try:
            row = measure(kind, n, fz, plan=n <= args.plan_max, repeats=args.repeats)
        except Exception as exc:  # e.g. random tasks that cannot be placed: keep the others
            row = dict.fromkeys(COLUMNS, float("nan"))
            row.update(kind=kind, n_agvs=n, follow_zones=fz, status=f"error: {exc}")
        rows.append(row)
        print(" ".join(f"{c}={_fmt(row[c])}" for c in COLUMNS), flush=True)
        with open(out / "places.csv", "w", newline="") as f:
            w = csv.DictWriter(f, COLUMNS)
            w.writeheader()
            w.writerows(rows)
        write_table(rows, out / "places.md")
    slopes = write_plot(rows, out / "places.png")
    write_table(rows, out / "places.md", slopes)
    print("slopes", {k: round(v, 2) for k, v in slopes.items()})


if __name__ == "__main__":
    main()
