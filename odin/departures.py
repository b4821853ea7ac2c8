"""Departures from the theory: sensor noise, actuator limits, a varying sea, model error.

The paper's guarantees hold for exact measurements, unlimited actuators, constant loads inside
the bounds (8) and an exact model. The scenario tables [sensors], [actuators], [sea],
[model_error] (odin.params) break each on purpose; all are off by default. This module holds
their physics (spectra, the synthesized sea, Gauss-Markov processes, the plant's parameters
under model error, the plant over one period with time-varying inputs) and the ``Plan`` that
says how they plug into the one sampled-data loop of odin.sampled: what is added to the
measurement, what happens between the command and the plant, and what the plant is. With no
table active the plan is neutral and the loop is exactly the one without departures.

What the plant integrator sees (over each period [t_k, t_k + Ts], time t inside it; with the
reduced model and no thruster lag the plant's equations are the generated ones, and under
solver.integrator 'auto' the run goes through the C loop with dop853, the sensor errors, limits
and plant parameters passed in, see odin_sampled_run; otherwise CVODES on plant_over_period):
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

import dataclasses
import math

import casadi as ca
import numpy as np

from . import core, loader, params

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
    """Measurement errors at n samples t_k = k Ts, shape (n, 6) in the order of core.PLANT_STATES:
    white noise + bias + Gauss-Markov drift (eta), white noise (nu)."""
    se, Ts = s.sensors, s.controller.sample_time
    rng = np.random.default_rng(np.random.SeedSequence([se.seed, SEED_SENSORS]))
    out = np.zeros((n, 6))
    for j, c in enumerate(core.PLANT_STATES):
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

def plant_over_period(lib, s: params.Scenario):
    """CVODES over [0, Ts] of the plant (7) or (1) with inputs P = (a (2), p_plant, env_k,
    env_k+1, t_k): env(t) = env_k + (env_k+1 - env_k) t/Ts, plus G zeta(t_k + t) on the wave
    load; nu' += (M_RB + M_A)^-1 M_A J^-1(psi) v_Ec' (the part of nu_c' = d/dt(J^-1 v_Ec) from
    a varying current; the rotation part is in plant_full); with a lag the states tau_a,
    tau_a' = (a - tau_a)/lag, drive the plant."""
    so, c, act = s.solver, s.controller, s.actuators
    full = so.plant == "full"
    # the compiled plant_full carries no Jacobian, CVODES needs one: its serialized twin
    plant = (loader.library(lib.saturation, "serialized").function("plant_full") if full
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


@dataclasses.dataclass(frozen=True)
class Plan:
    """How the departures of a scenario plug into the one sampled-data loop (odin.sampled):
    what the controller's measurement gets added, what happens between the controller's command
    and the plant, and what the plant is. Neutral (every field a no-op) when no departure is
    active, so that the loop is one piece of code for every run.

    active: the departure groups in force (params.departures_active), [] when neutral.
    errors: (K + 1) x 6 sensor errors added to the measurement at each sample, in the order of
        core.PLANT_STATES (m, m, rad, m/s, m/s, rad/s).
    plant_p: the plant's own parameters, in the order of its input p ([model_error] scales
        the vehicle; the controller keeps the nominal ones).
    env: (K + 1) x n_env environment of the plant at the samples (constant without a sea).
    limits: (tau_u_max N, tau_r_max N m, rate_u_max Ts N, rate_r_max Ts N m), inf for none.
    rate: whether a rate limit acts (it carries the previous actuator output in the state).
    lag: the thruster lag, s (0 for none: the plant feels the actuator output at once).
    plant_changed: the plant's right-hand side is not the generated one (a thruster lag, or the
        full model (1) with departures: a varying sea), so only CVODES on the run-time plant
        integrates it (plant_over_period)."""
    active: list
    errors: np.ndarray
    plant_p: np.ndarray
    env: np.ndarray
    limits: tuple
    rate: bool
    lag: float
    plant_changed: bool

    def extend(self, z0, order):
        """The loop's initial state with the departures' own states: the thrusters' lag states
        after the plant's (thrusters start at rest), the previous actuator output last (zero)
        with a rate limit."""
        if self.lag > 0:
            z0 = np.concatenate([z0[:6], [0.0, 0.0], z0[6:]])
            order = order[:6] + ["tau_a_u", "tau_a_r"] + order[6:]
        if self.rate:
            z0 = np.concatenate([z0, [0.0, 0.0]])
            order = order + ["a_u_prev", "a_r_prev"]
        return z0, order

    def c_arguments(self):
        """The departures' arguments of the C loop (odin.integrate.SampledLoop.run): none when
        neutral, so that a run without departures is the C loop's plain path."""
        if not self.active:
            return {}
        return dict(pp=self.plant_p, err=self.errors,
                    limits=[*self.limits, 1.0 if self.rate else 0.0])

    def plant_input(self, Z, A):
        """What the plant felt at the samples: the lag states, else the actuator output A."""
        return Z[:, 6:8] if self.lag > 0 else A


def plan(s: params.Scenario, lib: loader.Library, t) -> Plan:
    """The Plan of ``s`` for the samples ``t`` (s): neutral when no departure is active."""
    active = params.departures_active(s)
    full = s.solver.plant == "full"
    pname = "plant_full" if full else "plant"
    act, Ts = s.actuators, s.controller.sample_time
    pvals = plant_values(s) if active else s.named_values()
    pp = np.array([pvals[n] for n in lib.names(pname, "inputs", "p")])
    if full and active:
        env = environment_knots(s, t)
    else:
        env = np.tile([pvals[n] for n in lib.names(pname, "inputs", "env")], (len(t), 1))
    errs = sensor_errors(s, len(t)) if active else np.zeros((len(t), 6))
    rate = not (math.isinf(act.rate_u_max) and math.isinf(act.rate_r_max))
    return Plan(active=active, errors=errs, plant_p=pp, env=env,
                limits=(act.tau_u_max, act.tau_r_max, act.rate_u_max * Ts, act.rate_r_max * Ts),
                rate=rate, lag=float(act.lag), plant_changed=bool(act.lag > 0 or (full and active)))


def at_limits(plan: Plan, commanded, applied):
    """Whether the actuators were at a limit in the period from each sample, (samples, 2)
    booleans (surge, yaw): the command at or beyond its saturation, or the saturated command
    further from the previous output than the rate limit allows."""
    lim, rlim = np.array(plan.limits[:2]), np.array(plan.limits[2:])
    at = np.abs(commanded) >= lim
    if plan.rate and len(commanded):
        prev = np.vstack([[0.0, 0.0], applied[:-1]])
        at |= np.abs(np.clip(commanded, -lim, lim) - prev) > rlim * (1 - 1e-12)
    return at
