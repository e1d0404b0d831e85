"""``scenario {jam,random} -o problem.json``: a warehouse scenario as ``problem/1``;
``scenario random --map map.json``: random tasks between the locations of a map/1 roadmap
(e.g. one written by ``import-layout``)."""

from __future__ import annotations

from ..errors import ProblemError
from .common import integer, output_file, renamed

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    sc = sub.add_parser(
        "scenario", help="build a warehouse scenario and write problem.json",
        description="Build a warehouse scenario (the paper's Fig. 4 layout) and write its "
                    "traffic_opt.problem/1 file with the plane geometry.")
    sc.add_argument("kind", choices=("jam", "random"),
                    help="jam: every vehicle through the central aisles (deterministic); "
                         "random: seeded pallet tasks")
    sc.add_argument("--agvs", type=integer(1), default=10, help="vehicles (default 10)")
    sc.add_argument("--seed", type=integer(0),
                    help="seed of the random scenario (default 0; jam has none)")
    sc.add_argument("--map",
                    help="random: draw the tasks between the locations of this map/1 roadmap "
                         "instead of the warehouse's (see import-layout)")
    sc.add_argument("-o", "--output", required=True, type=output_file,
                    help="where to write the problem JSON")
    sc.set_defaults(run=run)


def run(args) -> int:
    from ..geometry import make_scenario

    if args.kind == "jam" and args.seed is not None:
        raise ProblemError("the jam scenario is deterministic; --seed is for random",
                           "--seed")
    seed = 0 if args.seed is None else args.seed
    extra = {}
    if args.map is not None:
        from ..geometry import Roadmap

        if args.kind == "jam":
            raise ProblemError("the jam builds its own warehouse; use 'random' with a map",
                               "--map")
        extra["roadmap"] = Roadmap.from_json(args.map)
    with renamed(n_agvs="--agvs", seed="--seed", kind="kind", roadmap="--map"):
        scenario = make_scenario(args.kind, n_agvs=args.agvs, seed=seed, **extra)
    problem = scenario.to_problem()
    problem.to_json(args.output)
    print(f"wrote {args.output}: {problem}")
    return 0
