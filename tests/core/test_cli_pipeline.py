"""``simulate --pipeline paper|drivable`` (issue 21): one argument between the paper's pair
and the drivable loop, ``--formulation``/``--smoother`` overriding within a pipeline."""

from __future__ import annotations

from traffic_opt.cli import main

SIM = [
    "simulate",
    "--agvs",
    "1",
    "--pallets",
    "2",
    "--aisles",
    "4",
    "--seed",
    "1",
    "--t-max",
    "8",
    "--disturbances",
    "0",
]


def test_pipeline_drivable_runs_the_drivable_loop(tmp_path, capsys):
    # 4 s cannot finish the mission: exit 5 (incomplete), the plans within the limits
    assert main([*SIM, "--pipeline", "drivable", "--out", str(tmp_path / "a")]) == 5
    text = capsys.readouterr().out
    assert "lp with kinematic rows + spline, continuation" in text
    assert "(a_max 1)" in text and ": within the limits" in text


def test_smoother_overrides_within_the_drivable_pipeline(tmp_path, capsys):
    assert (
        main([*SIM, "--pipeline", "drivable", "--smoother", "paper", "--out", str(tmp_path / "b")])
        == 5
    )
    assert "drivable pipeline: lp + paper, continuation" in capsys.readouterr().out


def test_drivable_and_pipeline_paper_contradict(tmp_path, capsys):
    out = tmp_path / "c"
    assert main([*SIM, "--drivable", "--pipeline", "paper", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --drivable: ") and not out.exists()
