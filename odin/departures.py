"""Departures from the theory: sensor noise, actuator limits, a varying sea, model error.

The paper's guarantees hold for exact measurements, unlimited actuators, constant loads inside
the bounds (8) and an exact model. This module runs the sampled-data loop of odin.sampled with
any of the scenario tables [sensors], [actuators], [sea], [model_error] (odin.params) active;
all are off by default, and a scenario with none active never comes here (odin.sampled runs
unchanged, so the Section 6 numbers stay identical).

What the plant integrator sees (CVODES over each period [t_k, t_k + Ts], time t inside it;
with the reduced model and no thruster lag the plant's equations are those of odin.sampled,
and under solver.integrator 'auto' the run goes through its C loop with dop853, the sensor
errors, limits and plant parameters passed in, see odin_sampled_run):
- the actuator output a_k held over the period (after saturation and the per-sample rate limit),
  or with a thruster lag the lag states tau_a (integrated with the plant);
- the plant's own parameters (vehicle scaled by [model_error]);
- with [sea], the environment of the full model (1) as a function of time: the Gauss-Markov
  current and gusts are generated at the samples and interpolated linearly inside the period
  (continuous, piecewise linear; the current's time derivative enters nu_c' = d/dt(J^-1(psi)
  v_Ec), a term the generated plant_full omits because it takes v_Ec constant), and the wave
  load G zeta(t) is the sum of sinusoids evaluated at t_k + t inside the right-hand side, never
  held. The right-hand side is a CasADi expression built at run time from the generated plant
  function; no SymPy.

The controller sees only the measurement: eta (output feedback) or eta and nu (state
feedback) plus the [sensors] errors drawn at each sample.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from . import core, loader, params, sampled

MEAS = sampled.MEAS
BAND = (0.5, 5.0)   # synthesized wave band [omega_lo, omega_hi] in units of omega_p
SEED_SENSORS, SEED_SEA = 101, 202   # stream labels: sensors and sea draw independent streams


# --- spectra and the synthesized sea ---------------------------------------------------------

def spectrum(omega, Hs, Tp, kind="jonswap", gamma=3.3):
    """Wave spectrum S(omega) (m^2 s/rad) of significant height Hs (m), peak period Tp (s).

    Pierson-Moskowitz: S_PM(w) = 5/16 Hs^2 w_p^4 w^-5 exp(-5/4 (w_p/w)^4), w_p = 2 pi/Tp;
    its integral over (0, inf) is Hs^2/16 exactly. JONSWAP: S_J(w) = A_gamma S_PM(w)
    gamma^exp(-(w - w_p)^2 / (2 s^2 w_p^2)), s = 0.07 for w <= w_p, 0.09 above, with the
    normalization A_gamma = 1 - 0.287 ln(gamma) (DNV-RP-C205 (2010), Eqs. 3.5.5.1-3.5.5.3;
    gamma = 1 is PM). The closed form is written here rather than taken from a library: the
    packages that provide it (wavespectra, mhkit) bring an xarray-based stack for one formula.
    """
    w = np.asarray(omega, dtype=float)
    wp = 2 * math.pi / Tp
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        S = 5.0 / 16.0 * Hs ** 2 * wp ** 4 * w ** -5.0 * np.exp(-1.25 * (wp / w) ** 4)
    S = np.where(w > 0, S, 0.0)
    if kind == "pm":
        return S
    s = np.where(w <= wp, 0.07, 0.09)
    return (1 - 0.287 * math.log(gamma)) * S * gamma ** np.exp(-(w - wp) ** 2
                                                                 / (2 * s ** 2 * wp ** 2))


def pm_band_variance(Hs, Tp, lo, hi):
    """int_lo^hi S_PM dw = Hs^2/16 (exp(-5/4 (w_p/hi)^4) - exp(-5/4 (w_p/lo)^4)), m^2
    (d/dw exp(-5/4 w_p^4 w^-4) = 16/Hs^2 S_PM)."""
    wp = 2 * math.pi / Tp
    return Hs ** 2 / 16 * (math.exp(-1.25 * (wp / hi) ** 4) - math.exp(-1.25 * (wp / lo) ** 4))


def wave_components(sea: params.Sea):
    """zeta(t) = sum_j a_j cos(omega_j t + phi_j): omega_j the centres of ``components`` equal
    bands d_omega on BAND * omega_p, a_j = sqrt(2 S(omega_j) d_omega), phi_j uniform on
    [0, 2 pi) from the sea's seed. The record repeats after 2 pi / d_omega (s).
    Returns (omega rad/s, a m, phi rad)."""
    wp = 2 * math.pi / sea.Tp
    lo, hi = BAND[0] * wp, BAND[1] * wp
    n = sea.components
    dw = (hi - lo) / n
    omega = lo + (np.arange(n) + 0.5) * dw
    a = np.sqrt(2 * spectrum(omega, sea.Hs, sea.Tp, sea.spectrum, sea.gamma) * dw)
    rng = np.random.default_rng(np.random.SeedSequence([sea.seed, SEED_SEA, 0]))
    phi = rng.uniform(0, 2 * math.pi, n)
    return omega, a, phi


def wave_elevation(t, comps):
    """zeta(t) = sum_j a_j cos(omega_j t + phi_j), m."""
    omega, a, phi = comps
    t = np.asarray(t, dtype=float)
    return np.cos(np.multiply.outer(t, omega) + phi) @ a


def _gauss_markov(rng, n, dt, sigma, tc):
    """x_{k+1} = e^(-dt/tc) x_k + sigma sqrt(1 - e^(-2 dt/tc)) n_k, x_0 = 0: the exact
    discretization of x' = -x/tc + w with stationary standard deviation sigma."""
    x = np.zeros(n)
    if sigma == 0:
        return x
    f = math.exp(-dt / tc)
    g = sigma * math.sqrt(1 - f * f)
    w = rng.standard_normal(n)
    for k in range(1, n):
        x[k] = f * x[k - 1] + g * w[k]
    return x


