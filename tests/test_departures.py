"""Departures from the theory (odin.departures): off means today's loop exactly; each departure
deterministic per seed; noise statistics; the Gauss-Markov current inside its bounds; the
synthesized sea against its spectrum; saturation at the plant input; what the plant integrator
sees (the wave load and a varying current against closed forms); bad input."""
import dataclasses
import re
import math
import subprocess
import sys

import numpy as np
import pytest

from odin import core, departures as dep, params, sampled

TS = 0.05
ATOL_ROUNDOFF = 1e-9    # the rate-limit path adds and subtracts a_(k-1): round-off only
RTOL_CLOSED_FORM = 1e-7  # CVODES at rtol = atol = 1e-10 against a closed-form solution


def _sampled(feedback="output", plant="reduced", t_final=20.0, **groups):
    """The fast preset sampled at TS, with CVODES on the plant: the departures' plant runs on
    CVODES only, so comparisons with odin.sampled are like with like."""
    s = params.fast(feedback=feedback, plant=plant, t_final=t_final)
    solver = {"integrator": "cvodes", **groups.pop("solver", {})}
    return s.replace(controller={"sample_time": TS, "substeps": 5}, solver=solver, **groups)


# --- off is today's loop --------------------------------------------------------------------

def _through_the_departure_path(monkeypatch, s, lib):
    """Run ``s`` with its (neutral) plan marked active, so that the loop takes the departures'
    path: the C loop with the plant parameters, sensor errors and limits passed in, the
    summary of the time at a limit; on the full model the environment from
    departures.environment_knots."""
    real = dep.plan

    def forced(s_, lib_, t):
        plan = real(s_, lib_, t)
        assert plan.active == []
        env = dep.environment_knots(s_, t) if s_.solver.plant == "full" else plan.env
        return dataclasses.replace(plan, active=["forced"], env=env)

    monkeypatch.setattr(dep, "plan", forced)
    try:
        return sampled.simulate(s, lib)
    finally:
        monkeypatch.setattr(dep, "plan", real)


@pytest.mark.parametrize("integrator", ["cvodes", "auto"])
@pytest.mark.parametrize("feedback", ["output", "state"])
def test_off_through_the_departure_path_is_todays_loop(monkeypatch, lib, feedback, integrator):
    """Zero noise, limits at inf, unit factors, pushed through the loop's departure path
    (not the plain path it takes when nothing is active): bit-identical to the plain loop,
    with CVODES and with the C loop."""
    s = _sampled(feedback, sensors={"seed": 7}, solver={"integrator": integrator})
    assert params.departures_active(s) == []
    r0, r1 = sampled.simulate(s, lib), _through_the_departure_path(monkeypatch, s, lib)
    assert r0.stats["integrator"] == r1.stats["integrator"]
    assert r1.stats["departures"] == ["forced"] and "departures" not in r0.stats
    np.testing.assert_array_equal(r0.x, r1.x)
    np.testing.assert_array_equal(r0.tau_held[:-1], r1.tau_held[:-1])
    np.testing.assert_array_equal(r0.tau_cmd[:-1], r1.tau_cmd[:-1])


def test_off_full_plant_zero_spectrum_is_todays_loop(monkeypatch, lib_serialized):
    """Hs = 0 (the wave sum is then not built) and constant current knots on the full model."""
    s = _sampled("output", "full", sea={"Hs": 0.0, "Tp": 9.0})
    r0 = sampled.simulate(s, lib_serialized)
    r1 = _through_the_departure_path(monkeypatch, s, lib_serialized)
    np.testing.assert_array_equal(r0.x, r1.x)


def test_finite_limits_never_reached_change_nothing(lib):
    """Saturation and rate limits far above anything the loop commands: the same run (the
    rate-limit arithmetic a_(k-1) + (a_k - a_(k-1)) to round-off)."""
    s = _sampled()
    big = dict(tau_u_max=1e9, tau_r_max=1e9, rate_u_max=1e12, rate_r_max=1e12)
    r0, r1 = sampled.simulate(s, lib), sampled.simulate(s.replace(actuators=big), lib)
    assert params.departures_active(s.replace(actuators=big)) == ["actuators"]
    np.testing.assert_allclose(r1.x, r0.x, rtol=0, atol=ATOL_ROUNDOFF * 1e3)
    assert r1.stats["time_at_limit_u"] == 0.0 and r1.stats["time_at_limit_r"] == 0.0


