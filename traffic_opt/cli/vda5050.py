"""``vda5050 {export,run,vehicles}``: VDA 5050 orders from a plan, the master control, and
simulated vehicles (see docs/vda5050.md)."""

from __future__ import annotations

import argparse
import logging
import sys

from ..errors import ProblemError
from .common import EXIT_INCOMPLETE, EXIT_INVALID_PLAN, integer, number, output_dir, read_file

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
    r = vsub.add_parser(
        "run",
        help="the master control: the TMS drives a fleet through an MQTT broker",
        description="Run the VDA 5050 master control against a broker: subscribe to the "
        "vehicles' state and connection, run the TMS every period, publish orders "
        "and order updates gate by gate (and cancelOrder for a vehicle that holds). "
        "The fleet is a warehouse scenario (the same options start simulated "
        "vehicles with 'vda5050 vehicles'). Exit 0 when every vehicle arrived, 5 "
        "when --t-max ran out first.",
    )
    _fleet_options(r)
    r.add_argument(
        "--period",
        type=number(0, strict=True),
        default=1.0,
        metavar="SECONDS",
        help="TMS period in s (default 1)",
    )
    r.add_argument(
        "--clearance",
        type=number(0, strict=False),
        default=0.0,
        metavar="SECONDS",
        help="clearance time of the TMS's problems in s (default 0: the gates keep "
        "the order; see docs/vda5050.md)",
    )
    r.set_defaults(run=run_master)
    s = vsub.add_parser(
        "vehicles",
        help="start simulated VDA 5050 vehicles of a warehouse scenario",
        description="Start one simulated VDA 5050 vehicle (an MQTT client) per vehicle of the "
        "scenario, at the start of its route: each accepts orders, drives its "
        "released base with the physical vehicle model (maxSpeed, a_max, j_max), "
        "publishes state and connection. Run 'vda5050 run' with the same scenario "
        "options as their master. Exit 0 when all arrived, 1 when the safety "
        "monitor saw a collision, 5 when --t-max ran out first.",
    )
    _fleet_options(s)
    s.add_argument(
        "--state-period",
        type=number(0, strict=True),
        default=0.5,
        metavar="SECONDS",
        help="state message period in s (default 0.5)",
    )
    s.set_defaults(run=run_vehicles)


