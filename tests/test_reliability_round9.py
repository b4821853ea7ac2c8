"""Round 9 of the reliability work: a review of the missions as a vehicle engineer flies them
(the Python planner, the C guidance, the FMU, odin sim). One test per finding; each fails on
the code before its fix."""
import math
import re

import numpy as np
import pytest

from odin import cli, guidance_c, mission, params

WPS = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0))


def _plan_error(m, engine, s=None):
    with pytest.raises(mission.MissionError) as e:
        mission.plan(s or params.fast(), m, engine=engine)
    return str(e.value)


# --- a NaN position is outside every acceptance circle, in C as in Python -------------------

@pytest.mark.skipif(not guidance_c.available(), reason="no C compiler: the C guidance is not built")
def test_the_c_switch_counts_a_nan_position_as_outside():
    """odin_guidance_switch tested `dist > Ra` to stay: a NaN distance fell through and
    counted as reached, so a NaN reference jumped from leg 0 to the loiter (the Python rule,
    dist <= Ra, says outside)."""
    legs = (*WPS, (0.0, 100.0))
    assert guidance_c.inside_circle_test([math.nan] * 9, 0, legs, 5.0) == 0
    assert guidance_c.inside_circle_test([math.nan, 0.0] + [0.0] * 7, 1, legs, 5.0) == 1
    # and a position inside still switches (the rule is not merely never)
    assert guidance_c.inside_circle_test([100.0, 0.0] + [0.0] * 7, 0, legs, 5.0) == 1


@pytest.mark.parametrize("engine", ["python", "c"])
def test_a_reference_that_turns_non_finite_is_refused(monkeypatch, engine):
    """A plan whose reference became NaN (tau_rd_max = 1e300 overflowed the turn radius) was
    accepted by the C engine with both waypoints 'reached' at 0.05 s; the Python engine
    raised ZeroDivisionError. A non-finite reference is now refused, whichever engine."""
    if engine == "c" and not guidance_c.available():
        pytest.skip("no C compiler: the C guidance is not built")
    real = guidance_c.run if engine == "c" else mission.run_python

    def poisoned(*a, **k):
        T, Z, LEG, CMD, TRD, t_reach, code, leg = real(*a, **k)
        Z = [list(z) for z in Z]
        Z[7][0] = math.nan
        return T, Z, LEG, CMD, TRD, t_reach, code, leg
    monkeypatch.setattr(guidance_c if engine == "c" else mission,
                        "run" if engine == "c" else "run_python", poisoned)
    msg = _plan_error(mission.Mission(waypoints=WPS), engine)
    assert msg.startswith("mission: the reference is not finite from t = 0.35 s on (leg 0)")


# --- the Python API refuses what a mission file refuses ---------------------------------------

@pytest.mark.parametrize("kw, says", [
    (dict(tau_rd_max=1e300), "mission: tau_rd_max must be a positive finite number at most "
                             "1e15: got 1e300"),
    (dict(loiter_radius=1e300), "mission: loiter_radius must be a positive finite number at "
                                "most 1e15: got 1e300"),
    (dict(lookahead=2e15), "mission: lookahead must be a positive finite number at most 1e15: "
                           "got 2e15"),
    (dict(speeds=(1e20, 1e20)), "mission: leg 0 speed must be a positive finite number (m/s) "
                                "at most 1e15: got 1e20"),
    (dict(name=3), "mission: name must be a string: got 3"),
])
@pytest.mark.parametrize("engine", ["python", "auto"])
def test_a_mission_number_beyond_the_cap_is_refused_by_name(kw, says, engine):
    """tau_rd_max = 1e300 planned a NaN reference (C) or raised ZeroDivisionError (Python);
    loiter_radius = 1e300 an OverflowError; a speed of 1e20 was refused only through its turn
    radius; name = 3 was taken. A scenario file caps its numbers at 1e15: so does the API."""
    msg = _plan_error(mission.Mission(waypoints=WPS, **kw), engine)
    assert msg == says


def test_the_cap_itself_is_taken():
    """1e15 is within the cap (the check is not 'refuse every large number')."""
    cfg = mission.settings(params.fast(), mission.Mission(waypoints=WPS, lookahead=1e15))
    assert cfg["lookahead"] == 1e15


