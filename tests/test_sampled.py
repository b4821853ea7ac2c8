"""The sampled-data controller: its step function (derive/sampled.py), the sampled-data loop
(odin.sampled), the orders of convergence, the settings and their validation, and the units
of the manifest."""
import dataclasses
import warnings
import math

import casadi as ca
import numpy as np
import pytest

from odin import core, integrate, loader, params, sampled, scenario as scen
from points import draw

RTOL_CVODES_REF = 1e-13   # the reference integration of the held-input ODEs
ORDER_TOL = 0.15          # measured ratio within 15 % of the predicted factor


def _point(lib, mode, rng):
    """A step input near a running vehicle; the p vector from the fast preset."""
    f = lib.entry["functions"][f"step_{mode}"]
    ins = dict(f["inputs"])
    vals = params.fast().named_values()
    p = np.array([vals[n] for n in ins["p"]])
    meas = draw(rng, ins["meas"])
    xi = draw(rng, ins["xi"])
    ref = draw(rng, ins["ref"])
    pre = np.array([1875.0, 30.0, -5.0])
    cmd = np.array([1700.0, 1.3, 16.0])
    return meas, xi, ref, pre, cmd, p


def _exact_period(lib, mode, Ts, meas, tau, xi, ref, pre, cmd, p):
    """The controller-side ODEs over one period with measurement and control held,
    integrated by CVODES (BDF, its own step control) at tight tolerance: the solution the
    RK4 step approximates. ``lib`` is the serialized library (CVODES needs derivatives)."""
    g = lib.function(f"ctlrhs_{mode}")
    nx = xi.size
    z = ca.MX.sym("z", nx + 9)
    rhs = ca.vertcat(*g(meas, tau, z[:nx], z[nx:nx + 6], z[nx + 6:], cmd, p))
    F = ca.integrator("ref", "cvodes", {"x": z, "ode": rhs}, 0.0, Ts,
                      {"abstol": RTOL_CVODES_REF, "reltol": RTOL_CVODES_REF})
    return np.array(F(x0=np.concatenate([xi, ref, pre]))["xf"]).ravel()


@pytest.mark.parametrize("mode, Ts, Ns", [("of", 0.05, (4, 8, 16)), ("sf", 0.01, (1, 2, 4))])
def test_step_is_fourth_order_in_the_substep(lib, lib_serialized, rng, mode, Ts, Ns):
    """Halving h = Ts/N cuts the step's error against the exact held-input solution by
    2^4 = 16 (classical RK4); the controls are the continuous controller at t_k."""
    meas, xi, ref, pre, cmd, p = _point(lib, mode, rng)
    step = lib.function(f"step_{mode}")
    tau = np.array(step(Ts, 1, meas, xi, ref, pre, cmd, p)[0]).ravel()
    ctl = lib.function(f"controller_{mode}")(meas, xi, ref, np.append(pre, cmd[2]), p)
    np.testing.assert_allclose(tau, np.array(ctl[0]).ravel(), rtol=1e-14)
    exact = _exact_period(lib_serialized, mode, Ts, meas, tau, xi, ref, pre, cmd, p)
    errs = []
    for N in Ns:   # errors well above the reference's accuracy
        out = step(Ts, N, meas, xi, ref, pre, cmd, p)
        z = np.concatenate([np.array(o).ravel() for o in out[2:]])
        errs.append(np.max(np.abs(z - exact) / np.maximum(1.0, np.abs(exact))))
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(abs(r / 16 - 1) < 0.25 for r in ratios), (errs, ratios)


@pytest.mark.parametrize("Ts, N", [(0.05, 0), (0.05, 2.5), (0.05, 257), (0.0, 2), (-0.1, 2)])
def test_step_bad_period_or_substeps_is_nan(lib, rng, Ts, N):
    """A step that would integrate only part of a period, or none, returns NaN, not numbers."""
    args = _point(lib, "of", rng)
    out = lib.function("step_of")(Ts, N, *args)
    assert all(np.all(np.isnan(np.array(o))) for o in out)


