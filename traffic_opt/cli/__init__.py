"""Command line: ``python -m traffic_opt {demo,solve,verify,scenario,simulate,import-layout,
vda5050}``, also installed as the ``traffic-opt`` console script.

One module per subcommand (:mod:`.demo`, :mod:`.solve`, :mod:`.verify`, :mod:`.scenario`,
:mod:`.simulate`, :mod:`.layout` for ``import-layout``, :mod:`.vda5050`); what they share is
in :mod:`.common`. Every option and output path is checked before any work starts.

Exit codes
----------
0
    Done (a plan with limit exceedances, or from a fallback after a solver failure, is still
    a verified plan: the console says so).
1
    ``verify``: the plan has safety violations; ``simulate``: the monitor saw a collision;
    ``vda5050 export``: the plan fails verification; ``vda5050 vehicles``: a collision.
2
    Bad input: an option, an input file or an output path (one line on stderr, naming the
    option or the file and JSON field).
3
    A proven infeasibility (with its diagnosis).
4
    The solver failed and no verified fallback schedule could be built.
5
    ``simulate``: a mission did not complete (its ``--t-max`` ran out, or it was stopped
    after a deadlock) and no collision was seen; ``vda5050 run``/``vehicles``: a vehicle did
    not arrive within ``--t-max``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InfeasibleError, ProblemError, SolverError
from . import demo, layout, scenario, simulate, solve, vda5050, verify
from .common import (
    EXIT_BAD_INPUT,
    EXIT_INCOMPLETE,
    EXIT_INFEASIBLE,
    EXIT_INVALID_PLAN,
    EXIT_SOLVER,
    Parser,
)

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_INCOMPLETE",
    "EXIT_INFEASIBLE",
    "EXIT_INVALID_PLAN",
    "EXIT_SOLVER",
    "build_parser",
    "main",
]

_SUBCOMMANDS = (demo, solve, verify, scenario, simulate, layout, vda5050)


def build_parser() -> Parser:
    """The parser of every subcommand."""
    prog = "traffic-opt" if Path(sys.argv[0]).name == "traffic-opt" else "python -m traffic_opt"
    p = Parser(prog=prog,
               description="Minimum-time / minimum-jerk traffic management for AGV fleets.")
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for module in _SUBCOMMANDS:
        module.add_parser(sub)
    return p


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("traffic_opt")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "(not installed)"


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; returns the exit code (see the module notes)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0), or a usage error already printed (2)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    try:
        return args.run(args)
    except ProblemError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except InfeasibleError as exc:
        print(f"infeasible: {exc}", file=sys.stderr)
        return EXIT_INFEASIBLE
    except SolverError as exc:
        print(f"solver error: {exc}", file=sys.stderr)
        return EXIT_SOLVER
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # an output that vanished after the checks (disk full, ...)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: cannot write {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