def sensor_errors(s: params.Scenario, n):
    """Measurement errors at n samples t_k = k Ts, shape (n, 6) in the order of MEAS:
    white noise + bias + Gauss-Markov drift (eta), white noise (nu)."""
    se, Ts = s.sensors, s.controller.sample_time
    rng = np.random.default_rng(np.random.SeedSequence([se.seed, SEED_SENSORS]))
    out = np.zeros((n, 6))
    for j, c in enumerate(MEAS):
        sig = getattr(se, f"sigma_{c}")
        if sig > 0:
            out[:, j] = sig * rng.standard_normal(n)
    for j, c in enumerate(("x", "y", "psi")):
        out[:, j] += getattr(se, f"bias_{c}")
        out[:, j] += _gauss_markov(rng, n, Ts, getattr(se, f"drift_sigma_{c}"), se.drift_tau)
    return out


def current_speed_direction(s: params.Scenario, t):
    """Fossen's current model at the times t (s, equally spaced): V_c = |v_Ec| + dV,
    beta_c = atan2(v_Ecy, v_Ecx) + dbeta, dV and dbeta first-order Gauss-Markov (exact
    discretization), V_c limited to [current_min, current_max] and |dbeta| to direction_max by
    saturation. Returns (V_c m/s, beta_c rad)."""
    sea, env = s.sea, s.environment
    rng = np.random.default_rng(np.random.SeedSequence([sea.seed, SEED_SEA, 1]))
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    V0, b0 = math.hypot(env.v_Ecx, env.v_Ecy), math.atan2(env.v_Ecy, env.v_Ecx)
    dV = _gauss_markov(rng, len(t), dt, sea.current_sigma, 1 / sea.current_mu)
    db = _gauss_markov(rng, len(t), dt, sea.direction_sigma, 1 / sea.direction_mu)
    V = np.clip(V0 + dV, sea.current_min, sea.current_max) if sea.current_sigma > 0 \
        else np.full(len(t), V0)
    beta = b0 + np.clip(db, -sea.direction_max, sea.direction_max)
    return V, beta


