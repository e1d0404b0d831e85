"""``vda5050 {export,run,vehicles}``: VDA 5050 orders from a plan, the master control, and
simulated vehicles (see docs/vda5050.md)."""

from __future__ import annotations

from .common import EXIT_INVALID_PLAN, number, output_dir, read_file

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    v = sub.add_parser(
        "vda5050",
        help="VDA 5050 2.1: orders from a plan, master control over MQTT",
        description="VDA 5050 2.1 (JSON over MQTT): export a plan as orders, run the master "
        "control against a broker, or start simulated vehicles.",
    )
    vsub = v.add_subparsers(dest="vda_command", required=True, parser_class=type(v))
    e = vsub.add_parser(
        "export",
        help="write a plan's orders and release gates into a directory",
        description="Write DIR/<serialNumber>.orders.json (the order and its updates, each "
        "releasing the base up to the next gate) and DIR/releases.json (when to "
        "send each update, and its planned slack). The problem needs its plane "
        "geometry; a plan that fails verification is refused (exit 1).",
    )
    e.add_argument("problem", help="traffic_opt.problem/1 JSON file (with geometry)")
    e.add_argument("plan", help="traffic_opt.plan/1 JSON file of that problem")
    e.add_argument(
        "--out",
        required=True,
        type=output_dir,
        metavar="DIR",
        help="directory to write into (created)",
    )
    _order_options(e)
    e.set_defaults(run=run_export)


def _order_options(p) -> None:
    p.add_argument(
        "--manufacturer",
        default="traffic_opt",
        help="the vehicles' manufacturer (topic level 3; default traffic_opt)",
    )
    p.add_argument(
        "--interface", default="uagv", help="the topic's interface name (level 1; default uagv)"
    )
    p.add_argument("--map-id", default="map", help="nodePosition.mapId (default map)")
    p.add_argument(
        "--deviation",
        type=number(0, strict=False),
        default=0.2,
        metavar="M",
        help="allowedDeviationXY of every node in m (default 0.2)",
    )
    p.add_argument(
        "--trajectory",
        action="store_true",
        help="give every edge a NURBS trajectory through the path",
    )
    p.add_argument(
        "--latency",
        type=number(0, strict=False),
        default=0.5,
        metavar="SECONDS",
        help="state-to-update latency allowance of the release slack (default 0.5)",
    )


def _settings(args):
    from ..vda5050 import OrderSettings

    return OrderSettings(
        manufacturer=args.manufacturer,
        interface=args.interface,
        map_id=args.map_id,
        deviation_xy_m=args.deviation,
        trajectory=args.trajectory,
        latency_s=args.latency,
    )


def run(args) -> int:
    return args.run(args)


def run_export(args) -> int:
    from ..plans import load_plan
    from ..problem import load_problem
    from ..vda5050 import write_export
    from ..verification import verify

    settings = _settings(args)
    problem = read_file(load_problem, args.problem)
    plan = read_file(load_plan, args.plan, problem)
    report = verify(problem, plan)
    if not report.ok:
        print(report.summary(max_lines=5, limits=False))
        print("refused: the plan fails verification; no orders written")
        return EXIT_INVALID_PLAN
    plan = plan.with_(report=report)
    files = write_export(plan, args.out, settings)
    print(
        f"wrote {len(files) - 1} order files and {files[-1]} "
        f"({problem.n_vehicles} vehicles, VDA 5050 2.1.0)"
    )
    return 0
