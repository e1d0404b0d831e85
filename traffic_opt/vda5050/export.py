"""``vda5050 export``: a plan's orders, one file per vehicle, and its release gates.

For every vehicle ``DIR/<serialNumber>.orders.json`` holds the list of its order messages:
``orderUpdateId`` 0 releases the base up to the first gate, every further one the base up to
the next gate (stitched onto the last base node), the last one up to the end.
``DIR/releases.json`` says when to send each update: the ``lastNodeSequenceId`` that every
vehicle going first must have reported, and the planned slack (:func:`release_gates`).
"""

from __future__ import annotations

import json
from pathlib import Path

from .orders import DEFAULTS, Gate, OrderSettings, base_ends, order_message, release_gates
from .route import Route

__all__ = ["plan_orders", "write_export"]


def plan_orders(plan, settings: OrderSettings = DEFAULTS) -> tuple[dict, list[Gate]]:
    """``({serialNumber: [order, update 1, ...]}, gates)`` of a verified plan whose problem
    has its plane geometry (the node positions come from it)."""
    problem, sched = plan.problem, plan.schedule
    gates = release_gates(plan, settings)
    out = {}
    for i, vid in enumerate(problem.vehicle_ids):
        route = Route.of_problem(problem, vid)
        speeds = sched.vehicle_speeds(i)
        first, msgs = 0, []
        for u, end in enumerate(base_ends(route, gates)):
            msgs.append(
                order_message(
                    route,
                    order_id=f"{vid}-order",
                    order_update_id=u,
                    first_node=first,
                    base_end=end,
                    speeds_mps=speeds,
                    header_id=u,
                    settings=settings,
                )
            )
            first = end
        out[vid] = msgs
    return out, gates


def write_export(plan, out_dir, settings: OrderSettings = DEFAULTS) -> list[Path]:
    """Write the orders and ``releases.json`` into ``out_dir`` (created); returns the files."""
    orders, gates = plan_orders(plan, settings)
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    files = []
    for vid, msgs in orders.items():
        p = d / f"{vid}.orders.json"
        p.write_text(json.dumps(msgs, indent=1) + "\n", encoding="utf-8")
        files.append(p)
    updates = {vid: 0 for vid in orders}
    rows = []
    for g in gates:
        updates[g.vehicle] += 1
        rows.append(
            {
                "serialNumber": g.vehicle,
                "orderUpdateId": updates[g.vehicle],
                "gateNodeSequenceId": 2 * g.node,
                "after": [{"serialNumber": a, "lastNodeSequenceId": 2 * x} for a, x in g.after],
                "planned_entry_s": round(g.entry_s, 3),
                "planned_exit_first_s": round(g.exit_s, 3),
                "planned_slack_s": round(g.slack_s, 3),
            }
        )
    p = d / "releases.json"
    p.write_text(
        json.dumps(
            {
                "format": "traffic_opt.vda5050-releases/1",
                "latency_s": settings.latency_s,
                "releases": rows,
            },
            indent=1,
        )
        + "\n",
        encoding="utf-8",
    )
    files.append(p)
    return files
