"""odin compare: the scenario list, the tuning's equal budget and the paper's admissibility in
it, the metrics' definitions by hand, the far starts, and the command end to end on a reduced
set (two contenders, one scenario, a few seconds)."""
import dataclasses
import json
import math
import pathlib

import numpy as np
import pytest

from odin import cli, compare, params


def test_each_scenario_changes_only_what_it_names():
    b = compare.base()
    mission = {"reference", "solver"}   # the mission's reference inputs and its duration
    groups = {"nominal": set(), "noise": {"sensors"}, "ts50": {"controller", "solver"},
              "limits": {"actuators"}, "loads_out": {"loads"},
              "model+20": {"model_error"}, "model-20": {"model_error"},
              "waves": {"solver", "sea"}, "lawnmower": mission,
              "lawnmower_noise": mission | {"sensors"},
              "lawnmower_limits": mission | {"actuators"}}
    assert set(groups) == set(compare.SCENARIOS)
    for name in compare.SCENARIOS:
        s, plan = compare.scenario_of(name, b)
        assert (plan is not None) == (name in compare.MISSION_SCENARIOS)
        changed = {g for g in ("sensors", "controller", "solver", "actuators", "loads",
                               "model_error", "sea", "gains", "reference", "initial")
                   if getattr(s, g) != getattr(b, g)}
        assert changed == groups[name], name
    s = compare.SCENARIOS["loads_out"][1](b)
    lo, hi = s.bounds.lo_hi()
    assert all(v > h for v, h in zip((s.loads.tau_Eu, s.loads.tau_Ev, s.loads.tau_Er), hi))
    assert compare.SCENARIOS["ts50"][1](b).controller.sample_time == 0.05


def test_the_survey_is_the_shipped_one_and_only_its_duration_changes_the_solver():
    from odin import mission
    _, m = mission.load_scenario(pathlib.Path(__file__).parents[1] / "scenarios/survey.toml")
    assert compare.survey() == m
    b = compare.base()
    s, plan = compare.scenario_of("lawnmower", b)
    # the guidance runs at the controller's sample time; the run ends with the loiter
    assert plan.settings["guidance_period"] == b.controller.sample_time
    assert dataclasses.replace(s.solver, t_final=b.solver.t_final) == b.solver
    assert s.solver.t_final == pytest.approx(plan.t_reach[-1] + m.loiter_time, abs=0.03)


class _Plan:
    """The parts of odin.mission.Plan the cross-track error reads."""
    def __init__(self, wps, t, leg, t_reach):
        self.waypoints = np.array(wps, float)
        self.t, self.leg, self.t_reach = np.array(t, float), np.array(leg), t_reach
        self.settings = {"acceptance_radius": 1.0}


def test_cross_track_by_hand():
    # legs (0, 0) -> (10, 0) (east: left is +y), (10, 0) -> (10, 10) (north: left is -x),
    # (10, 10) -> (4, 2) (length 10, direction (-0.6, -0.8): left is (0.8, -0.6)); the
    # reference's leg changes at t = 2, 4 and 6 (loiter after)
    p = _Plan([(0, 0), (10, 0), (10, 10), (4, 2)], [0, 1, 2, 3, 4, 5, 6, 7],
              [0, 0, 1, 1, 2, 2, 3, 3], [2.0, 4.0, 6.0])
    t = [0.0, 1.5, 2.0, 3.999, 4.0, 5.0, 6.5]
    x = [3.0, 12.0, 11.0, 8.5, 10.0, 7.0, 0.0]
    y = [1.0, -2.0, 50.0, 3.0, 10.0, 6.0, 0.0]
    e, leg = compare.cross_track(t, x, y, p)
    # by hand: +1, -2 (right of the east leg), -1, +1.5 (left of the north leg is x < 10),
    # leg 2: (10, 10) itself 0; (7, 6) - (10, 10) = (-3, -4) lies on the leg: 0; loiter NaN
    assert list(leg) == [0, 0, 1, 1, 2, 2, 3]
    assert np.allclose(e[:6], [1.0, -2.0, -1.0, 1.5, 0.0, 0.0], atol=1e-12)
    assert math.isnan(e[6])
    # a point off leg 2: (4, 2) + 5 (0.8, -0.6) = (8, -1) is 5 m to its left
    e2, _ = compare.cross_track([5.0], [8.0], [-1.0], p)
    assert e2[0] == pytest.approx(5.0)


