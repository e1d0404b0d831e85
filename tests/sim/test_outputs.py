"""What the simulation writes: no escape codes in a log, no float noise in the CSV files,
and a result whose repr is one line, not kB.

A progress bar drawn into a file that is not a terminal leaves ``\\r`` and ``\\x1b[`` in it;
tqdm's ``disable=None`` turns the bar off there. The clock ``n · dt`` with ``dt = 0.1 s``
gives ``3342 · 0.1 = 334.20000000000005``: written to the CSV files as ``334.2``.
"""

from __future__ import annotations

import contextlib
import io
import math
import re

import pytest

from traffic_opt.geometry import build_warehouse, segment_route, shortest_route
from traffic_opt.sim import SimConfig, Simulation, make_tasks, mission_layout
from traffic_opt.tms import Itinerary

ESCAPES = re.compile(r"\r|\x1b\[")
NOISE = re.compile(r"\d\.\d{7,}")  # more than 6 decimals


@pytest.fixture(scope="module")
def crossing():
    """Two vehicles whose routes cross once (as in test_simulation)."""
    rm = build_warehouse(n_aisles=6, n_gates=4).roadmap

    def seg(a, b):
        return Itinerary((segment_route(rm, shortest_route(rm, a, b)),))

    return rm, {"A": seg("g0", "a4.2"), "B": seg("g1", "a1.3")}


@pytest.fixture(scope="module")
def mission():
    layout = mission_layout(2, n_aisles=3, n_loading_gates=1)
    result = Simulation(layout, make_tasks(layout, 2, seed=1), 2).run()
    return layout, result


def test_csv_number_rounds_the_clock_noise_only():
    from traffic_opt.sim.outputs import csv_number, csv_row

    assert 3342 * 0.1 == 334.20000000000005
    assert csv_number(3342 * 0.1) == 334.2 and repr(csv_number(3342 * 0.1)) == "334.2"
    assert csv_number(12.3456789) == 12.345679
    assert csv_number(7) == 7 and isinstance(csv_number(7), int)
    assert math.isnan(csv_number(math.nan)) and csv_number(math.inf) == math.inf
    assert csv_row({"a": 0.1 + 0.2, "b": "x"}) == {"a": 0.3, "b": "x"}


def test_the_mission_row_and_the_position_log_hold_rounded_floats(mission):
    _, r = mission
    row = r.summary()
    for key, x in row.items():
        if isinstance(x, float) and math.isfinite(x):
            assert x == round(x, 6), (key, x)
    assert r.mission_time_s == round(r.mission_time_s, 9)  # the clock, not n * dt
    for k in r.tasks:  # events at t + dt were 22.200000000000003
        for x in (k.assigned_s, k.picked_s, k.done_s):
            assert x == round(x, 9), k
    assert r.positions
    for t, _vid, x, y, v, a, j, lag in r.positions:
        for value in (t, x, y, v, a, j, lag):
            assert value == round(value, 6)


def test_the_cli_csv_files_have_no_float_noise(tmp_path):
    from traffic_opt.cli import main

    out = tmp_path / "run"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["simulate", "--agvs", "1", "--pallets", "1", "--aisles", "3",
                     "--loading-gates", "1", "--seed", "1", "--disturbances", "0",
                     "--out", str(out)])
    assert code == 0
    for name in ("missions.csv", "positions.csv"):
        text = (out / name).read_text()
        assert not NOISE.search(text), (name, NOISE.search(text).group())
    assert not ESCAPES.search(err.getvalue())  # stderr is a StringIO: no bars


def test_no_progress_bar_escape_codes_when_stderr_is_not_a_terminal(crossing):
    rm, its = crossing
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        r = Simulation.from_itineraries(rm, its, config=SimConfig(record_every_s=2.0),
                                        progress=True).run()
    assert r.completed
    assert not ESCAPES.search(err.getvalue()), err.getvalue()[:200]


def test_the_scaling_benchmark_bar_is_plain_in_a_log():
    from benchmarks import scaling

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rows = scaling.sweep([("grid", [2])], ["lp"], [0], scaling.SerialExecutor(),
                             repeats=1, time_limit_s=5.0, smoother="none", segments=10,
                             progress=True)
    assert len(rows) == 1
    assert not ESCAPES.search(err.getvalue()), err.getvalue()[:200]


def test_a_sim_result_repr_is_short(mission):
    _, r = mission
    text = repr(r)
    assert "\n" not in text and len(text) < 600, len(text)  # was 26 kB: every task and tick
    assert "TickRecord" not in text and "TaskRecord" not in text