def environment_knots(s: params.Scenario, t):
    """The full model's env vector (v_Ecx, v_Ecy, tau_Ewind1..3, tau_Ewave1..3) at the samples
    t, without the wave-frequency part (evaluated inside the right-hand side): shape
    (len(t), 8). Interpolated linearly between samples by the plant integrator."""
    env, sea = s.environment, s.sea
    E = np.tile([env.v_Ecx, env.v_Ecy, env.tau_Ewind1, env.tau_Ewind2, env.tau_Ewind3,
                 env.tau_Ewave1, env.tau_Ewave2, env.tau_Ewave3], (len(t), 1)).astype(float)
    if sea.current_sigma > 0 or sea.direction_sigma > 0:
        V, beta = current_speed_direction(s, t)
        E[:, 0], E[:, 1] = V * np.cos(beta), V * np.sin(beta)
    rng = np.random.default_rng(np.random.SeedSequence([sea.seed, SEED_SEA, 2]))
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    for j, c in enumerate(("x", "y", "n")):
        E[:, 2 + j] += _gauss_markov(rng, len(t), dt, getattr(sea, f"gust_sigma_{c}"),
                                     sea.gust_tau)
    return E


def wave_gain(sea):
    """(G_x N/m, G_y N/m, G_n N m/m): earth-fixed wave load per unit elevation."""
    return np.array([sea.wave_gain_x, sea.wave_gain_y, sea.wave_gain_n])


def true_loads(s: params.Scenario, t, E):
    """tau_E(t_k) of (7) the plant feels at the samples (N, N, N m): with the full plant
    D_plant v_Ec + tau_Ewind + tau_Ewave + G zeta (docs/errata.md, (5)), else [loads]."""
    if s.solver.plant != "full":
        L = s.loads
        return np.tile([L.tau_Eu, L.tau_Ev, L.tau_Er], (len(t), 1))
    d_l = s.vehicle.d_l * s.model_error.d_l
    L = np.column_stack([d_l * E[:, 0] + E[:, 2] + E[:, 5], d_l * E[:, 1] + E[:, 3] + E[:, 6],
                         E[:, 4] + E[:, 7]])
    if s.sea.Hs > 0:
        L = L + np.outer(wave_elevation(t, wave_components(s.sea)), wave_gain(s.sea))
    return L


def plant_values(s: params.Scenario):
    """The plant's parameters by name: the controller's, with the vehicle scaled by
    [model_error] (J scales J_RB and J_A)."""
    v, me = s.vehicle, s.model_error
    vals = s.named_values()
    vals.update(m_RB=v.m_RB * me.m_RB, m_A=v.m_A * me.m_A, J_RB=v.J_RB * me.J,
                J_A=v.J_A * me.J, d_l=v.d_l * me.d_l, d_r=v.d_r * me.d_r)
    return vals


# --- the plant over one period, with time-varying inputs ---------------------------------------

def plant_integrator(lib, s: params.Scenario):
    """CVODES over [0, Ts] of the plant (7) or (1) with inputs P = (a (2), p_plant, env_k,
    env_k+1, t_k): env(t) = env_k + (env_k+1 - env_k) t/Ts, plus G zeta(t_k + t) on the wave
    load; nu' += (M_RB + M_A)^-1 M_A J^-1(psi) v_Ec' (the part of nu_c' = d/dt(J^-1 v_Ec) from
    a varying current; the rotation part is in plant_full); with a lag the states tau_a,
    tau_a' = (a - tau_a)/lag, drive the plant."""
    so, c, act = s.solver, s.controller, s.actuators
    full = so.plant == "full"
    # the compiled plant_full carries no Jacobian, CVODES needs one: its serialized twin
    plant = (loader.library(lib.sigma, "serialized").function("plant_full") if full
             else lib.function("plant"))
    pnames = lib.names("plant_full" if full else "plant", "inputs", "p")
    n_p, n_env = plant.size1_in(2), plant.size1_in(3)
    Ts = float(c.sample_time)
    lag = act.lag > 0
    t = ca.MX.sym("t")
    X = ca.MX.sym("x", 8 if lag else 6)
    P = ca.MX.sym("P", 2 + n_p + 2 * n_env + 1)
    a, pp = P[:2], P[2:2 + n_p]
    e0, e1 = P[2 + n_p:2 + n_p + n_env], P[2 + n_p + n_env:2 + n_p + 2 * n_env]
    tk = P[-1]
    env = e0 + (e1 - e0) * (t / Ts)
    if full and s.sea.Hs > 0:
        omega, amp, phi = wave_components(s.sea)
        zeta = ca.dot(ca.DM(amp), ca.cos(ca.DM(omega) * (tk + t) + ca.DM(phi)))
        env = ca.vertcat(env[:5], env[5:8] + ca.DM(wave_gain(s.sea)) * zeta)
    tau_in = X[6:8] if lag else a
    ode = plant(X[:6], tau_in, pp, env)
    if full:
        m_RB, m_A = pp[pnames.index("m_RB")], pp[pnames.index("m_A")]
        vdot = (e1[:2] - e0[:2]) / Ts
        cp, sp = ca.cos(X[2]), ca.sin(X[2])
        k = m_A / (m_RB + m_A)
        ode = ca.vertcat(ode[:3], ode[3] + k * (cp * vdot[0] + sp * vdot[1]),
                         ode[4] + k * (-sp * vdot[0] + cp * vdot[1]), ode[5])
    if lag:
        ode = ca.vertcat(ode, (a - X[6:8]) / act.lag)
    return ca.integrator("plant_departures", "cvodes", {"t": t, "x": X, "p": P, "ode": ode},
                         0.0, Ts, {"abstol": so.atol, "reltol": so.rtol,
                                   "max_num_steps": so.max_num_steps})