def test_mission_metrics_by_hand():
    p = _Plan([(0, 0), (10, 0), (10, 10)], [0, 1, 2, 3, 4], [0, 0, 1, 1, 2], [2.0, 4.0])
    t = np.arange(5.0)
    xp = np.array([[0, 3, 0], [9.5, 1, 0], [11, 0.5, 0], [8, 9.7, 0], [30, 30, 0]], float)
    ref = np.array([[0, 0], [5, 0.5], [10, 0], [10.5, 5], [30, 30]], float)
    r = type("R", (), dict(t=t, xp=xp, ref=ref))
    m = compare.mission_metrics(r, p)
    # cross-track on the legs: 3, 1 (leg 0), -1, 2 (leg 1); after leg 0: -1, 2
    assert m["xtrack_rms"] == pytest.approx(math.sqrt((9 + 1 + 1 + 4) / 4))
    assert m["xtrack_rms_after_leg0"] == pytest.approx(math.sqrt(5 / 2))
    assert m["xtrack_peak_after_leg0"] == pytest.approx(2.0)
    # (9.5, 1) is within 1 m of (10, 0)? |(-0.5, 1)| = 1.118: no; (8, 9.7): |(-2, -0.3)|: no
    assert m["waypoints_reached"] == 0
    # the reference's: 0, 0.5 (leg 0), 0, -0.5 (leg 1); the vehicle's less the reference's
    # after leg 0: -1 - 0, 2 - (-0.5)
    assert m["xtrack_rms_reference"] == pytest.approx(math.sqrt((0 + 0.25 + 0 + 0.25) / 4))
    assert m["xtrack_rms_vs_reference"] == pytest.approx(math.sqrt((1 + 6.25) / 2))
    r.xp[1, 1] = 0.5       # now |(-0.5, 0.5)| = 0.707 <= 1: the first circle entered
    assert compare.mission_metrics(r, p)["waypoints_reached"] == 1


def test_every_contender_flies_a_short_mission_on_the_same_reference():
    """Two legs, output feedback, Ts = 50 ms: each contender completes the run and enters both
    acceptance circles; all read the same reference, that of the mission's reference vehicle
    (odin.mission's own RK4 of (9) under its guidance), and the cross-track error of the
    paper's run equals odin.mission.report's on the same positions."""
    from odin import mission
    from odin.baselines import loop
    b = compare.base(Ts=0.05)
    m = mission.Mission(waypoints=((0.0, 0.0), (30.0, 0.0), (30.0, 20.0)), loiter_time=5.0)
    s, plan = mission.apply(b, m)
    refs = {}
    for name, spec in compare.CONTENDERS.items():
        r, s_run, lib = compare.run_one(spec, spec.start, s)
        assert r.complete and r.t[-1] == pytest.approx(s.solver.t_final), name
        mm = compare.mission_metrics(r, plan)
        assert mm["waypoints_reached"] == 2, name
        assert 0 < mm["xtrack_rms"] < 10 and mm["xtrack_peak_after_leg0"] < 10, (name, mm)
        refs[name] = r.ref
        if name == "paper":
            rep = mission.report(loop.diagnostics(lib, r), plan)["summary"]
            assert mm["xtrack_rms"] == pytest.approx(rep["cross_track_rms_m"], rel=1e-12)
            assert mm["xtrack_rms_after_leg0"] == pytest.approx(
                rep["cross_track_rms_after_first_leg_m"], rel=1e-12)
            assert mm["xtrack_rms_reference"] == pytest.approx(
                rep["reference_cross_track_rms_m"], rel=1e-12)
    for name in refs:
        assert np.array_equal(refs[name], refs["paper"]), name
    # the loop's reference at t_k = k Ts against the plan's at its guidance samples (the same
    # instants: the guidance runs at the controller's sample time)
    n = len(refs["paper"])
    assert len(plan.t) == n and np.allclose(plan.t, r.t, atol=1e-9)
    assert np.max(np.abs(refs["paper"][:, :6] - plan.ref[:, :6])) < 1e-6


def test_a_mission_the_reference_cannot_fly_is_a_refused_row(monkeypatch):
    from odin import mission
    # the reference turns too wide for a 12-m second leg: it misses waypoint 2 by 6 m
    monkeypatch.setattr(compare, "survey", lambda: mission.Mission(
        waypoints=((0.0, 0.0), (15.0, 0.0), (15.0, 12.0))))
    tuned = {"pid-los": {"values": compare.CONTENDERS["pid-los"].start}}
    rows, *_ = compare.compare(compare.base(Ts=0.05), ["pid-los"], ["lawnmower"], 0, 0, 0,
                               log=lambda *a: None, tuned=tuned)
    assert len(rows) == 1 and rows[0]["status"].startswith(
        "refused: mission: the reference did not reach waypoint 2")