def test_section6_default_takes_the_untouched_loop():
    assert params.departures_active(params.paper()) == []
    assert params.departures_active(params.fast()) == []


# --- deterministic per seed ---------------------------------------------------------------

@pytest.mark.parametrize("groups", [
    {"sensors": {"sigma_x": 0.05, "sigma_psi": 0.01, "drift_sigma_y": 0.05}},
    {"sea": {"Hs": 1.0, "current_sigma": 0.05, "gust_sigma_x": 20.0}},
], ids=["sensors", "sea"])
def test_deterministic_per_seed(lib_serialized, groups):
    s = _sampled("output", "full", t_final=5.0, **groups)
    a, b = sampled.simulate(s, lib_serialized), sampled.simulate(s, lib_serialized)
    np.testing.assert_array_equal(a.x, b.x)
    g = next(iter(groups))
    c = sampled.simulate(s.replace(**{g: {"seed": 1}}), lib_serialized)
    assert np.abs(c.x - a.x).max() > 1e-6   # another seed, another run


# --- sensors --------------------------------------------------------------------------------

def test_white_noise_statistics_match_sigma():
    """(n - 1) s^2 / sigma^2 ~ chi^2(n - 1): s^2/sigma^2 within 5 standard deviations
    5 sqrt(2/(n - 1)) of 1; the mean within 5 sigma/sqrt(n) of the bias; channels
    uncorrelated (|rho| < 5/sqrt(n))."""
    n = 40000
    sig = dict(sigma_x=0.3, sigma_y=0.1, sigma_psi=0.02, sigma_u=0.05, sigma_v=0.04,
               sigma_r=0.01)
    s = _sampled("state", sensors={**sig, "bias_x": 0.2, "seed": 3})
    e = dep.sensor_errors(s, n)
    for j, c in enumerate(core.PLANT_STATES):
        sg = sig[f"sigma_{c}"]
        ratio = e[:, j].var(ddof=1) / sg ** 2
        assert abs(ratio - 1) < 5 * math.sqrt(2 / (n - 1)), (c, ratio)
        bias = 0.2 if c == "x" else 0.0
        assert abs(e[:, j].mean() - bias) < 5 * sg / math.sqrt(n), c
    rho = np.corrcoef(e.T)
    assert np.abs(rho - np.eye(6)).max() < 5 / math.sqrt(n)


def test_gauss_markov_drift_stationary_sigma_and_correlation():
    """The drift d_{k+1} = f d_k + ...: lag-one autocorrelation f = exp(-Ts/tau) and, after
    the start at 0 has been forgotten, variance drift_sigma^2 (tolerance from the number of
    independent stretches, n Ts / (2 tau))."""
    n, tau = 200000, 2.0
    s = _sampled(sensors={"drift_sigma_x": 0.5, "drift_tau": tau, "seed": 5})
    d = dep.sensor_errors(s, n)[2000:, 0]
    f = math.exp(-TS / tau)
    assert abs(np.corrcoef(d[:-1], d[1:])[0, 1] - f) < 0.005
    n_ind = len(d) * TS / (2 * tau)
    assert abs(d.var() / 0.25 - 1) < 5 * math.sqrt(2 / n_ind)


def test_controller_sees_the_measurement_not_the_state(lib):
    """A constant bias b on the measured x: the controller drives the measured position onto
    the reference, so once the run has settled the true x lies b below the unbiased run's
    (and y on it): x_biased - x_clean -> -b."""
    b = 0.5
    s = _sampled(t_final=30.0)
    r0 = sampled.simulate(s, lib)
    r = sampled.simulate(s.replace(sensors={"bias_x": b}), lib)
    assert abs(r.state("x")[-1] - r0.state("x")[-1] + b) < 1e-3
    assert abs(r.state("y")[-1] - r0.state("y")[-1]) < 1e-3


