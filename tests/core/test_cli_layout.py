"""``import-layout`` and ``scenario --map``: the shipped Demo-01 through the command line to
a verified plan; refusals name the element or the option (exit 2)."""

import json
from pathlib import Path

from jsonschema import Draft7Validator

import traffic_opt as to
from traffic_opt.cli import main
from traffic_opt.geometry import Roadmap
from traffic_opt.geometry.lif import lif_schema

LIF_EXAMPLES = (
    Path(__file__).resolve().parents[2] / ".." / "shared" / "interop" / "lif" / "examples"
)


def test_demo_to_a_verified_plan(tmp_path, capsys):
    m, lif = tmp_path / "map.json", tmp_path / "demo.lif.json"
    assert main(["import-layout", "demo", "-o", str(m), "--lif", str(lif)]) == 0
    out = capsys.readouterr().out
    assert "59 nodes, 75 lanes, 15 locations, 2 blocks" in out and "8 warnings" in out
    rm = Roadmap.from_json(m)
    assert (len(rm.nodes), len(rm.lanes), len(rm.blocks)) == (59, 75, 2)
    assert not list(Draft7Validator(lif_schema()).iter_errors(json.loads(lif.read_text())))
    p, plan = tmp_path / "p.json", tmp_path / "plan.json"
    assert main(["scenario", "random", "--agvs", "4", "--map", str(m), "-o", str(p)]) == 0
    problem = to.load_problem(p)
    assert problem.n_vehicles == 4 and problem.geometry is not None
    assert main(["solve", str(p), "-o", str(plan)]) == 0
    assert main(["verify", str(p), str(plan)]) == 0
    assert "distance" in capsys.readouterr().out


def test_refusals_name_the_element_or_option(tmp_path, capsys):
    m = tmp_path / "map.json"
    assert main(["import-layout", "demo", "-o", str(m)]) == 0
    capsys.readouterr()
    assert main(["scenario", "jam", "--map", str(m), "-o", str(tmp_path / "p.json")]) == 2
    assert "--map" in capsys.readouterr().err
    assert main(["import-layout", "demo", "--vehicle-type", "T", "-o", str(m)]) == 2
    assert "--vehicle-type: only for LIF" in capsys.readouterr().err
    assert main(["import-layout", str(tmp_path / "none.xml"), "-o", str(m)]) == 2
    if LIF_EXAMPLES.is_dir():
        ex17 = LIF_EXAMPLES / "example_17.lif.json"
        assert main(["import-layout", str(ex17), "-o", str(m)]) == 2
        assert "layouts[0].edges[0].vehicleTypeEdgeProperties[0].trajectory" in (
            capsys.readouterr().err
        )
        ex10 = LIF_EXAMPLES / "example_10.lif.json"
        assert main(["import-layout", str(ex10), "-o", str(m)]) == 2
        assert "--vehicle-type" in capsys.readouterr().err
        assert (
            main(["import-layout", str(ex10), "--vehicle-type", "Vehicle_Type_2", "-o", str(m)])
            == 0
        )
