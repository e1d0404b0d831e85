"""``python -m benchmarks.formulations``: lp, qp, nlp and milp on crossing lanes, gap to milp.

For every formulation and fleet size N (crossing_lanes with random release times, several
seeds) it reports the median wall-clock time of ``Formulation.solve`` (heuristic, warm start,
build, solve, polish: everything) over repeats after a warm-up, the mean objective (mean
travel time, s) and the gap to the ``milp`` optimum of the same problem.

Targets (issue 3): ``qp`` at 10 vehicles < 1 s median; ``milp`` proves optimality at 10
vehicles < 1 s; the heuristic ``lp`` within 2 % of the ``milp`` optimum on the mean.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import formulations
from traffic_opt import Status, verify
from traffic_opt.synthetic import crossing_lanes

from ._timing import machine

VARIANTS = {
    # label: (registry name, parameters)
    "lp": ("lp", {}),
    "qp": ("qp", {}),
    "qp-ff": ("qp", {"start": "free_flow"}),
    "nlp": ("nlp", {"weight": 1.0}),
    "nlp-free": ("nlp", {"weight": 1.0, "order": "free"}),
    "milp": ("milp", {}),
}


def _time(model, problem, repeats: int, warmup: int):
    for _ in range(warmup):
        model.solve(problem)
    times, s = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        s = model.solve(problem)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), s


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[2, 4, 6, 8, 10])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--segments", type=int, default=30)
    ap.add_argument("--spread", type=float, default=5.0, help="release_spread_s")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    args = ap.parse_args(argv)

    print(machine())
    print(f"crossing_lanes(N, n_segments={args.segments}, release_spread_s={args.spread}), "
          f"seeds 0..{args.seeds - 1}; time = median of {args.repeats} after {args.warmup} "
          "warm-up(s), then median over seeds")
    head = (f"{'formulation':11} {'N':>3} {'C':>4} {'median ms':>10} {'max ms':>8} "
            f"{'objective s':>12} {'gap %':>7} {'max gap %':>9} {'jumps':>8}  statuses")
    print(head)
    print("-" * len(head))
    results: dict = {}
    for n in args.sizes:
        problems = [crossing_lanes(n, n_segments=args.segments, release_spread_s=args.spread,
                                   seed=seed) for seed in range(args.seeds)]
        opt = [formulations.get("milp")().solve(p).objective for p in problems]
        for label in args.variants:
            name, params = VARIANTS[label]
            model = formulations.get(name)(**params)
            rows = []
            for p, best in zip(problems, opt):
                t, s = _time(model, p, args.repeats, args.warmup)
                ok = s.ok and verify(p, s).ok
                rows.append((t, s.objective if ok else np.nan, best, s.status.value,
                             s.speed_jumps() if ok else np.nan))
            t = np.array([r[0] for r in rows])
            obj = np.array([r[1] for r in rows])
            gap = 100 * (obj - np.array(opt)) / np.array(opt)
            statuses = {}
            for r in rows:
                statuses[r[3]] = statuses.get(r[3], 0) + 1
            results[label, n] = dict(median=float(np.median(t)), max=float(t.max()),
                                     gap=float(np.nanmean(gap)), statuses=statuses)
            print(f"{label:11} {n:3d} {problems[0].n_conflicts:4d} {1e3 * np.median(t):10.2f} "
                  f"{1e3 * t.max():8.2f} {np.nanmean(obj):12.4f} {np.nanmean(gap):7.3f} "
                  f"{np.nanmax(gap):9.3f} {np.nanmean([r[4] for r in rows]):8.3f}  "
                  + ", ".join(f"{k} {v}" for k, v in sorted(statuses.items())))
        print()

    big = max(args.sizes)
    print(f"targets (N = {big}):")
    if ("qp", big) in results:
        r = results["qp", big]
        print(f"  qp median < 1 s: {1e3 * r['median']:.1f} ms -> "
              f"{'met' if r['median'] < 1 else 'NOT met'}")
    if ("milp", big) in results:
        r = results["milp", big]
        proven = r["statuses"].get(Status.OPTIMAL.value, 0) == args.seeds
        print(f"  milp proves optimality < 1 s: median {1e3 * r['median']:.1f} ms, max "
              f"{1e3 * r['max']:.1f} ms, optimal on {r['statuses'].get('optimal', 0)}/"
              f"{args.seeds} -> {'met' if proven and r['max'] < 1 else 'NOT met'}")
    if any(k[0] == "lp" for k in results):
        gaps = [results["lp", n]["gap"] for n in args.sizes if ("lp", n) in results]
        mean_gap = float(np.mean(gaps))
        worst = max(gaps)
        print(f"  lp within 2 % of milp on the mean: {mean_gap:.3f} % over all sizes -> "
              f"{'met' if mean_gap <= 2 else 'NOT met'}; per size "
              f"{', '.join(f'{g:.2f}' for g in gaps)} % -> "
              f"{'met at every size' if worst <= 2 else 'NOT met at every size'}")


if __name__ == "__main__":
    main()