def test_noise_needs_the_sampled_loop():
    s = params.fast().replace(sensors={"sigma_x": 0.1})
    with pytest.raises(params.ParameterError, match="needs the sampled-data loop"):
        params.validate(s)
    with pytest.raises(params.ParameterError, match="needs the sampled-data loop"):
        sampled.run(s)


# --- actuators ------------------------------------------------------------------------------

def test_saturation_and_rate_never_exceeded_at_the_plant_input(lib):
    """|a_k| <= tau_max, |a_k - a_(k-1)| <= rate Ts at every sample, the lag states tau_a
    (what the plant feels) inside the limits; the limits are reached (a test that they bind)."""
    act = dict(tau_u_max=1500.0, tau_r_max=20.0, rate_u_max=5000.0, rate_r_max=200.0, lag=0.2)
    r = sampled.simulate(_sampled(t_final=20.0, actuators=act), lib)
    a = r.tau_held[:-1]
    assert np.abs(a[:, 0]).max() <= act["tau_u_max"] and np.abs(a[:, 1]).max() <= 20.0
    da = np.abs(np.diff(np.vstack([[0, 0], a]), axis=0))
    assert da[:, 0].max() <= 5000.0 * TS * (1 + 1e-12)
    assert da[:, 1].max() <= 200.0 * TS * (1 + 1e-12)
    assert np.abs(r.plant_input[:, 0]).max() <= 1500.0 + 1e-9
    assert np.abs(r.plant_input[:, 1]).max() <= 20.0 + 1e-9
    assert r.stats["time_at_limit_u"] > 0 and r.stats["time_at_limit_r"] > 0
    assert np.abs(r.tau_cmd[:-1, 1]).max() > 20.0   # the controller asked for more


def test_lag_is_first_order(lib):
    """tau_a' = (a - tau_a)/lag from tau_a = 0 with a held: tau_a(Ts) = a (1 - e^(-Ts/lag))."""
    s = _sampled(actuators={"lag": 0.3})
    I = dep.plant_over_period(lib, s)
    pv = dep.plant_values(s)
    pp = [pv[n] for n in lib.names("plant", "inputs", "p")]
    env = [pv[n] for n in lib.names("plant", "inputs", "env")]
    a = [400.0, -3.0]
    x0 = [0, 0, 0, 0, 0, 0, 0, 0]
    xf = np.array(I(x0=x0, p=[*a, *pp, *env, *env, 0.0])["xf"]).ravel()
    np.testing.assert_allclose(xf[6:], np.array(a) * (1 - math.exp(-TS / 0.3)),
                               rtol=RTOL_CLOSED_FORM)


@pytest.mark.parametrize("lag", [1e-300, 1e-12, 5e-10])
def test_a_lag_below_the_time_resolution_is_refused(lag):
    """lag = 1e-300 ran: CVODES' first step underflowed ("t + h = t"), the plant never moved,
    and the run said it was complete."""
    with pytest.raises(params.ParameterError, match=re.escape(
            f"actuators.lag must be 0 (no lag) or at least the time resolution 1e-09 s, and "
            f"finite: got {lag!r}")):
        params.validate(_sampled(actuators={"lag": lag}))


def test_the_shortest_lag_is_no_lag_after_a_period(lib):
    """lag = 1e-9 s, the floor, against Ts = 20 ms: tau_a reaches the held a within the period
    (e^(-Ts/lag) = 0), and the run is the one without a lag to the integration tolerance."""
    s = _sampled(actuators={"lag": 1e-9})
    I = dep.plant_over_period(lib, s)
    pv = dep.plant_values(s)
    pp = [pv[n] for n in lib.names("plant", "inputs", "p")]
    env = [pv[n] for n in lib.names("plant", "inputs", "env")]
    a = [400.0, -3.0]
    xf = np.array(I(x0=[0] * 8, p=[*a, *pp, *env, *env, 0.0])["xf"]).ravel()
    np.testing.assert_allclose(xf[6:], a, rtol=1e-6)
    r = sampled.run(s.replace(solver={"t_final": 2.0}))
    r0 = sampled.run(s.replace(solver={"t_final": 2.0}, actuators={"lag": 0.0}))
    assert r.complete and np.abs(r.x[-1][:6] - r0.x[-1][:6]).max() < 1e-3


