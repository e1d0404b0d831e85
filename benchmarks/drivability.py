"""Drivability benchmark (issue 6): ``python -m benchmarks.drivability``.

On the 30-AGV warehouse jam and on random 30-AGV warehouse scenarios, for every
formulation × smoother, prints

* the mean travel time and its change against the paper's LP (``lp paper``, same scenario),
* the share of vehicles whose plan exceeds its a_max (exact peak, relative tolerance 1e-6),
* the peak |a| and |j| over the fleet, and the fleet's total ∫ j² (m²/s⁵),
* medians of the wall-clock times of Step 1, Step 2 and the whole cycle (``plan()``,
  including both verifications), after one warm-up run.

and, per scenario, a lower bound on the mean travel time of *any* plan with the heuristic's
crossing order whose trajectories keep within a_max (:func:`drivable_lower_bound`): the
paper's LP with the necessary start/stop rows. It shows how much of the ΔT of the drivable
variants physics demands, and whether the issue's "within 2 %" target is reachable at all.

Formulations compared: the paper's LP (``lp paper``, ``kinematic=False``), the same with
the lexicographic stage 2 (minimise the total variation of the inverse speeds within
(1 + ε)·T*), the default ``lp`` (with the kinematic rows) without and with stage 2, and
``nlp`` (speed-jump penalty, IPOPT, fixed heuristic order).

The kinematic rows include the one-segment dip ("notch") rows of
:func:`formulations.kinematic_rows.notch_ratio`. Output is flushed line by line. The default
run (the jam and 3 random scenarios, 2 timed repeats) takes a few minutes; most of it is the paper's
LP + spline, whose limits cannot be met, so its QP minimises the excess over many rows.

A scenario whose crossing order the heuristic cannot make feasible is listed as such and
skipped (it says nothing about drivability). ``--quick`` runs one random scenario and two
repeats.

``--sweep`` checks how robust the drivable default is instead: ``lp`` (with its kinematic
rows) and the ``spline`` smoother (one run each, untimed) on the jam and on random warehouses with
10, 20 and 30 AGVs (``--seeds`` seeds each), one line per scenario (ΔT against the paper's
LP, share of vehicles over a_max, peaks, plan status; ``limits_exceeded`` with no vehicle
over a_max means a jerk excess), then the number of scenarios with any vehicle over a_max.

``--decompose`` measures where the drivable LP's loss of travel time comes from (issue 21),
all with the heuristic's crossing order (deterministic; the reference is the paper's LP for
that order): ΔT of the LP with the start/stop rows at the whole limits (the lower bound
above), with them at the min-jerk shares, plus the ratio rows, plus the notch rows, all
rows (the default ``lp``, ``ordering="heuristic"``), and after the ``spline`` (its peak
|a| and status).

``--zones`` measures :func:`traffic_opt.drivable.drivable_plan` (the LP's ratio rows at the
whole a_max, the ``zone_spline`` smoother, the min-jerk shares only for the vehicles that
need them; issue 21) against the default drivable pair (``lp`` + ``spline``), both with the
heuristic's crossing order: ΔT against the paper's LP of that order, the vehicles over
a_max or j_max, the peaks relative to the limits, the LP solves and the wall time (one run).
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time

import numpy as np

import traffic_opt as to
from traffic_opt.errors import InfeasibleError

from ._timing import machine

A_RTOL = 1e-6
print = functools.partial(print, flush=True)  # progress of a long run

# "lp paper" is the paper's LP (the reference of every ΔT); "lp" is the default, with the
# kinematic rows.
PAPER_LP = {"kinematic": False}
FORMULATIONS = {
    "lp paper": ("lp", PAPER_LP),
    "lp paper+lex": ("lp", {**PAPER_LP, "lexicographic": True}),
    "lp": ("lp", {}),
    "lp lex": ("lp", {"lexicographic": True}),
    "nlp w=1": ("nlp", {"weight": 1.0}),
}
SMOOTHERS = ("paper", "spline")


def scenario(kind: str, n_agvs: int, seed: int | None = None):
    """``(name, problem, t_ref)``: one warehouse scenario and the mean travel time of its
    paper's LP (the reference of ΔT), or ``(name, None, why)`` when the heuristic's
    crossing order is infeasible (such a scenario says nothing about drivability)."""
    from traffic_opt.geometry import make_scenario

    name = f"{kind}-{n_agvs}" + ("" if seed is None else f" s{seed}")
    try:
        p = make_scenario(kind, n_agvs=n_agvs, **({} if seed is None else {"seed": seed}))
        p = p.to_problem()
        t_ref = to.solve(p, "lp", **PAPER_LP).mean_travel_time_s
    except (InfeasibleError, to.ProblemError) as exc:
        return name, None, str(exc).split(".")[0]
    return name, p, t_ref


def scenarios(n_agvs: int, n_random: int, max_seed: int = 20):
    """``(name, problem)`` pairs: the jam, then the first ``n_random`` feasible random seeds;
    and ``(name, why)`` of the skipped ones."""
    out, skipped = [], []
    for kind, seed in [("jam", None)] + [("random", s) for s in range(max_seed)]:
        if kind == "random" and sum(n.startswith("random") for n, _ in out) >= n_random:
            break
        name, p, why = scenario(kind, n_agvs, seed)
        if p is None:
            skipped.append((name, why))
        else:
            out.append((name, p))
    return out, skipped


def figures(plan) -> dict:
    over, pa, pj, jj = 0, 0.0, 0.0, 0.0
    for veh, tr in zip(plan.problem.vehicles, plan.trajectories):
        a = tr.peak_abs(2)
        pa, pj, jj = max(pa, a), max(pj, tr.peak_abs(3)), jj + tr.jerk_cost()
        if veh.a_max_mps2 is not None and a > veh.a_max_mps2 * (1 + A_RTOL):
            over += 1
    return {
        "T": plan.schedule.mean_travel_time_s,
        "over": over / plan.problem.n_vehicles,
        "peak_a": pa,
        "peak_j": pj,
        "jerk": jj,
    }


def drivable_lower_bound(problem) -> float:
    """Mean travel time below which no plan with the heuristic's crossing order can stay
    within a_max (and j_max): the paper's LP plus the necessary rows of
    :func:`formulations.kinematic_rows.necessary_kinematic_constraints`."""
    import scipy.sparse as sp

    from formulations import backends
    from formulations.backends import LinearProgram
    from formulations.kinematic_rows import necessary_kinematic_constraints
    from formulations.lp import order_lp
    from traffic_opt.precedence import heuristic_order

    prog = order_lp(problem, heuristic_order(problem))
    an, bn = necessary_kinematic_constraints(problem)
    a = sp.vstack([prog.a, an]).tocsr()
    b = np.concatenate((prog.row_hi, bn))
    lb = LinearProgram(prog.c, a, np.full(b.size, -np.inf), b, prog.lo, prog.hi)
    res = backends.solve(lb, "direct")
    if res.x is None:
        return float("nan")
    return float(prog.c @ res.x)


def decompose(n_agvs: int, n_random: int) -> None:
    """ΔT of the kinematic LP family by family (see the module docstring)."""
    import scipy.sparse as sp

    from formulations import backends
    from formulations.backends import LinearProgram
    from formulations.kinematic_rows import kinematic_constraints, necessary_kinematic_constraints
    from formulations.lp import order_lp
    from traffic_opt.precedence import heuristic_order

    cols = {"ends@1": None, "ends@share": ("ends",), "+ratio": ("ends", "ratio"),
            "+notch": ("ends", "notch"), "all rows": ("ends", "ratio", "notch")}
    print("ΔT % against the paper's LP, heuristic crossing order")
    print(f"{'scenario':<16} " + " ".join(f"{c:>10}" for c in cols)
          + f" {'+spline':>8} {'peak|a|':>8}  status")
    for kind, seed in [("jam", None)] + [("random", s) for s in range(n_random)]:
        name = f"{kind}-{n_agvs}" + ("" if seed is None else f" s{seed}")
        try:
            p = make_problem(kind, n_agvs, seed)
            order = heuristic_order(p)
        except (InfeasibleError, to.ProblemError) as exc:
            print(f"{name:<16} skipped: {str(exc).split('.')[0]}"[:120])
            continue
        prog = order_lp(p, order)
        base = backends.solve(prog, "direct")
        if base.x is None:
            print(f"{name:<16} skipped: the heuristic's order is infeasible")
            continue
        t_ref = float(prog.c @ base.x)
        out = []
        for parts in cols.values():
            ak, bk = (necessary_kinematic_constraints(p) if parts is None
                      else kinematic_constraints(p, parts=parts))
            b = np.concatenate((prog.row_hi, bk))
            lp = LinearProgram(prog.c, sp.vstack([prog.a, ak]).tocsr(),
                               np.full(b.size, -np.inf), b, prog.lo, prog.hi)
            res = backends.solve(lp, "direct")
            out.append(float("nan") if res.x is None else 100 * (prog.c @ res.x / t_ref - 1))
        try:
            pl = to.smooth(to.solve(p, "lp", ordering="heuristic"), "spline")
            f = figures(pl)
            tail = f"{100 * (f['T'] / t_ref - 1):8.2f} {f['peak_a']:8.3f}  {pl.status}"
        except (InfeasibleError, to.ProblemError) as exc:
            tail = f"failed: {str(exc).split('.')[0]}"
        print(f"{name:<16} " + " ".join(f"{v:10.2f}" for v in out) + f" {tail}")


def zones(n_agvs: int, n_random: int) -> None:
    """``drivable_plan`` against the default drivable pair (see the module docstring)."""
    from traffic_opt.drivable import drivable_plan, over_limits

    print("ΔT % against the paper's LP, heuristic crossing order; peaks / limits")
    print(f"{'scenario':<16} {'lower bd':>8} {'lp+spline':>9} {'over':>4} {'drivable':>9} "
          f"{'over':>4} {'a/a_max':>8} {'j/j_max':>8} {'LPs':>4} {'fallback':>8} {'s':>6}")
    for kind, seed in [("jam", None)] + [("random", s) for s in range(n_random)]:
        name = f"{kind}-{n_agvs}" + ("" if seed is None else f" s{seed}")
        try:
            p = make_problem(kind, n_agvs, seed)
            ref = to.solve(p, "lp", **PAPER_LP, ordering="heuristic").mean_travel_time_s
        except (InfeasibleError, to.ProblemError) as exc:
            print(f"{name:<16} skipped: {str(exc).split('.')[0]}"[:120])
            continue
        lb = 100 * (drivable_lower_bound(p) / ref - 1)
        default = to.plan(p, "lp", "spline", formulation_options={"ordering": "heuristic"})
        t0 = time.perf_counter()
        pl = drivable_plan(p)
        wall = time.perf_counter() - t0
        fig = pl.report.figures
        ra = max(fig["peak_abs_a_mps2"][v.id] / v.a_max_mps2 for v in p.vehicles)
        rj = max(fig["peak_abs_j_mps3"][v.id] / v.j_max_mps3 for v in p.vehicles)
        print(f"{name:<16} {lb:8.2f} {100 * (default.schedule.mean_travel_time_s / ref - 1):9.2f} "
              f"{over_limits(default).size:4d} "
              f"{100 * (pl.schedule.mean_travel_time_s / ref - 1):9.2f} "
              f"{over_limits(pl).size:4d} {ra:8.4f} {rj:8.4f} {pl.extra['drivable_rounds']:4d} "
              f"{pl.extra['drivable_fallback']!s:>8} {wall:6.2f}")


def make_problem(kind: str, n_agvs: int, seed: int | None):
    """One warehouse scenario's problem (``seed`` None for the jam)."""
    from traffic_opt.geometry import make_scenario

    sc = make_scenario(kind, n_agvs=n_agvs, **({} if seed is None else {"seed": seed}))
    return sc.to_problem()