def _limit(x, lim):
    return x if math.isinf(lim) else ca.fmin(ca.fmax(x, -lim), lim)


def period_function(lib, s: params.Scenario):
    """One sample period with the departures: (z, cmd_k, p, p_plant, env_k, env_k+1, e_k, t_k)
    -> (z at t_k + Ts, a_k applied, tau_k commanded, tau_hat_k). z = (plant (6), lag states
    (2, with a lag), xi, ref, pre, a_(k-1) (2, with a rate limit)); e_k the sensor errors."""
    mode, c, act = s.solver.feedback, s.controller, s.actuators
    step = lib.function(f"step_{mode}")
    integ = plant_integrator(lib, s)
    i_meas = sampled.meas_indices(lib, mode)
    lag = act.lag > 0
    rate = not (math.isinf(act.rate_u_max) and math.isinf(act.rate_r_max))
    nxp = 8 if lag else 6
    nx = step.size1_in(3)
    nz = nxp + nx + 9 + (2 if rate else 0)
    z = ca.MX.sym("z", nz)
    cmd, tk = ca.MX.sym("cmd", 3), ca.MX.sym("tk")
    n_p = step.size1_in(7)   # the plant takes the same parameter elements as the step
    n_env = (integ.size1_in(integ.index_in("p")) - 3 - n_p) // 2
    p, pp = ca.MX.sym("p", n_p), ca.MX.sym("pp", n_p)
    e0, e1 = ca.MX.sym("e0", n_env), ca.MX.sym("e1", n_env)
    err = ca.MX.sym("err", 6)
    xp = z[:nxp]
    xi, ref, pre = z[nxp:nxp + nx], z[nxp + nx:nxp + nx + 6], z[nxp + nx + 6:nxp + nx + 9]
    meas = ca.vertcat(*[xp[i] + err[i] for i in i_meas])
    tau, tau_hat, xi1, ref1, pre1 = step(c.sample_time, c.substeps, meas, xi, ref, pre, cmd, p)
    sat = ca.vertcat(_limit(tau[0], act.tau_u_max), _limit(tau[1], act.tau_r_max))
    if rate:
        prev = z[nz - 2:]
        Ts = c.sample_time
        a = prev + ca.vertcat(_limit(sat[0] - prev[0], act.rate_u_max * Ts),
                              _limit(sat[1] - prev[1], act.rate_r_max * Ts))
    else:
        a = sat
    xp1 = integ(x0=xp, p=ca.vertcat(a, pp, e0, e1, tk))["xf"]
    parts = [xp1, xi1, ref1, pre1] + ([a] if rate else [])
    return ca.Function("period_departures", [z, cmd, p, pp, e0, e1, err, tk],
                       [ca.vertcat(*parts), a, tau, tau_hat],
                       ["z", "cmd", "p", "p_plant", "env0", "env1", "err", "tk"],
                       ["z_next", "a", "tau", "tau_hat"])