def broker_address(text: str) -> tuple[str, int]:
    """An argparse type: ``HOST:PORT`` (``HOST`` alone: port 1883)."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, "1883"
    try:
        p = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}") from None
    if not host or not 0 < p < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT with a port 1-65535, got {text!r}")
    return host, p


broker_address.__name__ = "broker address"


def _fleet_options(p) -> None:
    p.add_argument(
        "--broker",
        type=broker_address,
        default=("127.0.0.1", 1883),
        metavar="HOST:PORT",
        help="the MQTT broker (default 127.0.0.1:1883)",
    )
    p.add_argument(
        "--scenario",
        choices=("jam", "random"),
        default="random",
        help="warehouse scenario of the fleet (default random)",
    )
    p.add_argument("--agvs", type=integer(1), default=4, help="vehicles (default 4)")
    p.add_argument("--seed", type=integer(0), default=0, help="seed of random (default 0)")
    p.add_argument(
        "--aisles",
        type=integer(2),
        default=None,
        help="aisles of the warehouse (default: the scenario's)",
    )
    p.add_argument(
        "--t-max",
        type=number(0, strict=True),
        default=600.0,
        metavar="SECONDS",
        help="stop after this long (default 600)",
    )
    p.add_argument(
        "--manufacturer",
        default="traffic_opt",
        help="the vehicles' manufacturer (topic level 3; default traffic_opt)",
    )
    p.add_argument(
        "--interface", default="uagv", help="the topic's interface name (level 1; default uagv)"
    )
    p.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="log every order and state decision (default: warnings only)",
    )


def fleet_scenario(args):
    """The scenario and ``{serialNumber: Itinerary}`` of the fleet options."""
    from ..geometry import make_scenario
    from ..tms import Itinerary
    from .common import renamed

    params = {} if args.aisles is None else {"n_aisles": args.aisles}
    with renamed(n_agvs="--agvs", seed="--seed", kind="--scenario", n_aisles="--aisles"):
        sc = make_scenario(args.scenario, n_agvs=args.agvs, seed=args.seed, **params)
    return sc, {vid: Itinerary((p,)) for vid, p in zip(sc.ids, sc.paths)}


def _logging(verbose: bool) -> None:
    logging.basicConfig(stream=sys.stderr, format="%(asctime)s %(name)s: %(message)s")
    logging.getLogger("traffic_opt.vda5050").setLevel(logging.INFO if verbose else logging.WARNING)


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


def _fleet(args):
    """The scenario, its itineraries and the order settings of ``vehicles`` and ``run``
    (logging set up; a bad setting is named by its option)."""
    from ..vda5050 import OrderSettings

    _logging(args.verbose)
    sc, its = fleet_scenario(args)
    try:
        settings = OrderSettings(manufacturer=args.manufacturer, interface=args.interface)
    except ProblemError as exc:
        raise ProblemError(exc.reason, f"--{exc.path}") from None
    return sc, its, settings


def run_vehicles(args) -> int:
    import time

    import numpy as np

    from ..sim import SafetyMonitor, VehicleLimits
    from ..vda5050 import Route
    from ..vda5050.vehicle import Fleet, SimulatedVehicle

    sc, its, settings = _fleet(args)
    limits = VehicleLimits(a_max_mps2=sc.a_max_mps2 or 1.0, j_max_mps3=sc.j_max_mps3 or 2.0)
    vehicles = [
        SimulatedVehicle(
            vid,
            Route.of_itinerary(vid, it),
            settings=settings,
            limits=limits,
            state_period_s=args.state_period,
        )
        for vid, it in its.items()
    ]
    monitor = SafetyMonitor(sc.footprint_radius_m)

    def watch(t, fleet):
        monitor.step(
            t,
            [v.serial for v in fleet.vehicles],
            np.array([v.route.point(v.body.s_m) for v in fleet.vehicles]),
        )

    fleet = Fleet(vehicles, on_step=watch)
    host, port = args.broker
    fleet.start(host, port)
    print(
        f"{len(vehicles)} simulated vehicles on {host}:{port} "
        f"({settings.interface}/v2/{settings.manufacturer}/...)"
    )
    try:
        while not fleet.arrived and fleet.t_s < args.t_max and fleet.error is None:
            time.sleep(0.2)
    finally:
        fleet.stop()
    if fleet.error is not None:
        raise fleet.error
    for v in vehicles:
        when = "did not arrive" if v.arrived_s is None else f"arrived at {v.arrived_s:.1f} s"
        print(f"{v.serial}: {when}")
    report = monitor.report()
    if report.collisions:
        c = report.collisions[0]
        print(
            f"collision: {c.vehicles[0]} and {c.vehicles[1]} at {c.t_start_s:.1f} s "
            f"({len(report.collisions)} in all)"
        )
        return EXIT_INVALID_PLAN
    print(f"no collision (least footprint distance {report.min_distance_m:.2f} m)")
    if not fleet.arrived:
        print(f"incomplete after {args.t_max:g} s")
        return EXIT_INCOMPLETE
    return 0


def run_master(args) -> int:
    from ..tms import TMS
    from ..vda5050.master import MasterControl

    sc, its, settings = _fleet(args)
    tms = TMS(
        sc.roadmap,
        clearance_time_s=args.clearance,
        period_s=args.period,
        footprint_radius_m=sc.footprint_radius_m,
        a_max_mps2=sc.a_max_mps2,
        j_max_mps3=sc.j_max_mps3,
    )
    host, port = args.broker
    master = MasterControl(tms, its, host=host, port=port, settings=settings)
    master.start()
    print(
        f"master control for {len(its)} vehicles on {host}:{port} "
        f"({settings.interface}/v2/{settings.manufacturer}/...)"
    )
    try:
        done = master.run(t_max_s=args.t_max)
    finally:
        master.stop()
    n_orders = sum(1 for t, _ in master.sent if t.endswith("/order"))
    n_ok = sum(r.ok for r in master.records)
    print(
        f"{n_orders} orders and updates sent, {len(master.received)} messages used, "
        f"{n_ok} of {len(master.records)} ticks planned"
    )
    if not done:
        missing = [v.serial for v in master.vehicles.values() if not v.arrived]
        print(f"incomplete after {args.t_max:g} s: {', '.join(missing)} did not arrive")
        return EXIT_INCOMPLETE
    print("every vehicle arrived")
    return 0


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