# --- sea ------------------------------------------------------------------------------------

def test_gauss_markov_current_stays_inside_its_bounds():
    """Speed limited to [V_min, V_max] and direction to beta0 +- direction_max at every knot;
    between knots the integrator interpolates linearly, a convex combination, so inside too.
    The noise is large enough that the limits are reached (the test binds)."""
    s = _sampled("output", "full", t_final=600.0, sea={
        "current_sigma": 0.3, "current_mu": 0.1, "current_min": 0.1, "current_max": 0.3,
        "direction_sigma": 1.0, "direction_max": 0.4})
    t = sampled.sample_times(s)
    V, beta = dep.current_speed_direction(s, t)
    assert V.min() >= 0.1 and V.max() <= 0.3
    assert np.isclose(V.min(), 0.1) and np.isclose(V.max(), 0.3)
    b0 = math.atan2(0.1, 0.2)
    assert np.abs(beta - b0).max() <= 0.4 + 1e-15
    E = dep.environment_knots(s, t)
    np.testing.assert_allclose(np.hypot(E[:, 0], E[:, 1]), V, rtol=1e-14)


@pytest.mark.parametrize("kind, tol", [("pm", 0.01), ("jonswap", 0.01)])
def test_wave_elevation_variance_is_hs2_over_16(kind, tol):
    """var zeta over one repeat period T = 2 pi / d_omega against Hs^2/16. Over exactly T the
    difference-frequency terms a_i a_j cos((w_i - w_j) t + ...) integrate to zero, so the
    record variance is sum a_j^2/2 up to the sum-frequency terms, each at most
    a_i a_j / ((w_i + w_j) T), together below m0 d_omega / (4 pi w_lo) = 0.28 % for 256
    components; the band [0.5, 5] w_p drops 0.20 % of the PM variance (closed form
    pm_band_variance) and the midpoint rule on the bands errs by less than 0.1 %; the
    JONSWAP normalization A_gamma = 1 - 0.287 ln gamma is itself good to about 0.5 %
    (DNV-RP-C205). Hence 1 %. (A 60-s run is a shorter record: its variance is random.)"""
    Hs, Tp = 2.0, 8.0
    sea = params.Sea(Hs=Hs, Tp=Tp, spectrum=kind, components=256, seed=4)
    om, a, ph = dep.wave_components(sea)
    dw = om[1] - om[0]
    T = 2 * math.pi / dw
    t = np.arange(int(T / 0.05)) * (T / int(T / 0.05))
    z = dep.wave_elevation(t, (om, a, ph))
    assert abs(z.var() / (Hs ** 2 / 16) - 1) < tol
    wp = 2 * math.pi / Tp
    assert abs(dep.pm_band_variance(Hs, Tp, 0.5 * wp, 5 * wp) / (Hs ** 2 / 16) - 1) < 0.003


def test_spectrum_closed_forms():
    """PM on [0.05, 20] rad/s: the trapezoid rule on a fine grid against the closed-form band
    integral (and that within 2e-6 of Hs^2/16); JONSWAP with gamma = 1 is PM; JONSWAP's peak
    is at w_p and its variance within 0.5 % of Hs^2/16 (the A_gamma normalization)."""
    Hs, Tp = 3.0, 10.0
    w = np.linspace(0.05, 20, 400001)
    S = dep.spectrum(w, Hs, Tp, "pm")
    band = dep.pm_band_variance(Hs, Tp, 0.05, 20.0)
    assert abs(np.trapezoid(S, w) / band - 1) < 1e-9
    assert abs(band / (Hs ** 2 / 16) - 1) < 2e-6
    np.testing.assert_allclose(dep.spectrum(w, Hs, Tp, "jonswap", 1.0), S, rtol=1e-15)
    Sj = dep.spectrum(w, Hs, Tp, "jonswap", 3.3)
    assert abs(w[np.argmax(Sj)] - 2 * math.pi / Tp) < 1e-3
    assert abs(np.trapezoid(Sj, w) / (Hs ** 2 / 16) - 1) < 0.005


