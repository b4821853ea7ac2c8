"""odin.gains: the predicted slowest time constant against simulation, tuning, bad input."""
import math

import numpy as np
import pytest

from odin import core, errors, gains, loader, params
from odin.commands import gains as gains_cmd


def _measured_rate(lib, s, t1, t2, period=None):
    """Decay rate of ||X1e|| between t1 and t2 (a whole number of periods on the circle)."""
    r = core.simulate(s, lib)
    n = np.hypot(r.series("errors", "X1e1"), r.series("errors", "X1e2"))
    return math.log(np.interp(t1, r.t, n) / np.interp(t2, r.t, n)) / (t2 - t1)


@pytest.mark.parametrize("preset,t1,t2,T", [("fast", 15.0, 40.0, 60.0),
                                            ("paper", 1000.0, 3000.0, 3000.0)])
def test_predicted_time_constant_matches_simulation_line(preset, t1, t2, T, lib):
    """Straight line only (tau_rd = 0), a small initial offset: the decay rate of ||X1e||
    matches the slowest eigenvalue of the generated Jacobian within 20 %."""
    s = params.PRESETS[preset](t_final=T, dt=0.5).replace(
        reference={"tau_rd_steps": ((0.0, 0.0),)}, initial={"eta0": (-0.05, 0.05, 0.0)})
    predicted = gains.local_modes(lib, s)["line"]["rate"]
    measured = _measured_rate(lib, s, t1, t2)
    assert measured == pytest.approx(predicted, rel=0.2)


def test_predicted_time_constant_matches_simulation_circle(lib):
    """On the circle from t = 0: the decay over whole periods matches the Floquet rate."""
    s = params.fast(t_final=60.0, dt=0.01).replace(
        reference={"tau_rd_steps": ((0.0, 1.33 * 12.0),)},
        initial={"eta0": (-0.05, 0.05, 0.0)})
    m = gains.local_modes(lib, s)["circle"]
    t1 = 15.0
    t2 = t1 + 2 * m["period"]
    assert _measured_rate(lib, s, t1, t2) == pytest.approx(m["rate"], rel=0.2)


@pytest.mark.slow
def test_tuning_improves_and_respects_limits(lib, tmp_path):
    s = params.fast()
    tuned, stats = gains.tune(s, tau_u_max=2500.0, tau_r_max=100.0, varpi0=50.0, lib=lib,
                              max_iter=8)
    params.validate(tuned)
    lhs, rhs, margin = params.condition_47(tuned)
    assert margin >= 50.0 - 1e-6
    paper = gains.objective_value(lib, params.paper())
    got = gains.objective_value(lib, tuned)
    assert got < paper / 100            # measured: ~750 with the full tuning
    assert got < gains.objective_value(lib, s)  # better than its start, the fast preset
    r = core.simulate(tuned, lib)
    peak = np.abs(r.diag["tau"]).max(axis=0)
    assert peak[0] <= 2500.0 and peak[1] <= 100.0


