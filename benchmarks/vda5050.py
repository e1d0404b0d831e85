"""``python -m benchmarks.vda5050``: release slack and message sizes of VDA 5050 orders (issue 18).

On the 30-AGV jam (``make_scenario("jam", 30)``, ``lp`` + ``spline``), for each clearance
time the plan's release gates (:func:`traffic_opt.vda5050.release_gates`, latency allowance
0.5 s, braking at ``a_max``): how many, the share with a negative slack (the update arrives
after the vehicle must start braking for its gate), the least and the median slack, and the
mean travel time. Then the sizes of the messages as published (compact JSON): every
vehicle's first order and its updates, and a state message of the same vehicle at its start
(``nodeStates``/``edgeStates`` for its whole order, as the simulated vehicles send it), and
the rates at 30 AGVs with states at 2 Hz.

Sizes and counts are exact; no timing is measured here.
"""

from __future__ import annotations

import argparse
import json
import statistics

import numpy as np

import traffic_opt as to
from traffic_opt.geometry import make_scenario
from traffic_opt.vda5050 import OrderSettings, plan_orders, release_gates


def _state_like(order: dict) -> dict:
    """A state at the start of ``order``, shaped as the simulated vehicles send it."""
    n0 = order["nodes"][0]["nodePosition"]
    return {
        "headerId": 123456,
        "timestamp": "2026-12-17T21:00:00.000Z",
        "version": "2.1.0",
        "manufacturer": order["manufacturer"],
        "serialNumber": order["serialNumber"],
        "orderId": order["orderId"],
        "orderUpdateId": 0,
        "lastNodeId": order["nodes"][0]["nodeId"],
        "lastNodeSequenceId": 0,
        "distanceSinceLastNode": 0.123456,
        "nodeStates": [
            {"nodeId": n["nodeId"], "sequenceId": n["sequenceId"], "released": n["released"]}
            for n in order["nodes"][1:]
        ],
        "edgeStates": [
            {"edgeId": e["edgeId"], "sequenceId": e["sequenceId"], "released": e["released"]}
            for e in order["edges"]
        ],
        "driving": True,
        "paused": False,
        "newBaseRequest": False,
        "agvPosition": {
            "x": n0["x"],
            "y": n0["y"],
            "theta": n0["theta"],
            "mapId": "map",
            "positionInitialized": True,
        },
        "velocity": {"vx": 1.234567, "vy": 0.0, "omega": 0.0},
        "actionStates": [],
        "batteryState": {"batteryCharge": 100.0, "charging": False},
        "operatingMode": "AUTOMATIC",
        "errors": [],
        "safetyState": {"eStop": "NONE", "fieldViolation": False},
    }


def _size(msg: dict) -> int:
    return len(json.dumps(msg, separators=(",", ":")).encode())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.vda5050", description=__doc__)
    p.add_argument("--agvs", type=int, default=30)
    p.add_argument("--clearances", default="0,1,2,3", help="clearance times in s")
    p.add_argument("--state-hz", type=float, default=2.0)
    p.add_argument(
        "--messages-clearance",
        type=float,
        default=2.0,
        help="clearance of the plan whose messages are measured (default 2)",
    )
    args = p.parse_args(argv)
    settings = OrderSettings()
    print(
        f"jam, {args.agvs} AGVs, lp + spline, latency allowance {settings.latency_s} s, "
        "braking at a_max"
    )
    print(
        "| clearance (s) | gates | slack < 0 | least slack (s) | median slack (s) | "
        "mean travel time (s) |"
    )
    print("|---|---|---|---|---|---|")
    base = None
    plans = {}
    for c in (float(x) for x in args.clearances.split(",")):
        problem = make_scenario("jam", n_agvs=args.agvs, clearance_time_s=c).to_problem()
        plan = to.plan(problem)
        plans[c] = plan
        gates = release_gates(plan, settings)
        slack = np.array([g.slack_s for g in gates])
        tt = plan.schedule.mean_travel_time_s
        base = tt if base is None else base
        print(
            f"| {c:g} | {len(gates)} | {np.mean(slack < 0):.0%} | {slack.min():.2f} | "
            f"{np.median(slack):.2f} | {tt:.1f} ({100 * (tt / base - 1):+.1f} %) |"
        )
    mc = args.messages_clearance if args.messages_clearance in plans else max(plans)
    plan = plans[mc]
    orders, _ = plan_orders(plan, settings)
    first = [_size(m[0]) for m in orders.values()]
    updates = [_size(u) for m in orders.values() for u in m[1:]]
    states = [_size(_state_like(m[0])) for m in orders.values()]
    n_upd = [len(m) - 1 for m in orders.values()]
    horizon = float(plan.schedule.arrival_times_s.max())
    n = len(orders)
    print(f"\nmessages at {n} AGVs (clearance {mc:g} s), mission {horizon:.0f} s:")
    print(
        f"- first order: median {statistics.median(first) / 1e3:.1f} kB, max "
        f"{max(first) / 1e3:.1f} kB ({n} messages)"
    )
    print(
        f"- order updates: {sum(n_upd)} in all (median {statistics.median(n_upd):g} per "
        f"vehicle), median {statistics.median(updates) / 1e3:.1f} kB, max "
        f"{max(updates) / 1e3:.1f} kB"
    )
    order_bytes = sum(first) + sum(updates)
    print(
        f"- orders: {(n + sum(n_upd)) / horizon:.2f} messages/s, "
        f"{order_bytes / horizon / 1e3:.1f} kB/s averaged over the mission"
    )
    rate = n * args.state_hz
    print(
        f"- states at {args.state_hz:g} Hz: {rate:.0f} messages/s, at the start median "
        f"{statistics.median(states) / 1e3:.1f} kB each (shrinking as nodes are passed): "
        f"at most {rate * statistics.median(states) / 1e3:.0f} kB/s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
