"""odin.gains: the predicted slowest time constant against simulation, tuning, bad input."""
import math

import numpy as np
import pytest

from odin import core, gains, params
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
    assert "--tau-u-max must be positive: got -5" in capsys.readouterr().err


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
