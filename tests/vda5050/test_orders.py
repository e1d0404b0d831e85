"""Orders from a plan: the schemas (official and strict), the §6.6 rules, the mapping.

Expected values are derived by hand in the tests (a straight route, a route heading −x) or
from the plan itself by an independent route (the schedule's crossing order and speeds).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import traffic_opt as to
from traffic_opt.cli import main
from traffic_opt.errors import ProblemError
from traffic_opt.geometry import make_scenario
from traffic_opt.vda5050 import OrderSettings, Route, floor_speed, plan_orders, validate
from traffic_opt.vda5050.orders import order_message

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "interop" / "vda5050-2.1.0"
PACKAGED = Path(to.__file__).parent / "vda5050" / "schemas"


@pytest.fixture(scope="module")
def jam():
    """A 4-AGV jam (31 zones) planned with clearance 2 s, and its orders with NURBS."""
    problem = make_scenario("jam", n_agvs=4, clearance_time_s=2.0).to_problem()
    plan = to.plan(problem)
    assert plan.ok
    orders, gates = plan_orders(plan, OrderSettings(trajectory=True))
    return problem, plan, orders, gates


@pytest.mark.skipif(not SHARED.is_dir(), reason=f"the official files are not at {SHARED}")
@pytest.mark.parametrize(
    "name", ["order", "state", "connection", "instantActions", "visualization", "LICENSE"]
)
def test_vendored_files_are_the_official_ones(name):
    fname = "LICENSE.txt" if name == "LICENSE" else f"{name}.schema"
    assert (PACKAGED / fname).read_bytes() == (SHARED / fname).read_bytes()


def test_every_order_validates_official_and_strict(jam):
    _, _, orders, _ = jam
    n = 0
    for msgs in orders.values():
        for m in msgs:
            validate(m, "order")
            validate(m, "order", strict=True)
            json.dumps(m, allow_nan=False)  # no NaN or inf slips into the JSON
            n += 1
    assert n > 4  # updates were made


def test_strict_variant_rejects_a_misspelt_key_the_official_accepts(jam):
    m = json.loads(json.dumps(jam[2]["agv0"][0]))
    m["edges"][0]["maxSpeeed"] = m["edges"][0].pop("maxSpeed")
    validate(m, "order")  # the official schema lets it through (its known defect)
    with pytest.raises(ProblemError, match=r"order\.edges\[0\].*maxSpeeed"):
        validate(m, "order", strict=True)


def test_section_6_6_rules(jam):
    """edges = nodes − 1, consecutive sequence ids, base before horizon, one orderId,
    orderUpdateId counting up, every update stitched onto the last base node before it."""
    _, _, orders, _ = jam
    for vid, msgs in orders.items():
        assert len({m["orderId"] for m in msgs}) == 1
        assert [m["orderUpdateId"] for m in msgs] == list(range(len(msgs)))
        prev_base = None
        for m in msgs:
            nodes, edges = m["nodes"], m["edges"]
            assert m["serialNumber"] == vid
            assert len(edges) == len(nodes) - 1
            seq = [x["sequenceId"] for pair in zip(nodes, [*edges, None]) for x in pair if x]
            assert seq == list(range(seq[0], seq[0] + len(seq)))
            assert seq[0] % 2 == 0  # an order starts with a node
            for k, e in enumerate(edges):
                assert e["startNodeId"] == nodes[k]["nodeId"]
                assert e["endNodeId"] == nodes[k + 1]["nodeId"]
            released = [x["released"] for x in seq_items(nodes, edges)]
            n_base = sum(released)
            assert released == [True] * n_base + [False] * (len(released) - n_base)
            assert n_base % 2 == 1  # the base ends with a node
            if prev_base is not None:
                assert (nodes[0]["nodeId"], nodes[0]["sequenceId"]) == prev_base
            last = seq_items(nodes, edges)[n_base - 1]
            prev_base = (last["nodeId"], last["sequenceId"])
        assert all(x["released"] for x in seq_items(msgs[-1]["nodes"], msgs[-1]["edges"]))


def seq_items(nodes, edges):
    return [x for pair in zip(nodes, [*edges, None]) for x in pair if x]


def test_max_speed_is_the_step1_speed_rounded_down(jam):
    problem, plan, orders, _ = jam
    for i, vid in enumerate(problem.vehicle_ids):
        v = problem.vehicles[i]
        want = np.minimum(plan.schedule.vehicle_speeds(i), v.v_max_mps)
        got = np.array([e["maxSpeed"] for e in orders[vid][0]["edges"]])
        assert np.all(got <= v.v_max_mps) and np.all(got <= want)
        assert np.all(got > want - 1e-3 - 1e-12)
        lengths = np.array([e["length"] for e in orders[vid][0]["edges"]])
        np.testing.assert_allclose(lengths, v.length_m, atol=1e-6)


def test_gates_follow_the_schedules_crossing_order(jam):
    """For every zone (from the problem and the schedule's times, not from the gates): the
    vehicle that goes second gets no base past its entry node before the first one has
    reported its exit node."""
    problem, plan, orders, gates = jam
    times = plan.schedule.times_s[problem.conflict_time_indices()]
    for c, conflict in enumerate(problem.conflicts):
        seg = problem.conflict_segments[c]
        a_first = times[c, 0, 1] - times[c, 1, 0] <= times[c, 1, 1] - times[c, 0, 0]
        f = 0 if a_first else 1
        first, second = conflict.vehicles[f], conflict.vehicles[1 - f]
        entry, exit_node = seg[1 - f, 0], seg[f, 1] + 1
        msgs = orders[second]
        base_end = [max(n["sequenceId"] for n in m["nodes"] if n["released"]) // 2 for m in msgs]
        u = next(k for k, e in enumerate(base_end) if e > entry)  # first update past entry
        assert u > 0 and base_end[u - 1] <= entry
        gate = [g for g in gates if g.vehicle == second and g.node == base_end[u - 1]]
        assert gate and dict(gate[0].after).get(first, -1) >= exit_node


def test_nodes_by_hand():
    """A straight route along +x from (0, 0) to (3, 0), nodes at s = 0, 1, 3."""
    r = Route("v", [0.0, 1.0, 3.0], [0.7, 0.5], [0.0, 3.0], [0.0, 3.0], [0.0, 0.0])
    m = order_message(
        r,
        order_id="o",
        order_update_id=0,
        first_node=0,
        base_end=1,
        speeds_mps=[0.3, 0.9],
        header_id=7,
        settings=OrderSettings(trajectory=True),
    )
    validate(m, "order", strict=True)
    assert [
        (n["nodePosition"]["x"], n["nodePosition"]["y"], n["nodePosition"]["theta"])
        for n in m["nodes"]
    ] == [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (3.0, 0.0, 0.0)]
    assert [n["released"] for n in m["nodes"]] == [True, True, False]
    assert [(e["length"], e["maxSpeed"], e["released"]) for e in m["edges"]] == [
        (1.0, 0.3, True),
        (2.0, 0.5, False),
    ]
    assert m["edges"][1]["trajectory"] == {
        "degree": 1,
        "knotVector": [0.0, 0.0, 1.0, 1.0],
        "controlPoints": [{"x": 1.0, "y": 0.0, "weight": 1.0}, {"x": 3.0, "y": 0.0, "weight": 1.0}],
    }
    assert m["headerId"] == 7 and m["version"] == "2.1.0"


def test_theta_is_clamped_to_the_schema():
    """Heading −x: atan2(0, −1) = π, rounded to 3.141593, above the schema's 3.14159265359."""
    r = Route("v", [0.0, 2.0], [1.0], [0.0, 1.0, 2.0], [0.0, -1.0, -1.0], [0.0, 0.0, 1.0])
    assert r.node_theta_rad.tolist() == [3.14159265359, 1.570796]
    m = order_message(
        r, order_id="o", order_update_id=0, first_node=0, base_end=1, speeds_mps=[1.0], header_id=0
    )
    validate(m, "order", strict=True)


def test_floor_speed_rounds_down_never_up():
    got = floor_speed([0.3, 0.2999, 0.7, 0.0004, 1.0], [1.0, 1.0, 0.5, 1.0, 0.9995])
    assert got.tolist() == [0.3, 0.299, 0.5, 0.0004, 0.999]


def test_route_of_a_problem_without_geometry_is_an_error():
    problem = make_scenario("jam", n_agvs=2).to_problem()
    bare = to.Problem(problem.vehicles, problem.conflicts)
    with pytest.raises(ProblemError, match="geometry"):
        Route.of_problem(bare, "agv0")


def test_cli_export(tmp_path, capsys):
    problem = make_scenario("jam", n_agvs=2, clearance_time_s=2.0).to_problem()
    problem.to_json(tmp_path / "problem.json")
    to.plan(problem).to_json(tmp_path / "plan.json")
    out = tmp_path / "out"
    rc = main(
        [
            "vda5050",
            "export",
            str(tmp_path / "problem.json"),
            str(tmp_path / "plan.json"),
            "--out",
            str(out),
            "--manufacturer",
            "acme",
        ]
    )
    assert rc == 0, capsys.readouterr()
    for vid in problem.vehicle_ids:
        for m in json.loads((out / f"{vid}.orders.json").read_text()):
            validate(m, "order", strict=True)
            assert m["manufacturer"] == "acme"
    rel = json.loads((out / "releases.json").read_text())
    assert rel["format"] == "traffic_opt.vda5050-releases/1"
    # a bare problem (no geometry): one line naming the field, exit 2
    bare = json.loads((tmp_path / "problem.json").read_text())
    del bare["geometry"]
    (tmp_path / "bare.json").write_text(json.dumps(bare))
    rc = main(
        [
            "vda5050",
            "export",
            str(tmp_path / "bare.json"),
            str(tmp_path / "plan.json"),
            "--out",
            str(out),
        ]
    )
    assert rc == 2 and "geometry" in capsys.readouterr().err


def test_cli_export_refuses_a_plan_that_fails_verification(tmp_path, capsys):
    problem = make_scenario("jam", n_agvs=2, clearance_time_s=2.0).to_problem()
    problem.to_json(tmp_path / "problem.json")
    doc = to.plan(problem).to_json()
    doc["vehicles"][0]["speeds"] = [v * 3 for v in doc["vehicles"][0]["speeds"]]
    (tmp_path / "plan.json").write_text(json.dumps(doc))
    rc = main(
        [
            "vda5050",
            "export",
            str(tmp_path / "problem.json"),
            str(tmp_path / "plan.json"),
            "--out",
            str(tmp_path / "out"),
        ]
    )
    out = capsys.readouterr()
    assert rc == 1 and "refused" in out.out, out
    assert not (tmp_path / "out" / "agv0.orders.json").exists()