def _full_plant_at_rest(lib_serialized, sea, vehicle=None):
    env0 = dict(v_Ecx=0.0, v_Ecy=0.0, tau_Ewind1=0.0, tau_Ewind2=0.0, tau_Ewind3=0.0,
                tau_Ewave1=0.0, tau_Ewave2=0.0, tau_Ewave3=0.0)
    s = _sampled("output", "full", environment=params.Environment(**env0), sea=sea)
    I = dep.plant_over_period(lib_serialized, s)
    pv = dep.plant_values(s)
    pp = [pv[n] for n in lib_serialized.names("plant_full", "inputs", "p")]
    return s, I, pp, s.vehicle.m_RB + s.vehicle.m_A, s.vehicle.d_l


def test_integrated_wave_load_against_its_closed_form(lib_serialized):
    """With psi = 0, v = r = 0, no current, wind or thrust, and only the surge wave gain, (1)
    is m u' = -d_l u + G zeta(t) (the Coriolis terms vanish with v = r = 0); from u(0) = 0
    u(t) = sum_j (G a_j/m) [(l cos(w_j t + phi_j) + w_j sin(w_j t + phi_j))
    - e^(-l t)(l cos phi_j + w_j sin phi_j)] / (l^2 + w_j^2), l = d_l/m. The plant is stepped
    period by period through the departures' integrator: a wave load held over each period
    would miss this by far more than the tolerance (checked)."""
    G = 300.0
    sea = {"Hs": 1.5, "Tp": 6.0, "components": 32, "wave_gain_x": G, "wave_gain_y": 0.0,
           "wave_gain_n": 0.0}
    s, I, pp, m, d = _full_plant_at_rest(lib_serialized, sea)
    om, a, ph = dep.wave_components(s.sea)
    lam = d / m
    x = np.zeros(6)
    env = np.zeros(8)
    T_end, u_num = 10.0, []
    n = int(round(T_end / TS))
    for k in range(n):
        x = np.array(I(x0=x, p=[0, 0, *pp, *env, *env, k * TS])["xf"]).ravel()
        u_num.append(x[3])
    t = (np.arange(n) + 1) * TS
    arg = np.multiply.outer(t, om) + ph
    u_exact = ((G * a / m) * (lam * np.cos(arg) + om * np.sin(arg)
                              - np.exp(-lam * t)[:, None] * (lam * np.cos(ph) + om * np.sin(ph)))
               / (lam ** 2 + om ** 2)).sum(axis=1)
    scale = np.abs(u_exact).max()
    assert scale > 1e-2
    np.testing.assert_allclose(u_num, u_exact, rtol=0, atol=RTOL_CLOSED_FORM * 10 * scale)
    assert abs(x[4]) < 1e-12 and abs(x[2]) < 1e-12
    # the same load held at its value at t_k over each period (zero-order hold) is far off
    u, held = 0.0, []
    for k in range(n):
        F = G * dep.wave_elevation(k * TS, (om, a, ph))
        u = F / d + (u - F / d) * math.exp(-lam * TS)
        held.append(u)
    assert np.abs(np.array(held) - u_exact).max() > 1e3 * RTOL_CLOSED_FORM * 10 * scale


def test_varying_current_adds_m_A_times_its_derivative(lib_serialized):
    """A current ramping in x, v_Ecx = c t, psi = 0, no loads: (1) gives m u' = m_A c
    - d_l (u - c t), so u(t) = c t - m_RB c/d_l + (u0 + m_RB c/d_l) e^(-d_l t/m). Without the
    nu_c' term of the varying current the plant would follow c t - m c/d_l instead."""
    s, I, pp, m, d = _full_plant_at_rest(lib_serialized, {"current_sigma": 0.0})
    c = 0.02
    x = np.zeros(6)
    n = 100
    for k in range(n):
        e0 = np.array([c * k * TS, 0, 0, 0, 0, 0, 0, 0])
        e1 = np.array([c * (k + 1) * TS, 0, 0, 0, 0, 0, 0, 0])
        x = np.array(I(x0=x, p=[0, 0, *pp, *e0, *e1, k * TS])["xf"]).ravel()
    t = n * TS
    m_RB = s.vehicle.m_RB
    u_exact = c * t - m_RB * c / d + (m_RB * c / d) * math.exp(-d * t / m)
    assert abs(x[3] - u_exact) < RTOL_CLOSED_FORM * 10 * abs(u_exact)