def test_a_pattern_names_an_unknown_key_and_apply_names_a_non_mission():
    """lawnmower(foo=1) was Mission's TypeError; mission.apply(s, 'x') an AttributeError."""
    with pytest.raises(mission.MissionError, match=r"^pattern lawnmower: unknown parameter "
                                                   r"'foo'; known: x0, y0, length"):
        mission.lawnmower(foo=1)
    with pytest.raises(mission.MissionError, match=r"^pattern racetrack: unknown parameter "
                                                   r"'waypoints'"):
        mission.racetrack(waypoints=WPS)
    with pytest.raises(mission.MissionError, match=r"^mission: expected an odin.mission.Mission "
                                                   r".*: got 'x' \(str\)$"):
        mission.apply(params.fast(), "x")
    # a Mission key given to a pattern still acts
    assert mission.circle(speed=4.0).speed == 4.0


# --- the plan's messages name what the user can change --------------------------------------------

def test_a_turn_of_exactly_150_degrees_is_taken():
    """The turn of a waypoint placed at exactly 150 deg computed as 150.00000000000003 and was
    refused as 'turns the path by 150.0 deg; at most 150 deg'."""
    a = math.radians(150)
    wps = ((0.0, 0.0), (100.0, 0.0), (100.0 + 100.0 * math.cos(a), 100.0 * math.sin(a)))
    cfg = mission.settings(params.fast(), mission.Mission(waypoints=wps))
    assert cfg["turn_deg"][1] == pytest.approx(150.0, abs=1e-9)
    b = math.radians(150.001)
    wps = ((0.0, 0.0), (100.0, 0.0), (100.0 + 100.0 * math.cos(b), 100.0 * math.sin(b)))
    with pytest.raises(mission.MissionError, match="turns the path by 150.0 deg; at most 150"):
        mission.settings(params.fast(), mission.Mission(waypoints=wps))


def test_the_sample_cap_names_the_leg_deadline_factor():
    """A 2.5-km survey at Ts = 10 ms needs about 381,000 samples but its legs' deadlines
    (3 x each leg) make 1.17 million: the refusal now names leg_deadline_factor, and a lower
    factor flies it."""
    s = params.fast().replace(controller={"sample_time": 0.01, "substeps": 10})
    msg = _plan_error(mission.lawnmower(length=2500), "auto", s)
    assert "more than 1000000; raise the sample time" in msg
    # the legs' deadlines (11717.5 s) are most of the 11747.5 s: they are named first
    assert msg.endswith("or lower leg_deadline_factor = 3 (each leg may take that many times "
                        "its length and a half turn at its speed, + 20 s: 11717.5 s in all), "
                        "or shorten loiter_time = 30 s")
    p = mission.plan(s, mission.lawnmower(length=2500, leg_deadline_factor=1.5))
    assert len(p.t) < params.MAX_SAMPLES and len(p.t_reach) == 11
    # a loiter of 1e5 s on a 100-m leg: the loiter is named first (lowering the factor
    # could not help)
    msg = _plan_error(mission.Mission(waypoints=((0.0, 0.0), (100.0, 0.0)),
                                      loiter_time=1e5), "auto")
    assert re.search(r"more than 1000000; use a longer guidance_period, or shorten "
                     r"loiter_time = 100000 s, or lower leg_deadline_factor = 3 .*: [0-9.]+ s "
                     r"in all\)$", msg), msg


def test_an_unreached_waypoint_says_where_the_default_lookahead_came_from():
    """tau_rd_max = 1e6 made the default lookahead 2 R_min = 1.8e-8 m, and the refusal said
    'raise ... lookahead = 1.8e-08 m', a value the user never set."""
    msg = _plan_error(mission.Mission(waypoints=WPS, tau_rd_max=1e6), "auto")
    assert re.search(r"lookahead = [0-9.e+-]+ m, the default 2 R_min under tau_rd_max = "
                     r"1e\+06 N m, or lengthen the leg", msg), msg
    given = _plan_error(mission.Mission(waypoints=WPS, tau_rd_max=1e6, lookahead=1e-8), "auto")
    assert "lookahead = 1e-08 m, or lengthen the leg" in given


# --- odin sim says when the vehicle missed what the reference flew ------------------------------