def run_one(problem, form, fopts, smoother, repeats):
    def once():
        t0 = time.perf_counter()
        sched = to.solve(problem, form, **fopts)
        t1 = time.perf_counter()
        pl = to.smooth(sched, smoother)
        t2 = time.perf_counter()
        return pl, t1 - t0, t2 - t1, t2 - t0

    once()  # warm-up
    runs = [once() for _ in range(repeats)]
    fig = figures(runs[-1][0])
    fig["status"] = runs[-1][0].schedule.status.value
    for j, key in ((1, "step1"), (2, "step2"), (3, "cycle")):
        fig[key] = statistics.median(r[j] for r in runs)
    return fig


def sweep(sizes=(10, 20, 30), seeds: int = 12) -> None:
    """Robustness of the default ``lp`` (kinematic rows) + ``spline`` over many scenarios
    (untimed)."""
    cases = [("jam", n, None) for n in sizes] + [("random", n, s) for n in sizes
                                                 for s in range(seeds)]
    print(f"{'scenario':<16} {'ΔT %':>6} {'>a_max':>7} {'peak|a|':>8} {'peak|j|':>8}  status")
    n_run, n_over, n_jerk, dts = 0, 0, 0, []
    for kind, n, seed in cases:
        name, p, t_ref = scenario(kind, n, seed)
        why = t_ref if p is None else None
        if p is not None:
            try:
                pl = to.smooth(to.solve(p, "lp"), "spline")
            except (InfeasibleError, to.ProblemError) as exc:
                why = str(exc).split(".")[0]
        if why is not None:
            print(f"{name:<16} skipped: {why}"[:120])
            continue
        f = figures(pl)
        dt = 100 * (f["T"] / t_ref - 1)
        n_run += 1
        n_over += f["over"] > 0
        n_jerk += f["over"] == 0 and pl.status == "limits_exceeded"
        dts.append(dt)
        print(f"{name:<16} {dt:6.2f} {100 * f['over']:6.0f}% {f['peak_a']:8.3f} "
              f"{f['peak_j']:8.3f}  {pl.status}")
    if n_run:
        print(f"\n{n_run} scenarios: {n_over} with a vehicle over a_max, {n_jerk} more over j_max "
              f"only; ΔT {min(dts):.2f} … {max(dts):.2f} % (median {np.median(dts):.2f} %)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.drivability")
    ap.add_argument("--agvs", type=int, default=30)
    ap.add_argument("--random", type=int, default=3, help="number of random scenarios")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", nargs="*", default=None, help="formulation labels to run")
    ap.add_argument("--sweep", action="store_true",
                    help="robustness of the default lp + spline over many scenarios (untimed)")
    ap.add_argument("--seeds", type=int, default=12, help="random seeds per size (--sweep)")
    ap.add_argument("--decompose", action="store_true",
                    help="where the drivable LP's ΔT comes from, row family by family")
    ap.add_argument("--zones", action="store_true",
                    help="drivable_plan (zone_spline, rows at the whole a_max) against lp + spline")
    ns = ap.parse_args(argv)
    if ns.zones:
        print(machine())
        zones(ns.agvs, ns.random)
        return
    if ns.decompose:
        print(machine())
        decompose(ns.agvs, ns.random)
        return
    if ns.sweep:
        print(machine())
        sweep(seeds=ns.seeds)
        return
    if ns.quick:
        ns.random, ns.repeats = 1, 2
    print(machine())
    scen, skipped = scenarios(ns.agvs, ns.random)
    for name, why in skipped:
        print(f"skipped {name}: {why}")
    labels = ns.only or list(FORMULATIONS)
    head = (
        f"{'scenario':<16} {'formulation':<11} {'smoother':<7} {'T mean s':>9} {'ΔT %':>6} "
        f"{'>a_max':>7} {'peak|a|':>8} {'peak|j|':>8} {'∫j² fleet':>10} "
        f"{'step1 ms':>9} {'step2 ms':>9} {'cycle ms':>9}"
    )
    print(head)
    print("-" * len(head))
    summary: dict[tuple[str, str], list[dict]] = {}
    bounds = []
    for name, problem in scen:
        t_ref = None
        t_lb = drivable_lower_bound(problem)
        for label in labels:
            form, fopts = FORMULATIONS[label]
            for smoother in SMOOTHERS:
                try:
                    f = run_one(problem, form, fopts, smoother, ns.repeats)
                except Exception as exc:  # report, do not hide
                    print(f"{name:<16} {label:<11} {smoother:<7} failed: {exc}"[:150])
                    continue
                if t_ref is None and label == "lp paper":
                    t_ref = f["T"]
                dt = 100 * (f["T"] / t_ref - 1) if t_ref else float("nan")
                f["dT"] = dt
                summary.setdefault((label, smoother), []).append(f)
                print(
                    f"{name:<16} {label:<11} {smoother:<7} {f['T']:9.2f} {dt:6.2f} "
                    f"{100 * f['over']:6.0f}% {f['peak_a']:8.2f} {f['peak_j']:8.2f} "
                    f"{f['jerk']:10.3g} {1e3 * f['step1']:9.1f} {1e3 * f['step2']:9.1f} "
                    f"{1e3 * f['cycle']:9.1f}"
                )
        if t_ref:
            bounds.append((name, t_lb, 100 * (t_lb / t_ref - 1)))
            print(f"{name:<16} lower bound for any plan within a_max (heuristic order): "
                  f"T >= {t_lb:.2f} s, ΔT >= {bounds[-1][2]:.2f} %")
    if len(scen) > 1:
        print("\nmedians over the scenarios")
        print(head)
        for (label, smoother), fs in summary.items():
            med = {k: float(np.median([f[k] for f in fs]))
                   for k in ("T", "dT", "over", "peak_a", "peak_j", "jerk", "step1", "step2",
                             "cycle")}
            print(
                f"{'(median)':<16} {label:<11} {smoother:<7} {med['T']:9.2f} {med['dT']:6.2f} "
                f"{100 * med['over']:6.0f}% {med['peak_a']:8.2f} {med['peak_j']:8.2f} "
                f"{med['jerk']:10.3g} {1e3 * med['step1']:9.1f} {1e3 * med['step2']:9.1f} "
                f"{1e3 * med['cycle']:9.1f}"
            )


if __name__ == "__main__":
    main()