def test_model_error_scales_the_plant_only(lib):
    """Surge decay of the reduced plant from u0 with no thrust and no load: u = u0
    e^(-f_d d_l t / (f_RB m_RB + f_A m_A)) with the plant's factors; the controller's p keeps
    the nominal vehicle."""
    me = {"m_RB": 1.3, "m_A": 0.8, "d_l": 1.7}
    s = _sampled(model_error=me, loads=params.Loads(0.0, 0.0, 0.0))
    I = dep.plant_over_period(lib, s)
    pv = dep.plant_values(s)
    pp = [pv[n] for n in lib.names("plant", "inputs", "p")]
    xf = np.array(I(x0=[0, 0, 0, 1.0, 0, 0], p=[0, 0, *pp, 0, 0, 0, 0, 0, 0, 0.0])["xf"]).ravel()
    v = s.vehicle
    expect = math.exp(-1.7 * v.d_l * TS / (1.3 * v.m_RB + 0.8 * v.m_A))
    assert abs(xf[3] - expect) < RTOL_CLOSED_FORM
    assert s.named_values()["m_RB"] == v.m_RB


# --- bad input ------------------------------------------------------------------------------

@pytest.mark.parametrize("group, key, value, words", [
    ("sensors", "sigma_x", -0.1, ">= 0"),
    ("sensors", "sigma_psi", math.nan, ">= 0"),
    ("sensors", "drift_tau", 0.0, "positive"),
    ("actuators", "tau_u_max", 0.0, "> 0"),
    ("actuators", "tau_r_max", -5.0, "> 0"),
    ("actuators", "rate_u_max", math.nan, "> 0"),
    ("actuators", "lag", -1.0, "0 (no lag) or at least"),
    ("sea", "Hs", -1.0, ">= 0"),
    ("sea", "Tp", 0.0, "positive"),
    ("sea", "Tp", math.inf, "positive"),
    ("model_error", "d_l", 0.0, "positive"),
    ("model_error", "J", -1.0, "positive"),
    ("model_error", "m_A", math.inf, "positive"),
])
def test_bad_input_names_key_and_value(group, key, value, words):
    s = _sampled("output", "full", **{group: {key: value}})
    with pytest.raises(params.ParameterError) as e:
        params.validate(s)
    msg = str(e.value)
    assert f"{group}.{key}" in msg and words in msg and repr(float(value)) in msg


def test_sea_needs_the_full_model():
    with pytest.raises(params.ParameterError, match="full model"):
        params.validate(_sampled(sea={"Hs": 1.0}))


