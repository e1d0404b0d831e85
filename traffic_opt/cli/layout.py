"""``import-layout FILE -o map.json``: an openTCS plant model or a VDA LIF layout as map/1.

``FILE`` is an openTCS model (``.xml``) or a LIF document (``.json``); ``demo`` is the
openTCS Demo-01 plant model shipped with the package (CC-BY-4.0). The import report (counts,
kinks, dropped items, warnings) is printed; ``--lif`` also writes the roadmap back as LIF.
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from ..errors import ProblemError
from .common import output_file

__all__ = ["add_parser", "run"]


def _layout_file(text: str) -> str:
    if text == "demo":
        return text
    p = Path(text)
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"no file {text} (or 'demo' for the shipped Demo-01)")
    return text


_layout_file.__name__ = "layout file"


def add_parser(sub) -> None:
    sc = sub.add_parser(
        "import-layout",
        help="convert an openTCS or LIF layout to a map/1 file",
        description="Import an openTCS plant model (.xml) or a VDA LIF layout (.json) and "
        "write it as a traffic_opt.map/1 roadmap; print what was dropped and "
        "every warning about the original.",
    )
    sc.add_argument(
        "file", type=_layout_file, help="the layout file, or 'demo' for the shipped openTCS Demo-01"
    )
    sc.add_argument(
        "-o", "--output", required=True, type=output_file, help="where to write the map JSON"
    )
    sc.add_argument(
        "--format",
        choices=("auto", "opentcs", "lif"),
        default="auto",
        help="the layout's format (default: from the file name, .xml is openTCS)",
    )
    sc.add_argument(
        "--vehicle-type", help="LIF: the vehicle type whose edges to import (default: the only one)"
    )
    sc.add_argument("--layout", help="LIF: the layoutId to import (default: the only one)")
    sc.add_argument("--lif", type=output_file, help="also write the roadmap as LIF here")
    sc.set_defaults(run=run)


def run(args) -> int:
    from ..geometry import Roadmap, shipped_layout

    path = shipped_layout("Demo-01.xml") if args.file == "demo" else Path(args.file)
    kind = args.format
    if kind == "auto":
        kind = "opentcs" if path.suffix.lower() == ".xml" else "lif"
    if kind == "opentcs" and (args.vehicle_type or args.layout):
        raise ProblemError(
            "only for LIF layouts", "--vehicle-type" if args.vehicle_type else "--layout"
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the summary below lists every warning
        if kind == "opentcs":
            roadmap = Roadmap.from_opentcs(path, warn=False)
        else:
            try:
                roadmap = Roadmap.from_lif(
                    path, vehicle_type=args.vehicle_type, layout=args.layout, warn=False
                )
            except ProblemError as exc:
                if exc.path in ("vehicle_type", "layout"):
                    raise ProblemError(exc.reason, "--" + exc.path.replace("_", "-")) from None
                raise
    roadmap.to_json(args.output, indent=1)
    print(roadmap.import_report.summary())
    print(f"wrote {args.output}: {roadmap!r}")
    if args.lif:
        roadmap.to_lif(args.lif)
        print(f"wrote {args.lif} (LIF {roadmap.to_lif()['metaInformation']['lifVersion']})")
    return 0
