"""``simulate``: closed-loop pallet missions driven by the receding-horizon TMS (Fig. 5).

Every option, the pipeline's names and every output path are checked before the first
mission starts. Disturbances are on by default (``--disturbances 0`` turns them off); the
console says so, and for every mission its ticks (failed ones, the longest), the peak
|a| and |j| planned and driven against the limits, and the vehicles' lag.

The vehicles are physical (within a_max/j_max, lagging behind a plan that asks for more;
``--ideal``: every plan executed exactly). One mission per fleet size and seed
(``--seeds``), serially or on Dask (``--workers``, ``--scheduler``); ``--compare`` runs the
default and the drivable TMS physically and the default ideally, with a ``pipeline`` column.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..errors import ProblemError
from .common import (
    EXIT_INCOMPLETE,
    EXIT_INVALID_PLAN,
    check_output_file,
    fleet_sizes,
    formulation_model,
    gif_file,
    integer,
    number,
    output_dir,
    renamed,
    smoother_model,
)

__all__ = ["add_parser", "run"]

DEFAULT_DISTURBANCES = 0.5  # events per vehicle and minute
FOOTPRINT_RADIUS_M = 0.6  # the TMS's and the monitor's (the TMS default)


def add_parser(sub) -> None:
    sm = sub.add_parser(
        "simulate", help="closed-loop TMS missions (the paper's Fig. 5)",
        description="Closed-loop pallet missions, one per fleet size, driven by the "
                    "receding-horizon TMS; writes missions.csv, positions.csv and fig5.png. "
                    "Exit 1 if the monitor saw a collision, 5 if a mission did not complete.")
    sm.add_argument("--agvs", type=fleet_sizes, default="1,2,3,4,5,6,8,10",
                    help="comma-separated fleet sizes, one mission each (default 1,2,3,4,5,6,8,10)")
    sm.add_argument("--pallets", type=integer(1), default=10, help="pallet tasks (default 10)")
    sm.add_argument("--seed", type=integer(0), default=0,
                    help="seed of tasks and disturbances (default 0)")
    sm.add_argument("--aisles", type=integer(1), default=10,
                    help="warehouse aisles (default 10)")
    sm.add_argument("--loading-gates", type=integer(1), default=4,
                    help="loading gates (default 4)")
    sm.add_argument("--pipeline", choices=("paper", "drivable"), default=None,
                    help="paper (default): the paper's lp without kinematic rows + the paper "
                         "smoother; drivable: TMS(pipeline='drivable'), lp with kinematic "
                         "rows + spline + continuation; --formulation/--smoother override "
                         "within it")
    sm.add_argument("--formulation", help="Step-1 formulation (default lp)")
    sm.add_argument("--smoother",
                    help="Step-2 smoother (default: the pipeline's, paper or spline)")
    sm.add_argument("--period", type=number(0, strict=True), default=1.0,
                    help="TMS period in s, a multiple of the 0.1 s step (default 1)")
    sm.add_argument("--drivable", action="store_true",
                    help="plans within a_max/j_max: lp with kinematic rows, the spline smoother "
                         "and TMS(continuation=True) (slower ticks, longer missions; a "
                         "disturbance can still make a vehicle brake harder); takes no other "
                         "--formulation or --smoother (--pipeline drivable does)")
    sm.add_argument("--seeds", type=seed_list, default=None,
                    help="comma-separated seeds, one mission per fleet size and seed (default: "
                         "--seed); missions.csv has a seed column, fig5.png the mean and spread")
    sm.add_argument("--workers", type=integer(1), default=None,
                    help="run the missions on a dask LocalCluster with this many workers "
                         "(default: serially here)")
    sm.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run the missions on the dask cluster at this address")
    sm.add_argument("--compare", action="store_true",
                    help="run the default TMS and the drivable one, both with physical "
                         "vehicles, and the default ideally executed (dashed): a pipeline "
                         "column in missions.csv and one line each in fig5.png")
    sm.add_argument("--ideal", action="store_true",
                    help="execute every plan exactly, whatever it asks (the paper's "
                         "simulation); default: physical vehicles within a_max/j_max, which "
                         "lag behind a plan that asks for more")
    sm.add_argument("--disturbances", type=number(0, strict=False),
                    default=DEFAULT_DISTURBANCES,
                    help=f"disturbance events per vehicle and minute (default "
                         f"{DEFAULT_DISTURBANCES:g}; 0: none)")
    sm.add_argument("--t-max", type=number(0, strict=True), default=3600.0,
                    help="time limit per mission, s (default 3600)")
    sm.add_argument("--out", required=True, type=output_dir,
                    help="output directory (created if missing)")
    sm.add_argument("--animate", type=gif_file,
                    help="also write a GIF of the largest fleet's mission")
    sm.set_defaults(run=run)


def seed_list(text: str) -> list[int]:
    """An argparse type: comma-separated seeds >= 0, without repeats, in the order given."""
    try:
        seeds = list(dict.fromkeys(int(x) for x in text.split(",") if x.strip()))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"seeds must be integers >= 0, got {text!r}")
    return seeds


def _pipelines(args) -> list[tuple[str, bool, bool]]:
    """The (pipeline label, drivable, ideal) runs of the options."""
    if not args.compare:
        return [("", args.pipeline == "drivable", args.ideal)]
    for option in ("drivable", "ideal"):
        if getattr(args, option):
            raise ProblemError("--compare runs both TMS variants and the ideal execution "
                               f"itself (drop --{option})", f"--{option}")
    return [("default", False, False), ("drivable", True, False), ("default", False, True)]


def _pipeline(args) -> tuple[str, str, str]:
    """(formulation, smoother, title label), checked; ``--drivable`` fixes lp + spline,
    ``--pipeline drivable`` defaults to them."""
    if args.drivable and args.pipeline == "paper":
        raise ProblemError("--drivable is --pipeline drivable (drop one of them)", "--drivable")
    if args.compare and args.pipeline is not None:
        raise ProblemError("--compare runs both pipelines itself (drop --pipeline)",
                           "--pipeline")
    args.pipeline = "drivable" if args.drivable else args.pipeline or "paper"
    if args.drivable and not args.compare:
        for option, given, needed in (("--formulation", args.formulation, "lp"),
                                      ("--smoother", args.smoother, "spline")):
            if given not in (None, needed):
                raise ProblemError(f"--drivable plans with {needed}, got {given!r} (drop "
                                   f"{option}, or drop --drivable)", option)
        formulation, smoother = "lp", "spline"
        label = "lp with kinematic rows + spline, continuation"
    elif args.pipeline == "drivable":
        formulation, smoother = args.formulation or "lp", args.smoother or "spline"
        label = ("lp with kinematic rows + spline, continuation"
                 if (formulation, smoother) == ("lp", "spline")
                 else f"drivable pipeline: {formulation} + {smoother}, continuation")
    else:
        formulation, smoother = args.formulation or "lp", args.smoother or "paper"
        label = f"{formulation} + {smoother}"
    formulation_model(formulation)
    smoother_model(smoother)
    return formulation, smoother, label


def run(args) -> int:
    import csv

    from tqdm.auto import tqdm

    from ..sim import POSITION_COLUMNS
    from ..sim.checks import check_gate_spacing
    from ..sim.sweep import MissionCase, build_mission, mission_figure, run_mission, run_missions

    sizes = args.agvs
    formulation, smoother, label = _pipeline(args)
    pipelines = _pipelines(args)
    seeds = args.seeds if args.seeds is not None else [args.seed]
    out = Path(args.out)
    if args.animate:
        try:
            check_output_file(args.animate, created=out)
        except argparse.ArgumentTypeError as exc:
            raise ProblemError(str(exc), "--animate") from None

    def case(n: int, seed: int, name: str, drivable: bool, ideal: bool) -> MissionCase:
        # --compare's drivable run is the drivable pipeline's own pair
        f, s = ("lp", "spline") if args.compare and drivable else (formulation, smoother)
        return MissionCase(n, seed, name, n_homes=sizes[-1], n_aisles=args.aisles,
                           n_loading_gates=args.loading_gates, pallets=args.pallets,
                           formulation=f, smoother=s, drivable=drivable,
                           period_s=args.period, footprint_radius_m=FOOTPRINT_RADIUS_M,
                           disturbances_per_min=args.disturbances, t_max_s=args.t_max,
                           ideal=ideal)

    cases = [case(n, seed, *p) for p in pipelines for n in sizes for seed in seeds]
    where = f"--agvs {sizes[-1]} with --aisles {args.aisles} and --loading-gates " \
            f"{args.loading_gates}"
    with renamed(n_aisles="--aisles", n_pallets="--pallets", n_homes="--loading-gates",
                 layout=where, period_s="--period", t_max_s="--t-max"):
        # the strictest checks (the largest fleet), before the first mission runs
        check_case = next(c for c in cases if c.n_agvs == sizes[-1])
        from ..sim import mission_layout

        check_gate_spacing(mission_layout(sizes[-1], n_aisles=args.aisles,
                                          n_loading_gates=args.loading_gates),
                           sizes[-1], FOOTPRINT_RADIUS_M)  # before the slow TMS
        check_sim, layout = build_mission(check_case)
    execution = "ideal execution (--ideal)" if args.ideal else "physical vehicles"
    if args.compare:
        label, execution = f"{label} vs drivable", "physical vehicles, and ideal (dashed)"
    print(f"simulate: {label}, {execution}, TMS period {args.period:g} s; {args.pallets} "
          f"pallets, {args.aisles} aisles, {args.loading_gates} loading gates, seed"
          f"{'s' if len(seeds) > 1 else ''} {','.join(map(str, seeds))}")
    if args.disturbances > 0:
        default = " (the default)" if args.disturbances == DEFAULT_DISTURBANCES else ""
        print(f"disturbances: {args.disturbances:g} events per vehicle and minute{default}; "
              "--disturbances 0 turns them off")
    else:
        print("disturbances: none")
    if args.workers or args.scheduler:
        where = args.scheduler or f"a LocalCluster of {args.workers} workers"
        print(f"running {len(cases)} missions on dask ({where})")
        results = run_missions(cases, workers=args.workers, scheduler=args.scheduler)
    else:
        results = (run_mission(c, progress=True) for c in cases)
    out.mkdir(parents=True, exist_ok=True)
    rows, last, failed = [], None, []
    head = ["pipeline"] * args.compare + ["n_agvs", "seed"]
    with open(out / "positions.csv", "w", newline="") as fh:
        pos = csv.writer(fh)
        pos.writerow([*head, *POSITION_COLUMNS])
        for c, result in tqdm(zip(cases, results), total=len(cases), desc="missions",
                              unit="run", disable=None):
            key = [c.pipeline] * args.compare + [c.n_agvs, c.seed]
            rows.append({**dict(zip(head, key)), **result.summary()})
            pos.writerows([(*key, *r) for r in result.positions])
            if last is None and c.n_agvs == sizes[-1]:
                last = result  # the animation's: the largest fleet, first pipeline and seed
            if args.compare or len(seeds) > 1:
                what = f"{c.pipeline} TMS, {'ideal' if c.ideal else 'physical'}, " \
                    if args.compare else ""
                tqdm.write(f"{what}seed {c.seed}:")
            for line in _mission_lines(result, check_sim.tms, args.pallets, args.t_max):
                tqdm.write(line)
            failed += [(c.n_agvs, r) for r in result.ticks if not r.ok]
    keys = list(rows[0])
    with open(out / "missions.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        w.writerows(rows)
    noise = f"disturbances {args.disturbances:g}/min" if args.disturbances > 0 else \
        "no disturbances"
    fig = mission_figure(rows, f"{args.pallets} pallets, {args.aisles} aisles, {label}, "
                               f"{noise}, seed{'s' * (len(seeds) > 1)} "
                               f"{','.join(map(str, seeds))}")
    fig.savefig(out / "fig5.png", dpi=150)
    print(f"wrote {out / 'missions.csv'}, {out / 'positions.csv'}, {out / 'fig5.png'}")
    if args.animate:
        from ..sim.animation import animate

        frames = animate(last, layout, args.animate)
        print(f"wrote {args.animate} ({frames} frames, {sizes[-1]} AGVs)")
    if failed:
        n_ticks = sum(r["failed_ticks"] for r in rows)
        n, first = failed[0]
        print(f"warning: {n_ticks} tick(s) failed (each kept the previous plan); the first, "
              f"{n} AGVs at t = {first.t_s:g} s: {first.message}", file=sys.stderr)
    if any(r["collisions"] for r in rows):
        return EXIT_INVALID_PLAN
    incomplete = [r["n_agvs"] for r in rows if not math.isfinite(r["mission_time_s"])]
    if incomplete:
        print(f"incomplete: {len(incomplete)} of {len(rows)} missions did not complete "
              f"(fleets of {', '.join(map(str, incomplete))} AGVs)", file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0


def _mission_lines(result, tms, n_pallets: int, t_max_s: float) -> list[str]:
    """What the console says about one mission: outcome and ticks, then peaks and limits."""
    s = result.summary()
    n = result.n_agvs
    if result.completed:
        outcome = f"mission {result.mission_time_s:.1f} s"
    elif result.ticks and result.ticks[-1].t_s < t_max_s - tms.period_s:
        outcome = f"mission incomplete (stopped after a deadlock at {result.ticks[-1].t_s:g} s)"
    else:
        outcome = f"mission incomplete within --t-max {t_max_s:g} s"
    tt = result.tick_times_s
    ticks = f"{len(result.ticks)} ticks, {result.failed_ticks} failed"
    if tt.size:
        ticks += f", median {s['median_tick_ms']:.1f} ms, longest {s['max_tick_ms']:.1f} ms"
    lines = [f"{n:3d} AGVs: {outcome}, {s['tasks_done']}/{n_pallets} pallets, "
             f"{s['collisions']} collisions, {s['deadlocks']} deadlocks; {ticks}"]
    peaks, over = [], {"planned": False, "driven": False}
    for symbol, unit, planned, driven, limit, name in (
            ("|a|", "m/s²", result.planned_peak_a_mps2, result.driven_peak_a_mps2,
             tms.a_max_mps2, "a_max"),
            ("|j|", "m/s³", result.planned_peak_j_mps3, result.driven_peak_j_mps3,
             tms.j_max_mps3, "j_max")):
        bound = f"{name} {limit:g}" if limit is not None else "no limit"
        peaks.append(f"{symbol} {_fmt(planned)} / {_fmt(driven)} {unit} ({bound})")
        if limit is not None:
            over["planned"] |= planned > limit * (1 + 1e-6)
            over["driven"] |= driven > limit * (1 + 1e-6)
    if math.isnan(result.planned_peak_a_mps2):
        held = "no tick planned a move"
    elif not any(over.values()):
        held = "within the limits"
    else:
        held = "over the limits " + " and ".join(
            [f"in the plans ({result.limits_exceeded_ticks} of {tt.size} ticks)"] *
            over["planned"] + ["when driven"] * over["driven"])
    lines.append(f"          peak planned / driven {', '.join(peaks)}: {held}")
    lines.append(f"          {result.execution} execution: lag mean {_fmt(s['mean_lag_s'])} s, "
                 f"max {_fmt(s['max_lag_s'])} s; samples over a_max {_share(s['a_over_share'])}"
                 f", over j_max {_share(s['j_over_share'])}; {s['within_limits_ticks']} ticks "
                 f"within the limits, {result.failed_ticks} failed; vehicle-ticks within "
                 f"the limits {_count_share(*result.vehicle_ticks)}")
    return lines


def _count_share(k: int, n: int) -> str:
    return f"{k} of {n}" + (f" ({100 * k / n:.1f} %)" if n else "")


def _share(x: float) -> str:
    return "-" if math.isnan(x) else f"{100 * x:.1f} %"


def _fmt(x: float) -> str:
    return "-" if math.isnan(x) else f"{x:.3g}"