@pytest.mark.parametrize("argv, words", [
    (["--departure", "sea.Hs=-2", "--plant", "full", "--sample-time", "0.05"],
     "sea.Hs must be >= 0 and finite (m): got -2.0"),
    (["--departure", "sensors.sigma_x=0.1"], "needs the sampled-data loop"),
    (["--departure", "sensors.nope=1", "--sample-time", "0.05"], "unknown key 'nope'"),
])
def test_cli_bad_departure_is_one_line_exit_2(argv, words):
    p = subprocess.run([sys.executable, "-m", "odin", "sim", "--no-plot", *argv],
                       capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert words in p.stderr and "Traceback" not in p.stderr


# --- Monte Carlo ----------------------------------------------------------------------------

def test_montecarlo_draws_departures_and_reports_robustness_columns(tmp_path):
    from odin import montecarlo
    base = _sampled(t_final=6.0)
    ranges = montecarlo.parse_draws(["sensors.sigma_x=0.01:0.2",
                                     "model_error.d_l=0.7:1.3"])
    d = montecarlo.Draws(base, 0, 10.0, False, draws=ranges)
    s0, s1 = d.scenario(0), d.scenario(1)
    assert 0.01 <= s0.sensors.sigma_x <= 0.2 and s0.sensors.sigma_x != s1.sensors.sigma_x
    assert s0.sensors.seed != s1.sensors.seed
    # without draws a run is what it was before (the departure draws come last)
    assert montecarlo.Draws(base, 0, 10.0, False).scenario(0).initial == s0.initial
    rows = montecarlo.run_chunk(montecarlo._as_dict(base), [0, 1], 0, 10.0, False, "tanh",
                                "auto", ranges)
    for r in rows:
        assert r["status"] == "ok"
        for c in montecarlo.ROBUST:
            assert math.isfinite(r[c]), c
        assert r["rms_position"] > 0
        assert 0.7 <= r["model_error.d_l"] <= 1.3   # the drawn value, in its own column
    with pytest.raises(params.ParameterError, match="not a departure table"):
        montecarlo.parse_draws(["gains.k21=1:2"])
    with pytest.raises(params.ParameterError, match="LO <= HI"):
        montecarlo.parse_draws(["sensors.sigma_x=0.3:0.1"])


# --- the departures in the C loop (reduced model, no lag) -----------------------------------

RTOL_C_LOOP = 1e-7   # dop853 at 1e-10 against CVODES at 1e-13 over 20 s (measured <= 4e-9)


@pytest.mark.parametrize("groups", [
    {"sensors": {"sigma_x": 0.05, "sigma_y": 0.05, "sigma_psi": 0.005, "bias_x": 0.02,
                 "seed": 3}},
    {"actuators": {"tau_u_max": 1900.0, "tau_r_max": 40.0, "rate_u_max": 5000.0,
                   "rate_r_max": 200.0}},
    {"actuators": {"tau_u_max": 1900.0, "tau_r_max": 40.0}},
    {"model_error": {"m_RB": 1.1, "m_A": 1.1, "J": 0.9, "d_l": 1.2, "d_r": 0.8}}],
    ids=["sensors", "saturation-rate", "saturation", "model-error"])
def test_departures_in_the_c_loop_follow_cvodes(lib, groups):
    """With the reduced model and no thruster lag the departures run in odin.sampled's C loop
    (sensor errors added to the measurement, saturation and rate limit operation for
    operation as period_function writes them, the plant's own parameters): the states, the
    commanded and applied controls and the time at the limits follow the CVODES path at
    rtol = atol = 1e-13."""
    s = _sampled(**groups, solver={"integrator": "auto"})
    assert params.departures_active(s)
    r = sampled.simulate(s, lib)
    ref = sampled.simulate(s.replace(solver={"integrator": "cvodes", "rtol": 1e-13,
                                         "atol": 1e-13}), lib)
    assert r.stats["integrator"] == "dop853" and ref.stats["integrator"] == "cvodes"
    err = np.max(np.abs(r.x - ref.x) / np.maximum(np.abs(ref.x), 1.0))
    assert err < RTOL_C_LOOP, err
    for a, b in ((r.tau_cmd, ref.tau_cmd), (r.tau_held, ref.tau_held)):
        np.testing.assert_allclose(a[:-1], b[:-1], rtol=RTOL_C_LOOP, atol=1e-6)
    assert r.stats["time_at_limit_u"] == ref.stats["time_at_limit_u"]
    assert r.stats["time_at_limit_r"] == ref.stats["time_at_limit_r"]


def test_departures_that_change_the_plant_stay_on_cvodes(lib):
    """A thruster lag (extra plant states) or the full model's sea: CVODES under auto, and an
    explicit dop853 is refused naming why."""
    lagged = _sampled(actuators={"lag": 0.2}, solver={"integrator": "auto"})
    assert sampled.simulate(lagged, lib).stats["integrator"] == "cvodes"
    with pytest.raises(params.ParameterError, match="thruster lag"):
        sampled.simulate(lagged.replace(solver={"integrator": "dop853"}), lib)
    sea = _sampled("output", "full", sea={"Hs": 1.0, "Tp": 8.0}, t_final=2.0,
                   solver={"integrator": "dop853"})
    with pytest.raises(params.ParameterError, match="full model"):
        sampled.simulate(sea, lib)
