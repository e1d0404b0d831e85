"""``python -m benchmarks.zones``: zones of k occupancies against their pairwise expansion
(issue 17).

A synthetic convoy: N vehicles drive ``--places`` shared places one after the other
(vehicle i is released at ``i · spread`` s and passes place g on its segment ``2 g + 1`` of
``2 G + 2`` segments of 1 m, at up to 1 m/s and down to 0.002 m/s so that the last can wait
its turn), so every place is one zone of N occupancies, and N (N − 1) / 2
pairwise conflicts. Per fleet size, the medians over ``--repeats`` runs of: building the
:class:`~traffic_opt.Problem` (validation and the pairwise expansion), the precedence
heuristic, :func:`~traffic_opt.precedence.zone_sequences`, the fixed-order LP with rows
between consecutive occupancies (the default) and with one row per pair (``all_pairs``):
rows, build and solve times and the optimum (the same, by transitivity), and the verifier
(its sorted-interval zone check). No geometry: these are Step 1 and the verifier only.

All times are wall times on this machine (2 cores, shared with other jobs): compare the
two LPs within one run rather than across runs.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from formulations import backends
from formulations.lp import order_lp
from traffic_opt import verify
from traffic_opt.precedence import heuristic_order, zone_sequences
from traffic_opt.problem import Conflict, Problem, Vehicle
from traffic_opt.schedule import Schedule, Status


def convoy(n_agvs: int, n_places: int, spread_s: float = 0.5) -> Problem:
    """N vehicles through ``n_places`` places, each place one zone of N occupancies."""
    n = 2 * n_places + 2
    vehicles = tuple(
        Vehicle(f"agv{i}", np.ones(n), np.full(n, 0.002), np.ones(n), release_time_s=spread_s * i)
        for i in range(n_agvs)
    )
    ids = tuple(v.id for v in vehicles)
    zones = tuple(Conflict(ids, ((2 * g + 1, 2 * g + 1),) * n_agvs) for g in range(n_places))
    return Problem(vehicles, zones, 0.2)


def _median(f, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), out


def measure(n_agvs: int, n_places: int, repeats: int) -> dict:
    t_build, p = _median(lambda: convoy(n_agvs, n_places), repeats)
    t_heur, order = _median(lambda: heuristic_order(p), repeats)
    t_seq, _ = _median(lambda: zone_sequences(p, order), repeats)
    row = dict(
        n_agvs=n_agvs,
        zones=p.n_zones,
        occupancies=p.n_occupancies,
        pairs=p.n_conflicts,
        build_problem_s=t_build,
        heuristic_s=t_heur,
        sequences_s=t_seq,
    )
    for label, all_pairs in (("consecutive", False), ("all_pairs", True)):
        t_lp, prog = _median(lambda a=all_pairs: order_lp(p, order, all_pairs=a), repeats)
        t_solve, res = _median(lambda g=prog: backends.solve(g, "direct"), repeats)
        row[f"{label}_rows"] = prog.n_constraints
        row[f"{label}_build_s"] = t_lp
        row[f"{label}_solve_s"] = t_solve
        row[f"{label}_objective_s"] = res.objective
        if label == "consecutive":
            sched = Schedule(
                p, Status.OPTIMAL, speed_mps=1.0 / res.x[: p.n_segments], order_first=order
            )
            t_ver, rep = _median(lambda s=sched: verify(p, s), repeats)
            row["verify_s"], row["verified"] = t_ver, rep.ok
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agvs", default="10,30,100", help="fleet sizes (10,30,100)")
    ap.add_argument("--places", type=int, default=10, help="places on the convoy's route (10)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per figure (3)")
    ap.add_argument("--out", default=None, help="also write the table (markdown) here")
    args = ap.parse_args(argv)
    rows = [measure(int(n), args.places, args.repeats) for n in args.agvs.split(",")]
    head = (
        "| AGVs | zones | occupancies | pairs | rows (consecutive / all pairs) | "
        "problem | heuristic | sequences | LP build+solve consecutive | all pairs | "
        "same optimum | verify |"
    )
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        same = np.isclose(r["consecutive_objective_s"], r["all_pairs_objective_s"], rtol=1e-7)
        lines.append(
            f"| {r['n_agvs']} | {r['zones']} | {r['occupancies']} | {r['pairs']} | "
            f"{r['consecutive_rows']} / {r['all_pairs_rows']} | "
            f"{1e3 * r['build_problem_s']:.1f} ms | {1e3 * r['heuristic_s']:.1f} ms | "
            f"{1e3 * r['sequences_s']:.1f} ms | "
            f"{1e3 * (r['consecutive_build_s'] + r['consecutive_solve_s']):.1f} ms | "
            f"{1e3 * (r['all_pairs_build_s'] + r['all_pairs_solve_s']):.1f} ms | "
            f"{'yes' if same else 'NO'} | {1e3 * r['verify_s']:.1f} ms"
            f"{'' if r['verified'] else ' (FAILED)'} |"
        )
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