def _final_plant_error(fb, T, Ts, N=1):
    base = params.fast(feedback=fb, t_final=T)
    c = core.simulate(base)
    r = sampled.simulate(base.replace(controller={"sample_time": Ts, "substeps": N}))
    assert r.t[-1] == pytest.approx(T, abs=1e-12)
    return np.max(np.abs(r.x[-1, :6] - c.x[-1, :6]))


@pytest.mark.parametrize("fb, T, Ts", [("output", 5.0, 0.02),
                                       pytest.param("state", 1.0, 4e-4, marks=pytest.mark.slow)])
def test_loop_is_first_order_in_the_sample_time(fb, T, Ts):
    """Zero-order hold: the plant state at T differs from the continuous loop's by O(Ts), so
    halving Ts halves it (factor 2). State feedback reaches that regime only once
    Ts * kEl * Delta_El << 1 (kEl Delta = 469 1/s: its observer relaxes within a period)."""
    e1 = _final_plant_error(fb, T, Ts)
    e2 = _final_plant_error(fb, T, Ts / 2)
    assert abs((e1 / e2) / 2 - 1) < ORDER_TOL, (e1, e2)


def test_no_sample_time_is_the_continuous_loop():
    s = params.fast(t_final=5.0)
    a, b = sampled.run(s), core.simulate(s)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.t, b.t)


def test_held_controls_are_the_diagnostics_controls_and_commands_switch_at_samples():
    """The controls the loop held are what the controller gives on the sampled state, and
    tau_rd (12 s in Section 6) takes effect at the first sample at or after its switch."""
    s = params.fast(t_final=13.0).replace(controller={"sample_time": 0.05, "substeps": 5})
    r = sampled.simulate(s)
    held = r.tau_held[:-1]
    np.testing.assert_allclose(held, r.diag["tau"][:-1], rtol=1e-12, atol=1e-9)
    cmd = sampled.commands(s, r.t)
    assert np.all(cmd[r.t < 12.0 - 1e-9, 2] == 0.0)
    assert np.all(cmd[r.t >= 12.0 - 1e-9, 2] == pytest.approx(1.33 * s.vehicle.J))


@pytest.mark.parametrize("change, text", [
    ({"sample_time": 0.0}, "controller.sample_time (--sample-time) must be a positive "
                           "finite number of seconds: got 0.0"),
    ({"sample_time": -0.01}, "got -0.01"),
    ({"sample_time": math.nan}, "got nan"),
    ({"sample_time": math.inf}, "got inf"),
    ({"sample_time": 61.0}, "controller.sample_time (--sample-time) = 61.0 s exceeds "
                            "solver.t_final (--t-final) = 60.0 s"),
    ({"sample_time": 0.1, "substeps": 0}, "controller.substeps (--substeps) must be a whole "
                                          "number >= 1: got 0"),
    ({"sample_time": 0.1, "substeps": 1.5}, "got 1.5"),
    ({"sample_time": 0.1, "delay": 2}, "controller.delay must be 0 or 1 (periods): got 2"),
])
def test_bad_settings_name_key_and_value(change, text):
    s = params.fast().replace(controller=change)
    with pytest.raises(params.ParameterError, match=text.replace("(", r"\(").replace(")", r"\)")):
        params.validate(s)


def test_substeps_beyond_the_generated_maximum(lib):
    s = params.fast().replace(controller={"sample_time": 0.1, "substeps": 1000})
    with pytest.raises(params.ParameterError, match="substeps = 1000 exceeds .* maximum 256"):
        sampled.simulate(s, lib)
    # the same with a departure, which the sampled loop hands to odin.departures
    noisy = s.replace(sensors={"sigma_x": 0.01})
    assert params.departures_active(noisy)
    with pytest.raises(params.ParameterError, match="substeps = 1000 exceeds .* maximum 256"):
        sampled.simulate(noisy, lib)