def simulate(s: params.Scenario, lib: loader.Library = None, validate=True) -> core.Result:
    """The sampled-data loop of odin.sampled with the departures of ``s`` (also when none is
    active: the tests compare that with odin.sampled). Besides the Result of odin.sampled:
    ``tau_held`` the actuator output at the plant input (N, N m), ``tau_cmd`` the controller's
    command, ``loads`` the true tau_E at the samples, ``meas_errors`` the sensor errors, and
    stats ``time_at_limit_u``/``_r`` (fraction of samples at the saturation or rate limit)."""
    if validate:
        params.validate(s)
    c, so = s.controller, s.solver
    if c.sample_time is None:
        raise params.ParameterError("the departures need the sampled-data loop: set "
                                    "controller.sample_time (--sample-time TS)")
    lib = lib or loader.library(so.sigma)
    mode, act = so.feedback, s.actuators
    full = so.plant == "full"
    lag = act.lag > 0
    # the plant's equations unchanged (reduced model, no thruster lag): the C loop of
    # odin.sampled with the sensor errors, the limits and the plant's own parameters
    in_c = not full and not lag and sampled.plant_integrator(s, lib) == "dop853"
    if so.integrator == "dop853" and not in_c:
        raise params.ParameterError(
            "solver.integrator = dop853 (--integrator dop853): with "
            + ("the full model (1)" if full else "a thruster lag (actuators.lag > 0)")
            + " the departures' plant is integrated by CVODES only (its right-hand side is "
            "built at run time, not in the compiled library); choose auto or cvodes")
    pname = "plant_full" if full else "plant"
    values, pvals = s.named_values(), plant_values(s)
    p = np.array([values[n] for n in lib.names(f"step_{mode}", "inputs", "p")])
    pp = np.array([pvals[n] for n in lib.names(pname, "inputs", "p")])
    t = sampled.sample_times(s)
    K = len(t) - 1
    cmd = sampled.commands(s, t)
    if full:
        E = environment_knots(s, t)
    else:
        E = np.tile([pvals[n] for n in lib.names(pname, "inputs", "env")], (K + 1, 1))
    err = sensor_errors(s, K + 1)
    z0, order = sampled.initial_z(lib, s)
    rate = not (math.isinf(act.rate_u_max) and math.isinf(act.rate_r_max))
    if lag:   # thrusters start at rest
        z0 = np.concatenate([z0[:6], [0.0, 0.0], z0[6:]])
        order = order[:6] + ["tau_a_u", "tau_a_r"] + order[6:]
    if rate:
        z0 = np.concatenate([z0, [0.0, 0.0]])
        order = order + ["a_u_prev", "a_r_prev"]
    if in_c:
        TC = np.full((K + 1, 2), np.nan)
        limits = [act.tau_u_max, act.tau_r_max, act.rate_u_max * c.sample_time,
                  act.rate_r_max * c.sample_time, 1.0 if rate else 0.0]
        Z, A, failure, _ = sampled.run_in_c(lib, s, pname, z0, cmd, p, E[0], 0, pp=pp,
                                            err=err, limits=limits, commanded=TC)
        return _result(lib, s, t, cmd, E, err, Z, A, TC, order, failure, K, lag, rate,
                       "dop853")
    F = period_function(lib, s)
    Z = np.empty((K + 1, z0.size))
    Z[0] = z0
    A = np.full((K + 1, 2), np.nan)
    TC = np.full((K + 1, 2), np.nan)
    failure, k, maps = None, 0, {}
    while k < K:
        n = min(sampled.CHUNK, K - k)
        Fm = maps.get(n) or maps.setdefault(n, F.mapaccum("chunk", n, [0], [0]))
        args = (cmd[k:k + n].T, p, pp, E[k:k + n].T, E[k + 1:k + n + 1].T, err[k:k + n].T,
                t[k:k + n][None, :])
        try:
            zs, a_s, tc, _ = Fm(Z[k], *args)
            Z[k + 1:k + n + 1] = np.array(zs).T
            A[k:k + n], TC[k:k + n] = np.array(a_s).T, np.array(tc).T
            k += n
        except RuntimeError:
            for j in range(k, k + n):
                try:
                    zj, aj, tj, _ = F(Z[j], cmd[j], p, pp, E[j], E[j + 1], err[j], t[j])
                except RuntimeError as e:
                    failure = (j, e)
                    break
                Z[j + 1] = np.array(zj).ravel()
                A[j], TC[j] = np.array(aj).ravel(), np.array(tj).ravel()
            if failure:
                break
            k += n
        if not np.all(np.isfinite(Z[k])):
            failure = (k, RuntimeError("non-finite state"))
            break
    return _result(lib, s, t, cmd, E, err, Z, A, TC, order, failure, K, lag, rate, "cvodes")


