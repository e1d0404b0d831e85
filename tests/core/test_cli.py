"""Command line: solve → plan.json → verify, exit codes, demo, scenario."""

import json

import pytest

import traffic_opt as to
from traffic_opt.cli import main
from traffic_opt.synthetic import crossing_lanes


@pytest.fixture()
def problem_file(tmp_path):
    p = crossing_lanes(4, n_segments=12, release_spread_s=3.0, seed=5)
    path = tmp_path / "problem.json"
    p.to_json(path)
    return path


@pytest.mark.parametrize("smoother", ["spline", "paper", "none"])
def test_solve_then_verify(problem_file, tmp_path, smoother, capsys):
    out = tmp_path / "plan.json"
    assert main(["solve", str(problem_file), "--smoother", smoother, "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "traffic_opt.plan/1"
    assert doc["smoother"] == smoother
    p = to.load_problem(problem_file)
    for vd, v in zip(doc["vehicles"], p.vehicles):
        assert len(vd["speeds"]) == v.n_segments
        assert len(vd["times"]) == v.n_segments + 1
        pieces = vd["trajectory"]
        assert pieces[0]["t0"] == pytest.approx(vd["times"][0])
        assert pieces[-1]["t1"] == pytest.approx(vd["times"][-1])
        assert all(len(piece["coeffs"]) == 6 for piece in pieces)
    assert len(doc["order"]) == p.n_conflicts
    assert main(["verify", str(problem_file), str(out)]) == 0
    assert "valid" in capsys.readouterr().out


def test_verify_rejects_a_tampered_plan(problem_file, tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["solve", str(problem_file), "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    # Make every vehicle drive at full speed everywhere: the zones now overlap and the
    # stored trajectories no longer match the speeds.
    p = to.load_problem(problem_file)
    for vd, v in zip(doc["vehicles"], p.vehicles):
        vd["speeds"] = v.v_max_mps.tolist()
    out.write_text(json.dumps(doc))
    capsys.readouterr()
    assert main(["verify", str(problem_file), str(out)]) == 1
    text = capsys.readouterr().out
    assert "violation" in text


def test_verify_bad_plan_file_exits_2(problem_file, tmp_path, capsys):
    bad = tmp_path / "plan.json"
    bad.write_text(json.dumps({"format": "traffic_opt.plan/1", "vehicles": [{"id": "x"}]}))
    assert main(["verify", str(problem_file), str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "vehicles" in err


def test_infeasible_exits_3(tmp_path, capsys):
    a = to.Vehicle("a", [1.0] * 10, [0.05] * 10, [1.0] * 10)
    b = to.Vehicle("b", [1.0] * 10, [0.9] * 10, [1.0] * 10)
    p = to.Problem((a, b), (to.Conflict(("a", "b"), ((4, 5), (5, 6))),))
    path = tmp_path / "p.json"
    p.to_json(path)
    assert main(["solve", str(path), "-o", str(tmp_path / "x.json")]) == 3
    assert "cannot slow down enough" in capsys.readouterr().err


def test_demo_runs_and_verifies(capsys):
    assert main(["demo", "--agvs", "4"]) == 0
    text = capsys.readouterr().out
    assert "verified: valid" in text and "agv4" in text
    # the default pipeline is drivable, the paper's is not
    assert "plan status: optimal" in text
    assert ("paper's pipeline (lp without kinematic rows, paper smoother): status "
            "limits_exceeded") in text


def test_solve_no_kinematic_is_the_papers_lp(tmp_path, capsys):
    p = crossing_lanes(4, n_segments=12, release_spread_s=3.0, seed=5, a_max_mps2=1.0)
    path, out = tmp_path / "problem.json", tmp_path / "plan.json"
    p.to_json(path)
    for flags, options in (([], {}), (["--no-kinematic"], {"kinematic": False})):
        assert main(["solve", str(path), *flags, "-o", str(out)]) == 0
        doc = json.loads(out.read_text())
        assert doc["objective"] == pytest.approx(to.solve(p, "lp", **options).objective)
    assert doc["objective"] < to.solve(p, "lp").objective  # the rows cost time here
    capsys.readouterr()
    assert main(["solve", str(path), "--no-kinematic", "--formulation", "qp",
                 "-o", str(out)]) == 2  # qp has no kinematic rows to leave out
    assert capsys.readouterr().err.startswith("error: --no-kinematic: qp has no kinematic rows")


def test_scenario_command_writes_a_problem(tmp_path):
    pytest.importorskip("traffic_opt.geometry")
    out = tmp_path / "jam.json"
    assert main(["scenario", "jam", "--agvs", "6", "-o", str(out)]) == 0
    p = to.load_problem(out)
    assert p.n_vehicles == 6 and p.geometry is not None
    assert main(["scenario", "nonsense", "-o", str(out)]) == 2


# ---- issue 16: an honest command line ------------------------------------------------------
# Every bad option or output path is one line on stderr, exit 2, naming the option, and is
# found before any work starts; failures that used to exit 0 now say why.

SIM = ["simulate", "--agvs", "1", "--pallets", "2", "--aisles", "4", "--seed", "1"]


def _one_error_line(capsys, *needles):
    """stderr is one ``error:`` line containing every needle, and stdout says nothing."""
    cap = capsys.readouterr()
    assert cap.err.count("\n") == 1 and cap.err.startswith("error: "), cap.err
    assert "Traceback" not in cap.err
    for needle in needles:
        assert needle in cap.err, (needle, cap.err)
    return cap


@pytest.fixture()
def limited_file(tmp_path):
    """Four vehicles with a_max = 1 m/s² and j_max = 2 m/s³ on crossing lanes."""
    p = crossing_lanes(4, n_segments=12, release_spread_s=3.0, seed=5, a_max_mps2=1.0,
                       j_max_mps3=2.0)
    path = tmp_path / "limited.json"
    p.to_json(path)
    return path


def test_solve_unknown_backend_is_a_usage_error(problem_file, tmp_path, capsys):
    """It used to exit 0 with ``lp[constructive] fallback`` and no reason."""
    out = tmp_path / "plan.json"
    assert main(["solve", str(problem_file), "--backend", "foo", "-o", str(out)]) == 2
    _one_error_line(capsys, "--backend", "'foo'", "direct", "highs")  # the known ones
    assert not out.exists()


def test_solve_backend_that_is_not_installed_is_a_usage_error(problem_file, tmp_path, capsys):
    import formulations.backends as backends

    out = tmp_path / "plan.json"
    # clp as on a machine without cylp: its module cannot be imported
    with backends.registered("clp", "no_such_module_cylp:solve", overwrite=True):
        assert main(["solve", str(problem_file), "--backend", "clp", "-o", str(out)]) == 2
    _one_error_line(capsys, "--backend", "'clp'", "not installed")
    assert not out.exists()


def test_solve_backend_the_formulation_does_not_take(problem_file, tmp_path, capsys):
    """qp and nlp drive IPOPT themselves; a name of the LP registry was silently replaced by
    the constructive fallback."""
    out = tmp_path / "plan.json"
    assert main(["solve", str(problem_file), "--formulation", "qp", "--backend", "highs",
                 "-o", str(out)]) == 2
    _one_error_line(capsys, "--backend", "ipopt", "'highs'")


def test_solve_says_why_it_fell_back(problem_file, tmp_path, capsys):
    """A real solver failure falls back to a verified plan (exit 0) and prints the reason."""
    import formulations.backends as backends
    from traffic_opt.schedule import Status

    def broken(program, *, time_limit_s=None, verbose=False):
        return backends.LinearResult(Status.ERROR, None, message="the pivots ran out")

    out = tmp_path / "plan.json"
    with backends.registered("broken", broken):
        assert main(["solve", str(problem_file), "--backend", "broken", "-o", str(out)]) == 0
    cap = capsys.readouterr()
    assert "fallback" in cap.out and "the pivots ran out" in cap.err
    assert cap.err.startswith("warning: ")
    assert json.loads(out.read_text())["status"] == "fallback"


@pytest.mark.parametrize("option", ["--smoother", "--formulation"])
def test_simulate_unknown_names_fail_before_the_first_tick(tmp_path, capsys, option):
    """They used to exit 0, print "mission nan s", and fail every tick."""
    out = tmp_path / "sim"
    assert main([*SIM, "--t-max", "5", option, "bogus", "--out", str(out)]) == 2
    _one_error_line(capsys, option, "'bogus'", "known:")
    assert not out.exists()  # nothing ran, nothing was written


class _BrokenSmoother:
    """A smoother that always fails (a registered one, so that the names are valid)."""

    @staticmethod
    def make():
        from traffic_opt.errors import SolverError
        from traffic_opt.smoothing import Smoother

        class Broken(Smoother):
            name = "broken"

            def smooth(self, schedule):
                raise SolverError("the smoother broke down")

        return Broken


def test_simulate_failed_ticks_are_reported_and_the_mission_exits_5(tmp_path, capsys):
    """Every tick fails (the smoother does): the vehicle never moves, so its 2 pallets (each
    5 s loading + 5 s unloading) cannot be done within 5 s: exit 5, and the console counts
    the failed ticks and gives the first one's reason. It used to say nothing and exit 0."""
    from traffic_opt import smoothing

    out = tmp_path / "sim"
    with smoothing.registered("broken", _BrokenSmoother.make()):
        code = main([*SIM, "--t-max", "5", "--smoother", "broken", "--out", str(out)])
    cap = capsys.readouterr()
    assert code == 5
    # ticks at t = 0, 1, ..., 5 s: six, all failed
    assert "mission incomplete" in cap.out and "6 ticks, 6 failed" in cap.out
    assert "warning: 6 tick(s) failed" in cap.err and "the smoother broke down" in cap.err
    assert "1 of 1 missions did not complete" in cap.err


def test_simulate_incomplete_mission_exits_5(tmp_path, capsys):
    """Two pallets need at least 2 × (5 s loading + 5 s unloading) of dwelling: not within
    --t-max 8 s. The mission used to exit 0."""
    out = tmp_path / "sim"
    assert main([*SIM, "--t-max", "8", "--smoother", "paper", "--disturbances", "0",
                 "--out", str(out)]) == 5
    cap = capsys.readouterr()
    assert "mission incomplete within --t-max 8 s, 0/2 pallets" in cap.out
    assert (out / "missions.csv").exists()  # the outputs are still written


@pytest.mark.parametrize("argv", [
    ["scenario", "jam", "--agvs", "2", "-o", "{missing}/x.json"],
    ["scenario", "jam", "--agvs", "2", "-o", "{dir}"],
    ["solve", "{problem}", "-o", "{missing}/x.json"],
    ["solve", "{problem}", "-o", "{dir}"],
    ["demo", "--agvs", "2", "-o", "{missing}/x.json"],
    ["demo", "--agvs", "2", "-o", "{dir}"],
])
def test_output_files_are_checked_up_front(problem_file, tmp_path, capsys, argv):
    """A missing directory or a directory as -o used to end in a traceback after the work."""
    names = {"missing": str(tmp_path / "missing"), "dir": str(tmp_path),
             "problem": str(problem_file)}
    assert main([a.format(**names) for a in argv]) == 2
    _one_error_line(capsys, "-o/--output")


def test_solve_does_not_overwrite_its_problem(problem_file, capsys):
    before = problem_file.read_text()
    assert main(["solve", str(problem_file), "-o", str(problem_file)]) == 2
    _one_error_line(capsys, "-o/--output", "would overwrite")
    assert problem_file.read_text() == before


def test_simulate_out_is_an_existing_file(problem_file, capsys):
    assert main([*SIM, "--t-max", "5", "--out", str(problem_file)]) == 2
    _one_error_line(capsys, "--out", "not a directory")


@pytest.mark.parametrize("name", ["nodir/m.gif", "m.mp4"])
def test_simulate_animate_path_is_checked_before_the_missions(tmp_path, capsys, name,
                                                              monkeypatch):
    """``--animate nodir/m.gif`` used to fail only after every mission had run."""
    monkeypatch.chdir(tmp_path)
    assert main([*SIM, "--t-max", "5", "--out", "sim", "--animate", name]) == 2
    _one_error_line(capsys, "--animate")
    assert not (tmp_path / "sim").exists()


def test_simulate_animate_into_the_out_directory_it_creates(tmp_path, capsys):
    """The README's form: the GIF goes into --out, which does not exist yet."""
    out = tmp_path / "new" / "sim"
    assert main([*SIM, "--t-max", "5", "--disturbances", "0", "--out", str(out),
                 "--animate", str(out / "m.gif")]) == 5  # 5 s: incomplete, as above
    assert (out / "m.gif").stat().st_size > 0


@pytest.mark.parametrize("argv, option", [
    (["solve", "{problem}", "--time-limit", "-1", "-o", "{plan}"], "--time-limit"),
    (["solve", "{problem}", "--time-limit", "0", "-o", "{plan}"], "--time-limit"),
    (["solve", "{problem}", "--time-limit", "nan", "-o", "{plan}"], "--time-limit"),
    (["demo", "--agvs", "0"], "--agvs"),
    (["demo", "--seed", "-1"], "--seed"),
    (["scenario", "random", "--agvs", "0", "-o", "{plan}"], "--agvs"),
    (["scenario", "random", "--seed", "-1", "-o", "{plan}"], "--seed"),
    (["scenario", "jam", "--seed", "3", "-o", "{plan}"], "--seed"),  # jam has no seed
    ([*SIM, "--pallets", "0", "--out", "{dir}"], "--pallets"),
    ([*SIM, "--pallets", "200", "--out", "{dir}"], "--pallets"),  # 16 storage locations
    ([*SIM[:2], "0", *SIM[3:], "--out", "{dir}"], "--agvs"),
    ([*SIM, "--aisles", "0", "--out", "{dir}"], "--aisles"),
    ([*SIM, "--loading-gates", "0", "--out", "{dir}"], "--loading-gates"),
    ([*SIM, "--period", "0", "--out", "{dir}"], "--period"),
    ([*SIM, "--period", "0.15", "--out", "{dir}"], "--period"),  # not whole 0.1 s steps
    ([*SIM, "--t-max", "-5", "--out", "{dir}"], "--t-max"),
    ([*SIM, "--disturbances", "-1", "--out", "{dir}"], "--disturbances"),
    ([*SIM, "--disturbances", "nan", "--out", "{dir}"], "--disturbances"),
    ([*SIM, "--seed", "-1", "--out", "{dir}"], "--seed"),
    ([*SIM, "--drivable", "--smoother", "paper", "--out", "{dir}"], "--smoother"),
])
def test_numeric_and_combined_options_are_checked(problem_file, tmp_path, capsys, argv,
                                                  option):
    """Each was accepted, gave nan figures, or named an internal parameter (n_vehicles,
    n_agvs, period_s, n_pallets) instead of the option."""
    names = {"problem": str(problem_file), "plan": str(tmp_path / "x.json"),
             "dir": str(tmp_path / "sim")}
    assert main([a.format(**names) for a in argv]) == 2
    _one_error_line(capsys, f"error: {option}")
    assert not (tmp_path / "sim").exists() and not (tmp_path / "x.json").exists()


def test_simulate_rejects_gates_closer_than_two_footprints(tmp_path, capsys):
    """30 homes and 4 loading gates on a 4-aisle wall: gates 0.65 m apart (footprint radius
    0.6 m), so parked neighbours "collided" and the run exited 1 as if the TMS were unsafe."""
    out = tmp_path / "sim"
    assert main(["simulate", "--agvs", "1,30", "--pallets", "2", "--aisles", "4",
                 "--t-max", "5", "--out", str(out)]) == 2
    _one_error_line(capsys, "--agvs 30 with --aisles 4", "1.20 m")
    assert not out.exists()  # found before the 1-AGV mission


def test_verify_names_the_bad_file(problem_file, tmp_path, capsys):
    plan = tmp_path / "plan.json"
    assert main(["solve", str(problem_file), "--smoother", "none", "-o", str(plan)]) == 0
    doc = json.loads(problem_file.read_text())
    doc["clearance_time"] = -1.0
    bad = tmp_path / "bad_problem.json"
    bad.write_text(json.dumps(doc))
    capsys.readouterr()
    assert main(["verify", str(bad), str(plan)]) == 2
    cap = _one_error_line(capsys, "clearance_time")
    assert cap.err.startswith(f"error: {bad}: ")
    doc = json.loads(plan.read_text())
    doc["vehicles"][0]["speeds"] = "fast"
    bad = tmp_path / "bad_plan.json"
    bad.write_text(json.dumps(doc))
    assert main(["verify", str(problem_file), str(bad)]) == 2
    cap = _one_error_line(capsys, "vehicles[0]")
    assert cap.err.startswith(f"error: {bad}: ")


def test_simulate_drivable_says_what_ran(tmp_path, capsys, monkeypatch):
    """fig5.png was titled "lp + paper" for --drivable, which runs lp with kinematic rows,
    the spline and the continuation; the console shows the peaks against the limits."""
    import traffic_opt.sim.sweep as sweep

    figures = []
    original = sweep.mission_figure

    def keep(*args, **kwargs):
        figures.append(original(*args, **kwargs))
        return figures[-1]

    monkeypatch.setattr(sweep, "mission_figure", keep)
    out = tmp_path / "sim"
    assert main([*SIM, "--t-max", "8", "--drivable", "--disturbances", "0",
                 "--out", str(out)]) == 5
    title = figures[0].axes[0].get_title()
    assert "spline" in title and "paper" not in title and "no disturbances" in title
    text = capsys.readouterr().out
    assert "lp with kinematic rows + spline, continuation" in text
    assert "disturbances: none" in text
    # the drivable plans keep a_max = 1 and j_max = 2 (TMS.drivable's vehicles)
    assert "(a_max 1)" in text and "(j_max 2)" in text and ": within the limits" in text


def test_simulate_console_shows_ticks_peaks_and_default_disturbances(tmp_path, capsys):
    """The paper's pipeline (the default lp + paper) is bang-bang: its plans exceed
    a_max = 1 m/s²; the console says so, that disturbances are on by default and how to
    turn them off, and the longest tick."""
    out = tmp_path / "sim"
    assert main([*SIM, "--t-max", "8", "--out", str(out)]) == 5
    text = capsys.readouterr().out
    assert "disturbances: 0.5 events per vehicle and minute (the default); " \
           "--disturbances 0 turns them off" in text
    assert "9 ticks, 0 failed" in text and "longest" in text  # ticks at t = 0, 1, ..., 8 s
    assert "peak planned / driven |a|" in text and "over the limits in the plans" in text


def _limit_lines(text):
    return [line for line in text.splitlines() if "exceeds its limit" in line]


@pytest.mark.parametrize("command", ["solve", "verify"])
def test_limit_exceedances_are_one_summary_line_unless_verbose(limited_file, tmp_path,
                                                               capsys, command):
    """The paper's pipeline on vehicles with limits: one line per exceedance (60 on the jam)
    used to be printed; now a summary line, and --verbose for the list."""
    plan = tmp_path / "plan.json"
    solve = ["solve", str(limited_file), "--no-kinematic", "--smoother", "paper",
             "-o", str(plan)]
    argv = solve if command == "solve" else ["verify", str(limited_file), str(plan)]
    assert main(solve) == 0
    capsys.readouterr()
    assert main(argv) == 0
    text = capsys.readouterr().out
    report = to.verify(to.load_problem(limited_file),
                       to.load_plan(plan, to.load_problem(limited_file)))
    n_over = len({v.vehicle for v in report.limit_violations})
    assert n_over >= 1
    assert _limit_lines(text) == []
    assert f"limits exceeded by {n_over} of 4 vehicles" in text and "--verbose" in text
    assert main([*argv, "--verbose"]) == 0
    assert len(_limit_lines(capsys.readouterr().out)) == len(report.limit_violations)


def test_usage_errors_are_one_line_and_return_2(capsys):
    """argparse's errors (usage + message, SystemExit) are one line and an exit code."""
    assert main(["scenario", "nonsense", "-o", "x.json"]) == 2
    _one_error_line(capsys, "kind", "'nonsense'")
    assert main(["solve"]) == 2
    _one_error_line(capsys, "-o/--output")


def test_readme_command_block_writes_each_file_before_reading_it():
    """The README's command block ran `solve problem.json` before the `scenario` line that
    writes problem.json. Files a line reads must be written by an earlier line."""
    import re
    import shlex
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    block = readme.split("## Command line", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    written = set()
    commands = [c for c in re.sub(r"\\\n", " ", block).splitlines() if c.strip()]
    assert len(commands) >= 5
    for line in commands:
        argv = shlex.split(line, comments=True)
        assert argv[:3] == ["python", "-m", "traffic_opt"] or argv[0] == "traffic-opt", line
        argv = argv[3:] if argv[0] == "python" else argv[1:]
        if argv[0] in ("solve", "verify"):
            n = 1 if argv[0] == "solve" else 2
            reads = [a for a in argv[1:] if not a.startswith("-")][:n]
            assert set(reads) <= written, (line, reads, written)
        for flag in ("-o", "--out"):
            if flag in argv:
                written.add(argv[argv.index(flag) + 1])
