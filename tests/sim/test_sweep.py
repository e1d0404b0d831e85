"""Sweeps of missions: serial and on a 2-worker Dask LocalCluster give the same missions."""

from __future__ import annotations

import pytest

from traffic_opt.sim.sweep import MissionCase, run_missions

pytest.importorskip("distributed")


def _cases():
    # 30 s of each mission (incomplete, which is as deterministic): a small, quick case
    common = dict(
        n_homes=2, n_aisles=3, n_loading_gates=1, pallets=1, t_max_s=30.0, record_every_s=None
    )
    return [MissionCase(2, seed, "default", **common) for seed in (0, 1)] + [
        MissionCase(1, 0, "ideal", ideal=True, **common)
    ]


@pytest.mark.slow  # a LocalCluster starts in ~40 s on a loaded machine
def test_missions_on_a_local_cluster_are_the_serial_missions():
    """Every mission is seeded: the two workers must return, in the order of the cases, the
    rows the serial runs in this process give (tick times aside, they are wall-clock)."""
    cases = _cases()
    serial = run_missions(cases)
    dask = run_missions(cases, workers=2)
    assert len(dask) == len(cases)
    clock = {"median_tick_ms", "max_tick_ms", "p90_tick_ms", "mission_time_s"}  # nan != nan
    for a, b, c in zip(serial, dask, cases):
        ra, rb = a.summary(), b.summary()
        assert {k: v for k, v in ra.items() if k not in clock} == {
            k: v for k, v in rb.items() if k not in clock
        }
        assert a.n_agvs == c.n_agvs and not a.completed and not b.completed
        assert a.execution == ("ideal" if c.ideal else "physical")


def test_cli_compare_with_seeds_writes_one_row_per_pipeline_size_and_seed(tmp_path):
    import pandas as pd

    from traffic_opt.cli import main

    out = tmp_path / "cmp"
    code = main(
        [
            "simulate",
            "--agvs",
            "1",
            "--pallets",
            "1",
            "--aisles",
            "3",
            "--loading-gates",
            "1",
            "--seeds",
            "0,1",
            "--disturbances",
            "0",
            "--compare",
            "--t-max",
            "10",
            "--out",
            str(out),
        ]
    )
    assert code == 5  # 10 s do not finish a mission: exit 5 says so
    m = pd.read_csv(out / "missions.csv")
    assert list(m.columns[:3]) == ["pipeline", "n_agvs", "seed"]
    got = sorted(zip(m.pipeline, m.execution, m.seed))
    assert got == sorted(
        (p, e, s)
        for p, e in (("default", "physical"), ("drivable", "physical"), ("default", "ideal"))
        for s in (0, 1)
    )
    pos = pd.read_csv(out / "positions.csv")
    assert list(pos.columns) == [
        "pipeline",
        "n_agvs",
        "seed",
        "t",
        "vehicle",
        "x",
        "y",
        "v",
        "a",
        "j",
        "lag_s",
    ]
    physical = pos[pos.pipeline == "drivable"]
    assert physical.a.abs().max() <= 1.0 + 1e-9 and (pos.lag_s >= 0).all()
    assert (out / "fig5.png").stat().st_size > 1000
    assert (
        main(["simulate", "--agvs", "1", "--compare", "--ideal", "--out", str(tmp_path / "x")]) == 2
    )