def _result(lib, s, t, cmd, E, err, Z, A, TC, order, failure, K, lag, rate, integrator):
    """The Result of a run with departures from the states z, applied (A) and commanded (TC)
    controls at the samples; raises SimulationError with it on failure."""
    c, mode, act = s.controller, s.solver.feedback, s.actuators
    last = K if failure is None else failure[0]
    keep = sampled._output_indices(s, last)
    x_cl = sampled._closed_loop_state(lib, mode, Z[keep], order)
    result = sampled._finish(lib, s, t[keep], x_cl, cmd[keep], failure is None)
    done = slice(0, max(last, 1))
    lim = np.array([act.tau_u_max, act.tau_r_max])
    rlim = np.array([act.rate_u_max, act.rate_r_max]) * c.sample_time
    at = np.abs(TC[done]) >= lim
    if rate:
        prev = np.vstack([[0.0, 0.0], A[done][:-1]])
        at |= np.abs(np.clip(TC[done], -lim, lim) - prev) > rlim * (1 - 1e-12)
    result.stats.update(integrator=integrator, sample_time=c.sample_time, substeps=c.substeps,
                        samples=last + 1,
                        departures=params.departures_active(s),
                        time_at_limit_u=float(at[:, 0].mean()),
                        time_at_limit_r=float(at[:, 1].mean()))
    result.tau_held, result.tau_cmd = A[keep], TC[keep]
    # at a limit in the period from each sample (none starts at the last)
    at_sample = np.zeros((last + 1, 2), dtype=bool)
    at_sample[:min(len(at), last)] = at[:last]
    result.at_limit = at_sample[keep]
    result.loads = true_loads(s, t[keep], E[keep])
    result.meas_errors = err[keep]
    result.plant_input = Z[keep][:, 6:8] if lag else A[keep]
    if failure is not None:
        j, e = failure
        state = ", ".join(f"{nm}={v:.6g}" for nm, v in zip(order, Z[j]))
        raise core.SimulationError(
            f"the sampled-data loop with departures {params.departures_active(s)} failed in "
            f"the period starting at t = {t[j]:g} s from the state {state}: "
            f"{str(e).splitlines()[-1]}. Samples up to t = {t[j]:g} s are kept in this "
            "error's result. Try smaller departures, a smaller controller.sample_time or more "
            "controller.substeps.", result)
    return result


def metrics(r: core.Result) -> dict:
    """Robustness columns of a run: RMS position error sqrt(mean(X1e1^2 + X1e2^2)) (m) and
    RMS heading error (rad) over the second half of the run, peak |tau_u| (N), |tau_r| (N m) at
    the plant input, fraction of samples at an actuator limit, the largest excursion of the
    true load outside (8) (N or N m), the largest |tau_hat - tau_E| over the second half."""
    e = r.diag["errors"]
    late = r.t >= r.t[-1] / 2 - 1e-9
    s = r.scenario
    lo, hi = (np.array(v) for v in s.bounds.lo_hi())
    L = getattr(r, "loads", None)
    if L is None:
        tl = s.true_loads()
        L = np.tile([tl.tau_Eu, tl.tau_Ev, tl.tau_Er], (len(r.t), 1))
    exc = float(max(0.0, (lo - L).max(), (L - hi).max()))
    est = float(np.abs(r.diag["tau_hat"][late] - L[late]).max())
    peak = np.nanmax(np.abs(r.tau_held), axis=0)
    st = r.stats
    return dict(rms_position=float(np.sqrt(np.mean(e[late, 0] ** 2 + e[late, 1] ** 2))),
                rms_heading=float(np.sqrt(np.mean(e[late, 4] ** 2))),
                peak_tau_u=float(peak[0]), peak_tau_r=float(peak[1]),
                time_at_limit=float(max(st.get("time_at_limit_u", 0.0),
                                        st.get("time_at_limit_r", 0.0))),
                max_load_excursion=exc, max_estimate_error=est)