def test_scenario_file_controller_table(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('preset = "fast"\n[controller]\nsample_time = 0.02\nsubsteps = 4\n')
    s = scen.load(f)
    assert (s.controller.sample_time, s.controller.substeps) == (0.02, 4)
    assert scen.from_dict(scen.tomllib.loads(scen.to_toml(s, "fast"))) == s
    f.write_text('[controller]\nsubsteps = 2.0\n')
    with pytest.raises(scen.ScenarioFileError, match=r"\[controller\] substeps must be an "
                                                     "integer, got 2.0"):
        scen.load(f)


def test_manifest_every_element_named_and_with_unit():
    m = loader.manifest()
    for sigma, entry in m["saturations"].items():
        for fname, f in entry["functions"].items():
            for io in ("inputs", "outputs"):
                units = dict(f[f"{io[:-1]}_units"])
                for arg, els in f[io]:
                    assert len(units[arg]) == len(els), (fname, arg)
                    assert all(u for u in units[arg]), (fname, arg)
                    assert not any("[" in e or "/" in e for e in els), (fname, arg, els)
    plant = m["saturations"]["tanh"]["functions"]["plant"]
    assert dict(plant["output_units"])["x_dot"] == ["m/s", "m/s", "rad/s", "m/s^2", "m/s^2",
                                                     "rad/s^2"]
    ctl = m["saturations"]["tanh"]["functions"]["step_of"]
    assert dict(ctl["output_units"])["tau"] == ["N", "N m"]


def test_odin_sim_sample_time_option(tmp_path, capsys):
    """--sample-time/--substeps reach the sampled loop: the written final state is
    odin.sampled's, not the continuous loop's; a bad value is a one-line error, exit 2."""
    from odin import cli
    out = tmp_path / "sim"
    rc = cli.main(["sim", "--preset", "fast", "--t-final", "5", "--sample-time", "0.05",
                   "--substeps", "5", "--no-plot", "--out", str(out)])
    assert rc == 0
    x = np.load(out / "timeseries.npz")["state"]
    s = params.fast(t_final=5.0).replace(controller={"sample_time": 0.05, "substeps": 5})
    np.testing.assert_allclose(x[-1], sampled.simulate(s).x[-1], rtol=1e-12, atol=1e-12)
    assert np.abs(x[-1, :6] - core.simulate(params.fast(t_final=5.0)).x[-1, :6]).max() > 1e-3
    capsys.readouterr()
    assert cli.main(["sim", "--sample-time", "-1", "--no-plot", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: controller.sample_time (--sample-time) must be a positive finite "
                   "number of seconds: got -1.0"]


def test_odin_montecarlo_sample_time_option(tmp_path, capsys):
    from odin import cli, montecarlo
    out = tmp_path / "mc"
    rc = cli.main(["montecarlo", "-n", "2", "--t-final", "5", "--sample-time", "0.1",
                   "--substeps", "2", "--no-plot", "--no-progress", "--out", str(out)])
    assert rc == 0
    rows = (out / "summary.csv").read_text().splitlines()
    head = rows[0].split(",")
    final = float(rows[1].split(",")[head.index("final_max_error")])
    base = params.fast(t_final=5.0).replace(controller={"sample_time": 0.1, "substeps": 2})
    s = montecarlo.Draws(base, 0, 50.0, False).scenario(0)
    r = sampled.simulate(s)
    assert final == pytest.approx(np.abs(r.diag["errors"][-1]).max(), rel=1e-9)


def test_full_plant_sampled_on_the_compiled_backend():
    """The sampled loop on the full model (1) with the compiled library (whose plant_full has
    no Jacobian) runs, and equals the reduced model with the equivalent constant load
    tau_E = D v_Ec + tau_Ewind + tau_Ewave (docs/errata.md, Eq. (5)) to integrator tolerance."""
    s = params.fast(t_final=2.0).replace(controller={"sample_time": 0.05, "substeps": 5})
    full = s.replace(solver={"plant": "full"})
    reduced = s.replace(loads=dataclasses.asdict(s.environment.equivalent_loads(s.vehicle)))
    a = sampled.simulate(full, loader.library("tanh", "compiled"))
    b = sampled.simulate(reduced, loader.library("tanh", "compiled"))
    assert a.complete and b.complete
    assert np.allclose(a.x, b.x, rtol=1e-7, atol=1e-9), np.abs(a.x - b.x).max()


# --- the plant integrator of the sampled-data loop --------------------------------------------

RTOL_SAMPLED = 1e-9   # dop853 at rtol = atol = 1e-10 against the tight references, every sample


@pytest.mark.parametrize("fb, Ts, T, plant, delay", [("output", 0.01, 5.0, "reduced", 0),
                                                     ("output", 0.05, 5.0, "full", 1),
                                                     ("state", 0.0002, 0.5, "reduced", 0)])
def test_dop853_plant_against_tight_references(fb, Ts, T, plant, delay):
    """The default sampled-data loop (the C loop: step function, then dop853 on the plant over
    each period) follows CVODES at rtol = atol = 1e-13 and itself at 1e-13 within
    RTOL_SAMPLED at every sample, with a delay and on the full model too; the run records
    which integrator ran."""
    s = params.fast(feedback=fb, plant=plant, t_final=T).replace(
        controller={"sample_time": Ts, "substeps": 2, "delay": delay})
    tight = {"rtol": RTOL_CVODES_REF, "atol": RTOL_CVODES_REF}
    r = sampled.run(s)
    assert r.stats["integrator"] == "dop853" and r.stats["plant_steps"] >= r.stats["samples"] - 1
    for integ in ("cvodes", "dop853"):
        ref = sampled.run(s.replace(solver={"integrator": integ, **tight}))
        assert ref.stats["integrator"] == integ
        if integ == "dop853" and ref.stats["plant_steps"] == r.stats["plant_steps"]:
            # one step per period at either tolerance (Ts below the first step Hairer's rule
            # picks): the same computation, no reference; CVODES (and the Taylor-series test
            # below) are
            assert fb == "state"
            continue
        err = np.max(np.abs(r.x - ref.x) / np.maximum(np.abs(ref.x), 1.0))
        assert err < RTOL_SAMPLED, (integ, err)
        np.testing.assert_allclose(r.tau_held[:-1], ref.tau_held[:-1], rtol=RTOL_SAMPLED,
                                   atol=RTOL_SAMPLED)


def test_dop853_plant_failure_keeps_the_samples_before():
    """A period the plant integrator cannot finish (one accepted step allowed, a period of
    0.5 s needs more): SimulationError naming the period, with the samples before it."""
    s = params.fast(t_final=5.0).replace(controller={"sample_time": 0.5, "substeps": 2},
                                         solver={"max_num_steps": 1})
    with pytest.raises(core.SimulationError, match="period starting at t = .*max_num_steps") as e:
        sampled.run(s)
    r = e.value.result
    assert not r.complete and r.stats["integrator"] == "dop853"
    assert np.all(np.isfinite(r.x)) and r.t[-1] < 5.0


def test_dop853_plant_needs_the_compiled_backend(lib_serialized):
    s = params.fast(t_final=1.0).replace(controller={"sample_time": 0.05, "substeps": 2},
                                         solver={"integrator": "dop853"})
    with pytest.raises(params.ParameterError, match="serialized backend"):
        sampled.run(s, lib_serialized)
    r = sampled.run(s.replace(solver={"integrator": "auto"}), lib_serialized)
    assert r.stats["integrator"] == "cvodes"


@pytest.mark.parametrize("Ts", [0.05, 0.0002])
def test_dop853_plant_period_against_taylor_series(lib, Ts):
    """One period of the plant (7) with the control held, as the C loop integrates it (dop853
    at rtol = atol = 1e-10, restarted at the period's start), against mpmath's Taylor-series
    ODE solver at 30 digits on the independent plant of tests/reference: within 1e-12."""
    from mpmath import mp
    from reference import model as ref_model
    s = params.fast()
    vals = s.named_values()
    names = lib.names("plant", "inputs", "p")
    p = np.array([vals[n] for n in names])
    env = np.array([vals[n] for n in lib.names("plant", "inputs", "env")])
    x0 = np.array([-5.0, 5.0, 0.5, 0.3, -0.1, 0.05])
    tau = np.array([1671.67, -62.7])
    d = integrate.Dop853(lib.path, lib.function("plant"))
    _, x1, _, code = d.run(x0, [0.0, Ts], [np.concatenate([tau, p, env])], [Ts], 1e-10, 1e-10)
    assert code == 0
    with mp.workdps(30):
        pm = {n: mp.mpf(float(v)) for n, v in zip(names, p)}
        tE = [mp.mpf(float(v)) for v in env]
        f = mp.odefun(lambda t, y: ref_model.plant(pm, y, mp.mpf(float(tau[0])),
                                                   mp.mpf(float(tau[1])), tE),
                      0, [mp.mpf(float(v)) for v in x0])
        exact = np.array([float(v) for v in f(mp.mpf(Ts))])
    np.testing.assert_allclose(x1, exact, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("Ts, dt, every", [(0.02, 0.05, 2), (0.02, 0.07, 4), (0.1, 0.05, 1),
                                           (0.02, 0.04, 2)])
def test_output_every_nearest_whole_number_of_periods_and_said(Ts, dt, every):
    """A dt that is not a whole multiple of Ts gives a sample every round(dt / Ts) periods
    (at least 1), and params.validate says so; a whole multiple says nothing. The samples were
    written at every period, silently: --sample-time 7e-5 --dt 0.05 over 100 s wrote 1.4
    million rows past the 10^6-sample cap, which only looked at t_final / dt."""
    s = params.fast(t_final=1.0).replace(solver={"dt": dt}, controller={"sample_time": Ts})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = sampled.simulate(s)
    said = [str(w.message) for w in caught if issubclass(w.category,
                                                          params.UnusedSettingWarning)]
    exact = abs(dt / Ts - round(dt / Ts)) < 1e-9
    assert said == ([] if exact else [
        f"solver.dt = {dt:g} s is not a whole multiple of controller.sample_time = {Ts:g} s "
        f"(--dt, --sample-time): the sampled loop writes a sample every {every} period(s), "
        f"every {every * Ts:g} s"]), said
    np.testing.assert_allclose(np.diff(r.t)[:-1], every * Ts, rtol=1e-9)
    assert abs(r.t[-1] - 1.0) < 1e-9


def test_the_sample_cap_counts_the_samples_a_sampled_run_writes():
    """Ts = 1e-4 s and dt = 2.49e-4 s over 200 s: t_final / dt is 803 213 samples, under the
    cap of 10^6, but the loop writes one every round(2.49) = 2 periods: 10^6 + 1 rows, and
    that is refused."""
    s = params.fast(t_final=200.0).replace(solver={"dt": 2.49e-4},
                                           controller={"sample_time": 1e-4})
    assert params.output_samples(s.solver) == 803213
    with pytest.raises(params.ParameterError, match=r"gives 1e\+06 output samples, more "
                                                    r"than the cap of 1,000,000"):
        params.validate(s)


def test_a_loop_that_runs_away_is_said_so():
    """Ts = 1.2 s with one RK4 sub-step: the controller's reference model (d_l / m = 2.5 1/s)
    is outside RK4's stability region (h |lambda| = 3 > 2.78), its states grow to 1e148 and
    the plant integrator then gives up. The error said only "more than max_num_steps ...
    (raise solver.max_num_steps, or loosen --rtol/--atol)": now it names the states that ran
    away and the sub-step, and advises --sample-time or --substeps."""
    s = params.paper().replace(controller={"sample_time": 1.2, "substeps": 1},
                               solver={"dt": 1.2})
    with pytest.raises(core.SimulationError) as e:
        sampled.simulate(s)
    msg = str(e.value)
    assert "the loop's states ran away (x_d, y_d, u_d, v_d beyond 1e+10 or not finite): the " \
           "controller's RK4 sub-step controller.sample_time / controller.substeps = 1.2 s" in msg
    assert msg.endswith("Try a smaller controller.sample_time (--sample-time) or more "
                        "controller.substeps (--substeps)."), msg
    assert "raise solver.max_num_steps" not in msg