def test_check_fails_on_47(capsys, tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[gains]\nk21 = 1600.0\nk22 = 1600.0\n")
    assert gains_cmd.main(["check", "--scenario", str(f)]) == 1
    out = capsys.readouterr().out
    assert "condition (47)" in out and "FAILS" in out and "1875" in out


def test_check_prints_everything(capsys):
    assert gains_cmd.main(["check", "--preset", "fast"]) == 0
    out = capsys.readouterr().out
    for key in ("condition (10)", "condition (47)", "eps0 of (48)", "bound (41)", "r_d^max",
                "local convergence, line", "local convergence, circle"):
        assert key in out


def test_tune_rejects_negative_limit(capsys):
    assert gains_cmd.main(["tune", "--tau-u-max", "-5"]) == 2
    assert "--tau-u-max must be positive and finite: got -5" in capsys.readouterr().err


def test_unknown_option(capsys):
    assert gains_cmd.main(["check", "--no-such-option"]) == 2
    assert "--no-such-option" in capsys.readouterr().err


def test_shipped_tuned_file_runs_within_its_limits(lib):
    """scenarios/tuned.toml (written by `make tune`) is a valid scenario that keeps the limits
    its header states and (47) with the margin it was tuned for."""
    import pathlib
    from odin import scenario
    path = pathlib.Path(__file__).resolve().parent.parent / "scenarios" / "tuned.toml"
    s = scenario.load(path)
    params.validate(s)
    assert params.condition_47(s)[2] >= 50.0 - 1e-6
    r = core.simulate(s, lib)
    peak = np.abs(r.diag["tau"]).max(axis=0)
    assert peak[0] <= 2500.0 and peak[1] <= 100.0
    assert gains.objective_value(lib, s) < gains.objective_value(lib, params.fast())


def test_bound_41(lib):
    """(41) with the tau_Ev misprint fixed, by hand for the fast preset:
    k21 + k22 + max|tau_Eu| + max|tau_Ev| + 2 tau_ud = 600 + 600 + 281.25 + 150 + 3750; the
    simulated |tau_u*| stays below the tighter |Omega| bound."""
    s = params.fast()
    printed, tight = gains.bound_41(s)
    assert printed == pytest.approx(5381.25)
    assert tight == pytest.approx(math.hypot(881.25, 750.0) + 1875.0)
    r = core.simulate(s, lib)
    assert np.abs(r.series("tau", "tau_u")).max() <= tight


# --- a load outside its bounds, the names of the arguments, preconditions of tune -------------

PAPER_EU = "[93.75, 281.25]"   # bounds.tau_Eu_min, tau_Eu_max of Section 6


def _o8b(tmp_path):
    f = tmp_path / "o8b.toml"
    f.write_text("[loads]\ntau_Eu=400\n")
    return f


@pytest.mark.filterwarnings("default::odin.params.LoadOutsideBoundsWarning")
def test_check_with_a_load_outside_its_bounds_gives_what_is_defined(tmp_path, capsys):
    """(10), (47), eps0, (41) and r_d^max depend on the gains and the bounds only: printed.
    The local convergence needs an equilibrium, which a load the estimate cannot reach takes
    away (arg' = k (tau - tau_hat) != 0, test_summary.py): 'not defined', naming the load, its
    value and its bounds; exit 0 (a load outside its bounds only warns), no linear algebra."""
    assert gains_cmd.main(["check", "--scenario", str(_o8b(tmp_path)), "--no-plot",
                           "--out", str(tmp_path / "c")]) == 0
    cap = capsys.readouterr()
    assert "linear algebra" not in cap.err and "arctanh" not in cap.err
    assert cap.err.startswith("warning: true load tau_Eu = 400 lies outside the bounds (8)")
    for key in ("condition (10)", "condition (47)", "eps0 of (48)", "bound (41)", "r_d^max"):
        assert key in cap.out
    assert (f"local convergence, line and circle: not defined: loads.tau_Eu = 400 lies outside "
            f"its bounds {PAPER_EU}") in cap.out


@pytest.mark.filterwarnings("default::odin.params.LoadOutsideBoundsWarning")
def test_table_with_a_load_outside_its_bounds(tmp_path, capsys):
    """The run is well defined (its columns are measured); the time constants are not."""
    f = _o8b(tmp_path)
    f.write_text(f.read_text() + "[solver]\nt_final = 5.0\n")
    assert gains_cmd.main(["table", str(f), "--out", str(tmp_path / "t")]) == 0
    cap = capsys.readouterr()
    assert "linear algebra" not in cap.err and cap.err.count("warning:") == 1
    (row,) = [ln for ln in cap.out.splitlines() if ln.startswith(f"| {f} |")]
    assert row.startswith(f"| {f} | not defined | not defined | never within the run | ")
    assert cap.out.splitlines()[-2].startswith(
        f"note: {f}: time constants not defined: loads.tau_Eu = 400 lies outside its bounds "
        f"{PAPER_EU}")


def test_gains_on_the_reference_refuse_a_load_outside(lib):
    """The library refuses too (exit 2 at a command line), naming the load, not a NaN."""
    from odin import lyapunov
    s = params.paper().replace(loads={"tau_Eu": 400.0})
    with pytest.raises(lyapunov.LoadOutsideBoundsError, match=r"loads\.tau_Eu = 400 lies outside"):
        gains.line_mode(lib, s)


def test_table_names_its_positional_argument(capsys):
    assert gains_cmd.main(["table", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: PRESET_OR_FILE nope: not a preset (fast, paper), and as a "
                          "file: no such file")
    assert "--scenario" not in err and "| gains |" not in err


def test_tune_refuses_an_infinite_limit(capsys):
    assert gains_cmd.main(["tune", "--tau-r-max", "inf"]) == 2
    assert "--tau-r-max must be positive and finite: got inf" in capsys.readouterr().err


def test_tune_refuses_a_margin_no_gains_can_keep(capsys):
    """(47): ||(k2 + 281.25, k2 + 150)|| < |tau_ud| - varpi0 with |tau_ud| = 1875 N (Section 6)
    and the search's k2 >= 1: the left side is at least hypot(282.25, 151) = 320.103 N, so
    varpi0 must be below 1875 - 320.103 = 1554.9 N. 1e6 is refused before IPOPT runs."""
    lhs = math.hypot(1 + 281.25, 1 + 150)
    assert gains_cmd.main(["tune", "--varpi0", "1e6"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --varpi0 = 1e+06 N: no gains satisfy (47) with this margin")
    assert f"= {lhs:.6g} N at the smallest K2" in err
    assert f"varpi0 must be below 1875 - {lhs:.6g} = {1875 - lhs:.6g} N" in err
    assert "iteration" not in capsys.readouterr().out
    s = params.fast()
    gains.check_varpi0(s, 1875 - lhs - 1e-6)            # just below: accepted
    with pytest.raises(params.ParameterError):
        gains.check_varpi0(s, 1875 - lhs)               # at it: (47) is strict


def _monodromy_by_differences(s):
    """The largest |Floquet multiplier| of one period on the circle, from a monodromy matrix
    of central differences of dop853 runs (not CVODES' adjoint Jacobian, as gains does)."""
    import math
    from odin import integrate, loader
    lib = loader.library()
    idx, names = gains._error_indices(lib, "output")
    x0, p = gains._on_reference(lib, s, "circle", "output")
    T = 2 * math.pi / abs(x0[names.index("r_d")])
    D = integrate.dop853(lib, "ode_of")

    def flow(x):
        _, xf, _, code = D.run(x, [0.0, T], np.array([p]), [T], 1e-12, 1e-12)
        assert code == 0
        return xf
    M = np.zeros((len(x0), len(x0)))
    for j in range(len(x0)):
        e = np.zeros(len(x0))
        e[j] = 1e-5 * max(1.0, abs(x0[j]))
        M[:, j] = (flow(x0 + e) - flow(x0 - e)) / (2 * e[j])
    return float(np.abs(np.linalg.eigvals(M[np.ix_(idx, idx)])).max())


@pytest.mark.parametrize("k3, diverges", [(1e-4, True), (4.0, False)])
def test_check_fails_a_loop_that_diverges_on_the_circle(k3, diverges, capsys, tmp_path):
    """(10) and (47) hold for any k3 > 0, but with k3 = 1e-4 the circle's Floquet multiplier
    exceeds 1 (Theorem 4.1 needs k3 large enough): the check says so and exits 1. The
    multiplier is checked against an independent monodromy matrix first."""
    import json
    s = params.paper().replace(gains={"k3": k3})
    mu = _monodromy_by_differences(s)
    assert (mu > 1.0) is diverges
    rc = gains_cmd.main(["check", "--gain", f"k3={k3}", "--no-plot", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    meta = json.loads((tmp_path / "metadata.json").read_text())
    circle = meta["report"]["modes"]["circle"]
    assert abs(math.hypot(*circle["multiplier"]) - mu) < 2e-3
    if diverges:
        assert rc == 1 and meta["admissible"] is False
        assert "local convergence, circle: FAILS, the loop diverges from the reference" in out
        assert "raise k3 or k4" in out
    else:
        assert rc == 0 and meta["admissible"] is True and "FAILS" not in out


def test_table_says_what_of_a_scenario_it_does_not_run(tmp_path, capsys):
    """gains table runs the continuous loop along [reference]: a scenario's [mission],
    sample time and departures were dropped without a word (survey's row showed peak
    |tau_r| above its 30-N m actuator limit). Each is named in a note after the table; a
    scenario with none of them gets none."""
    f = tmp_path / "s.toml"
    f.write_text('preset = "fast"\n[solver]\nt_final = 5.0\n[controller]\nsample_time = 0.05\n'
                 '[actuators]\ntau_r_max = 30.0\n'
                 '[mission]\nwaypoints = [[0.0, 0.0], [40.0, 0.0]]\n')
    g = tmp_path / "plain.toml"
    g.write_text('preset = "fast"\n[solver]\nt_final = 5.0\n')
    assert gains_cmd.main(["table", str(f), str(g), "--out", str(tmp_path / "t")]) == 0
    notes = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("note:")]
    assert notes == [f"note: {f}: not run by the table, which measures the gains on the "
                     "continuous loop along [reference]: [mission], controller.sample_time "
                     f"(0.05 s), departures ([actuators]) (odin sim --scenario {f} runs the "
                     "scenario whole)"], notes


def test_a_scenarios_draws_are_named_where_they_do_not_act(tmp_path, capsys):
    """A scenario file's [draws] (odin montecarlo's ranges) was dropped without a word by
    gains table and odin sim."""
    from odin.commands import sim as sim_cmd
    f = tmp_path / "d.toml"
    f.write_text('preset = "fast"\n[solver]\nt_final = 2.0\n'
                 '[draws]\n"model_error.d_l" = [0.7, 1.3]\n')
    assert gains_cmd.main(["table", str(f), "--out", str(tmp_path / "t")]) == 0
    notes = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("note:")]
    assert notes == [f"note: {f}: not run by the table, which measures the gains on the "
                     "continuous loop along [reference]: [draws] (odin montecarlo's ranges) "
                     f"(odin montecarlo --scenario {f} draws its [draws])"], notes
    assert sim_cmd.main(["--scenario", str(f), "--no-plot", "--out", str(tmp_path / "s")]) == 0
    assert (f"warning: {f}: its [draws] ranges are read by odin montecarlo only; odin sim runs "
            "the scenario's own values") in capsys.readouterr().err


@pytest.mark.parametrize("k3", [300.0, 1e4])
def test_the_circle_of_a_large_k3_is_analysed(k3):
    """From k3 = 300 the adjoint sweep of the Floquet analysis stopped with CV_TOO_MUCH_WORK
    (its interpolation between checkpoints); the forward sensitivities take these gains. The
    multiplier against the independent monodromy matrix of dop853's central differences,
    which at k3 = 1e4 is itself good to about 2e-6 (perturbations of 1e-5 and 1e-6 at
    tolerances 1e-12 and 1e-13 spread over 0.9874817-0.9874837)."""
    s = params.paper().replace(gains={"k3": k3})
    m = gains.local_modes(loader.library(), s)["circle"]
    assert abs(abs(m["multiplier"]) - _monodromy_by_differences(s)) < 5e-6


def test_a_circle_cvodes_cannot_integrate_is_an_analysis_error(capsys, monkeypatch):
    """k3 = 1e4 (valid: (10) and (47) hold) with CVODES allowed 200 steps over the period (k3
    = 1e8 reaches the real limit, after half a minute): the Floquet analysis' CVODES stops
    with CV_TOO_MUCH_WORK, and gains.check let CasADi's RuntimeError out to an API user."""
    import contextlib
    import io
    monkeypatch.setattr(gains, "FLOQUET_MAX_STEPS", 200)
    s = params.fast().replace(gains={"k3": 1e4})
    with pytest.raises(gains.AnalysisError) as e, contextlib.redirect_stdout(io.StringIO()):
        gains.check(s)
    assert isinstance(e.value, errors.RunError)
    assert str(e.value).startswith("the local convergence check on the circle failed: CVODES "
                                   "could not integrate one period (T = 11.81 s)")
    assert 'CVode returned "CV_TOO_MUCH_WORK"' in str(e.value)
    capsys.readouterr()
    assert gains_cmd.main(["check", "--preset", "fast", "--gain", "k3=1e4"]) == 1
    err = capsys.readouterr().err
    assert "error: the local convergence check on the circle failed" in err
    assert "internal error" not in err and "Traceback" not in err