def test_odin_sim_warns_when_the_vehicle_enters_none_of_the_circles(tmp_path, capsys):
    """A survey placed 1.1 km from the vehicle's start ended with exit 0, no warning and
    'reached 0/11 acceptance circles' in the summary."""
    f = tmp_path / "far.toml"
    f.write_text('[pattern]\ntype = "lawnmower"\nheading = 0.7\nx0 = 1000\ny0 = -500\n')
    assert cli.main(["sim", "--preset", "fast", "--mission", str(f), "--no-plot",
                     "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    m = re.search(r"warning: the real vehicle entered 0 of the 11 acceptance circles the "
                  r"reference flew \(missed: waypoints 1, 2, 3, 4, 5, 6, 7, 8, \.\.\.\): its "
                  r"tracking error \|\|X1e\|\| was ([0-9.]+) m when the reference entered "
                  r"waypoint 1's circle at t = 49.1 s \(acceptance radius 5 m\); it started "
                  r"1125 m from the reference's start at waypoint 0 \(1000, -500\)", err)
    assert m, err
    # the start is hypot(1005, 505) = 1125 m away and the reference moves off at 4 m/s:
    # 49 s later the vehicle is still about a kilometre behind
    assert 900 < float(m.group(1)) < 1125


def test_odin_sim_does_not_warn_when_every_circle_is_entered(tmp_path, capsys):
    f = tmp_path / "near.toml"
    f.write_text("waypoints = [[-5.0, 5.0], [120.0, 5.0]]\nloiter_time = 5.0\n")
    assert cli.main(["sim", "--preset", "fast", "--mission", str(f), "--no-plot",
                     "--out", str(tmp_path / "o")]) == 0
    assert "warning" not in capsys.readouterr().err


def test_mission_png_follows_north_east(tmp_path):
    """--north-east drew fig2 north up and left mission.png with x to the right."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from odin import core
    s, p = mission.apply(params.fast(), mission.Mission(waypoints=WPS, loiter_time=5.0))
    r = core.simulate(s)
    rep = mission.report(r, p)
    for ne, labels in ((False, ("x (m)", "y (m)")), (True, ("y east (m)", "x north (m)"))):
        fig = mission.figure(r, p, rep, north_east=ne)
        a = fig.axes[0]
        assert (a.get_xlabel(), a.get_ylabel()) == labels
        # the waypoints' marker line holds (x, y) or (y, x)
        line = next(ln for ln in a.get_lines() if ln.get_label() == "waypoints")
        xy = np.column_stack(line.get_data())
        assert np.array_equal(xy, p.waypoints[:, ::-1] if ne else p.waypoints)
        plt.close(fig)


# --- the comparison: what NMPC is told, and its unconverged solves -------------------------------

def test_the_ekf_is_told_the_sensors_white_noise():
    """The EKF's measurement noise was fixed at 0.01 m (0.001 rad) whatever the scenario's
    [sensors]: on the noise scenario (sigma 0.1 m, 0.01 rad) it trusted the noise, and NMPC
    tracked 2.8 times worse than the paper's design. It now takes the larger of its design
    floor and the sensor's sigma per measured channel, as R is set from a data sheet."""
    from odin import loader
    from odin.baselines import loop, nmpc
    lib = loader.library_for("tanh", None)
    b = params.fast().replace(controller={"sample_time": 0.05}, solver={"t_final": 1.0})
    c = nmpc.NMPC(N=2)
    for sensors, want in (({}, (0.01, 0.01, 0.001)),
                          ({"sigma_x": 0.1, "sigma_y": 0.1, "sigma_psi": 0.01}, (0.1, 0.1, 0.01)),
                          ({"sigma_x": 0.003, "sigma_psi": 0.05}, (0.01, 0.01, 0.05))):
        s = b.replace(sensors=sensors)
        ekf = nmpc.EKF(c.model(lib, s), loop.context(s, lib, c.extra_time))
        assert np.allclose(np.sqrt(np.diag(ekf.Rm)), want, rtol=1e-15, atol=0), sensors


def test_nmpc_solves_that_did_not_converge_are_not_silent(tmp_path, capsys):
    """q_p = 1e12, q_v = q_r = 0: IPOPT stops at its iteration limit in some samples and the
    last iterate is applied. The row said status ok, metadata.json's failures [], and nothing
    on screen. Now comparison.csv counts them (solver_failures), metadata.json lists the run
    under unconverged_solves and a warning names it; the run still counts (it finished)."""
    import json
    tuned = tmp_path / "bad.json"
    tuned.write_text(json.dumps({"nmpc": {"values": {"q_p": 1e12, "q_v": 0, "q_r": 0}}}))
    out = tmp_path / "o"
    assert cli.main(["compare", "--tuned", str(tuned), "--budget", "0", "-n", "0",
                     "--scenarios", "nominal", "--contenders", "nmpc", "--t-final", "5",
                     "--no-plot", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    m = re.search(r"warning: 1 run applied solves that did not converge \(the solver's last "
                  r"iterate\); the first, nmpc on nominal: (\d+) of 250 solves", err)
    assert m and int(m.group(1)) >= 1, err
    import csv
    row = next(csv.DictReader((out / "comparison.csv").open()))
    assert row["status"] == "ok" and int(row["solver_failures"]) == int(m.group(1))
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["failures"] == []
    assert meta["unconverged_solves"] == [dict(contender="nmpc", scenario="nominal",
                                               solver_failures=int(m.group(1)), solves=250)]


def test_a_contender_that_solves_nothing_has_no_solver_column(tmp_path):
    """The paper's design and PID-LOS solve no optimization: their solver_failures are empty
    (not 0, which would claim a count)."""
    from odin import compare
    b = compare.base(t_final=1.0)
    for name in ("paper", "pid-los"):
        spec = compare.CONTENDERS[name]
        r, s, lib = compare.run_one(spec, spec.start, b)
        assert r.solver_failures is None and r.solves is None


@pytest.mark.parametrize("argv, says", [
    (["--t-final", "1e300"], "error: --t-final 1e+300 s: the duration of a run must be at most "
                             "1e+15 s (solver.t_final)\n"),
    (["--sample-time", "1e-9"], "error: --t-final 60 s (the default) at --sample-time 1e-09 s: "
                                "60,000,000,001 samples (one every controller period), more "
                                "than the cap of 1,000,000; give a --t-final of at most "
                                "0.000999999 s at this sample time, or a longer --sample-time\n"),
    # exactly 1e6 periods are 1e6 + 1 samples: refused here, naming the options (the check
    # let them through to validation, whose message named solver.dt)
    (["--t-final", "20000"], "error: --t-final 20000 s at the default sample time 0.02 s: "
                             "1,000,001 samples (one every controller period), more than the "
                             "cap of 1,000,000; give a --t-final of at most 19999.98 s at this "
                             "sample time, or a longer --sample-time\n"),
])
def test_odin_compare_names_the_option_of_a_duration_or_sample_time_too_large(argv, says,
                                                                               tmp_path, capsys):
    """--t-final 1e300 read 'solver.t_final must be at most 1e+15', --sample-time 1e-9
    'solver.t_final / solver.dt = 60 s / 1e-09 s', where the docs say the message names the
    option (and that solver.dt never appears)."""
    assert cli.main(["compare", *argv, "-n", "0", "--budget", "0", "--out",
                     str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == says
    assert not (tmp_path / "o").exists()


# --- the comparison's tuning objective ----------------------------------------------------------

def test_the_steady_objective_is_the_scored_metric_of_the_training_run():
    """--objective steady tunes for what the tables score: the ISE over the second half of
    the training run continued to 60 s is 30 s times the square of metrics()' RMS position
    error over 30-60 s (two code paths: the rectangle rule over the periods against the RMS
    over the samples, which differ by one sample)."""
    from odin import compare
    b = compare.base()
    s = compare.training(b, "steady")
    assert s.solver.t_final == 60.0 and compare.training(b).solver.t_final == 30.0
    assert s.initial.eta0 == compare.TRAIN_ETA0
    spec = compare.CONTENDERS["pid-los"]
    value, r, why = compare.evaluate(spec, spec.start, s, "steady")
    assert why is None
    from odin import loader
    m = compare.metrics(r, loader.library_for("tanh", None), r.scenario)
    assert value == pytest.approx(30.0 * m["rms_position"] ** 2, rel=0.02)
    # and the transient objective of the same values is the ISE from the start (larger)
    v_tr, _, _ = compare.evaluate(spec, spec.start, compare.training(b), "transient")
    assert v_tr > 10 * value


def test_odin_compare_records_the_objective(tmp_path):
    import json
    pytest.importorskip("scipy", reason="the tuning needs SciPy (extra compare)")
    out = tmp_path / "o"
    assert cli.main(["compare", "--objective", "steady", "--budget", "1", "-n", "0",
                     "--scenarios", "nominal", "--contenders", "paper", "--t-final", "4",
                     "--no-plot", "--out", str(out)]) == 0
    tuned = json.loads((out / "tuned.json").read_text())
    assert tuned["paper"]["objective_kind"] == "steady" and tuned["paper"]["evaluations"] == 1
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["objective"]["name"] == "steady"
    from odin import compare
    with pytest.raises(params.ParameterError, match="objective must be one of transient, "
                                                    "steady: got 'bogus'"):
        compare.check_arguments(compare.base(), ["paper"], ["nominal"], 1, 0,
                                objective="bogus")


def test_a_measure_a_contender_does_not_have_is_an_empty_field():
    """solver_failures of the paper's design and PID-LOS was written as the text 'None' in
    comparison.csv, where every other missing value is empty."""
    from odin import compare
    text = compare.csv_text([dict(contender="paper", solver_failures=None),
                             dict(contender="nmpc", solver_failures=3)],
                            ("contender", "solver_failures"))
    assert text == "contender,solver_failures\npaper,\nnmpc,3\n"


def test_the_fmu_of_a_long_guidance_period_keeps_the_steps_maximum():
    """A continuous-loop mission at T_g = 2 s plans 400 RK4 sub-steps of 5 ms; the generated
    step takes at most 256, so the FMU starts at 256 (h = 7.8 ms: its reference then differs
    from the plan by RK4's error), where 400 would make odin fmu refuse the mission."""
    from odin import fmu, loader
    m = mission.Mission(waypoints=WPS, guidance_period=2.0)
    base = params.fast()
    assert mission.settings(base, m)["rk4_substeps"] == 400
    n_max = loader.manifest()["saturations"]["tanh"]["substeps_max"]
    assert n_max == 256
    s = fmu.mission_scenario(base, m)
    assert (s.controller.sample_time, s.controller.substeps) == (2.0, 256)
    assert fmu.mission_start_values(base, m)["substeps"] == 256


def test_the_objective_reaches_the_check_the_estimate_and_the_tuner(monkeypatch):
    """--objective steady trains on a 60-s run: the check builds it, the work estimate counts
    its 3000 periods at Ts = 20 ms (1500 for the 30-s transient run), the budget advice of the
    work cap halves, and the tuner evaluates the steady objective on it."""
    from odin import compare
    b = compare.base()
    for objective, periods in (("transient", 1500), ("steady", 3000)):
        est = compare.check(b, ["paper"], ["nominal"], 2, 0, objective=objective)
        assert est["tuning"][:2] == (2, 2 * periods)
    fits = {}
    for objective in ("transient", "steady"):
        with pytest.raises(params.ParameterError) as e:
            compare.check(b, ["paper"], ["nominal"], 10 ** 7, 0, objective=objective)
        fits[objective] = int(re.search(r"at most --budget ([0-9,]+) fits",
                                        str(e.value)).group(1).replace(",", ""))
    assert 0.45 < fits["steady"] / fits["transient"] < 0.55
    seen = []

    def evaluate(spec, values, s, objective="transient"):
        seen.append((s.solver.t_final, objective))
        return 1.0, None, None
    monkeypatch.setattr(compare, "evaluate", evaluate)
    rows, mc, tuned, _, _ = compare.compare(b, ["pid-los"], [], 2, 0, 0, log=lambda *a: None,
                                            objective="steady")
    assert seen == [(60.0, "steady")] * 2 and tuned["pid-los"]["objective_kind"] == "steady"


@pytest.mark.parametrize("argv, says", [
    (["--objective", "steady", "--budget", "0"],
     "error: --objective steady acts on the tuning, and this comparison tunes nothing "
     "(--budget 0); leave --objective out\n"),
    (["--objective", "steady", "--budget", "3", "--t-final", "1", "--sample-time", "0.6",
      "--substeps", "200"],
     "error: --sample-time 0.6 s with --objective steady: the objective integrates the second "
     "half of the 1-s training run, which needs a controller period of at most 0.5 s\n"),
])
def test_an_objective_that_cannot_act_is_refused(argv, says, tmp_path, capsys):
    """With --budget 0 the objective was recorded for a comparison that tuned nothing; with no
    period in the training run's second half every evaluation scored 0 and the contenders
    were 'tuned 0 -> 0'."""
    assert cli.main(["compare", *argv, "-n", "0", "--contenders", "paper", "--scenarios",
                     "nominal", "--no-plot", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == says


def test_the_advised_duration_passes_the_sample_cap(monkeypatch, tmp_path, capsys):
    """At Ts = 0.03 s the advice was 29999.97 s, which the check then refused as 1,000,000
    samples 'more than the cap of 1,000,000' (29999.97 / 0.03 + 1 = 1000000.0000000001):
    periods are now counted as the loop counts them, so the advice is accepted."""
    from odin import compare, errors
    argv = ["compare", "--sample-time", "0.03", "-n", "0", "--budget", "0", "--contenders",
            "paper", "--scenarios", "nominal", "--no-plot", "--out", str(tmp_path / "o")]
    assert cli.main([*argv, "--t-final", "40000"]) == 2
    err = capsys.readouterr().err
    advised = re.search(r"give a --t-final of at most ([0-9.]+) s", err).group(1)
    assert advised == "29999.97"     # (1e6 - 1) periods of 0.03 s

    def stop(*a, **k):                # the options passed: stop before the runs
        raise errors.InputError("the options passed")
    monkeypatch.setattr(compare, "check", stop)
    assert cli.main([*argv, "--t-final", advised]) == 2
    assert capsys.readouterr().err == "error: the options passed\n"