def test_settling_time_by_hand():
    t = np.arange(6.0)
    assert compare.settling_time(t, [5, 3, 0.2, 0.05, 0.01, 0.0], 0.1) == 3.0
    assert compare.settling_time(t, [5, 0.01, 0.2, 0.05, 0.01, 0.0], 0.1) == 3.0
    assert compare.settling_time(t, [0.0] * 6, 0.1) == 0.0
    assert math.isnan(compare.settling_time(t, [0, 0, 0, 0, 0, 0.5], 0.1))


def test_far_starts_lie_in_the_disc_and_repeat_per_seed():
    a = compare.far_starts(200, 7)
    assert np.all(np.hypot(a[:, 0], a[:, 1]) <= compare.MC_RADIUS)
    assert np.all(np.abs(a[:, 2]) <= math.pi)
    assert np.array_equal(a, compare.far_starts(200, 7))
    assert not np.array_equal(a, compare.far_starts(200, 8))
    # uniform in the disc: the fraction within half the radius is a quarter
    assert abs(np.mean(np.hypot(a[:, 0], a[:, 1]) < compare.MC_RADIUS / 2) - 0.25) < 0.1


def test_paper_gains_that_violate_47_are_infeasible_in_the_tuning():
    s = compare.training(compare.base(t_final=1.0))
    v = dict(compare.CONTENDERS["paper"].start, k2=2000.0)   # (47): |(2000 + 281, ...)| > 1875
    with pytest.raises(params.ParameterError, match="47"):
        params.validate(s.replace(gains={"k21": 2000.0, "k22": 2000.0}))
    assert compare.objective(compare.CONTENDERS["paper"], v, s)[0] == compare.INFEASIBLE


def test_every_contender_gets_the_same_budget_and_never_worse_than_its_start():
    pytest.importorskip("scipy", reason="the tuning needs SciPy (extra compare)")
    s = compare.training(compare.base(t_final=2.0, Ts=0.05))
    for name in ("paper", "pid-los"):
        values, best, start, used = compare.tune(compare.CONTENDERS[name], s, 4,
                                                 log=lambda *a: None)
        assert used == 4
        assert best <= start
        assert set(values) == set(compare.CONTENDERS[name].start)


def test_odin_compare_reduced_end_to_end(tmp_path, capsys):
    pytest.importorskip("scipy", reason="the tuning needs SciPy (extra compare)")
    out = tmp_path / "cmp"
    argv = ["compare", "--budget", "1", "-n", "1", "--scenarios", "nominal",
            "--contenders", "paper,pid-los", "--t-final", "3", "--sample-time", "0.05",
            "--out", str(out)]
    assert cli.main(argv) == 0
    rows = (out / "comparison.csv").read_text().splitlines()
    assert rows[0].split(",") == list(compare.COLUMNS)
    assert len(rows) == 3 and all(r.split(",")[2] == "ok" for r in rows[1:])
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["budget"] == 1 and meta["complete"]
    assert set(meta["files"]) >= {"comparison.csv", "montecarlo.csv", "tuned.json",
                                  "comparison_errors.png", "comparison_metrics.png"}
    assert len((out / "montecarlo.csv").read_text().splitlines()) == 3
    paper_row = dict(zip(compare.COLUMNS, rows[1].split(",")))
    assert paper_row["contender"] == "paper" and math.isfinite(float(paper_row["J_72"]))


@pytest.mark.parametrize("argv, words", [
    (["compare", "--scenarios", "bogus"], "--scenarios: unknown bogus"),
    (["compare", "--contenders", "lqr"], "--contenders: unknown lqr"),
    (["compare", "--budget", "-1"], "--budget and -n must be >= 0"),
])
def test_bad_input_is_one_line_exit_2(argv, words, capsys, tmp_path):
    assert cli.main(argv + ["--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_an_interrupt_keeps_what_was_computed(tmp_path, monkeypatch, capsys):
    """Ctrl-C during the Monte Carlo: exit 130, the scenario rows already computed are in
    comparison.csv and metadata.json says the set is incomplete."""
    def interrupted(*args, **kw):
        raise KeyboardInterrupt
    monkeypatch.setattr(compare, "montecarlo", interrupted)
    out = tmp_path / "cmp"
    argv = ["compare", "--budget", "0", "-n", "1", "--scenarios", "nominal",
            "--contenders", "pid-los", "--t-final", "2", "--sample-time", "0.05",
            "--no-plot", "--out", str(out)]
    assert cli.main(argv) == 130
    assert "kept in" in capsys.readouterr().err
    rows = (out / "comparison.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].startswith("pid-los,nominal,ok")
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is False and meta["completed"]["scenario_runs"] == 1
