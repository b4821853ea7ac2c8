"""Sampled-data simulation: continuous plant, controller run at t_k = k Ts with a zero-order hold.

This is the one sampled-data loop, with or without departures from the theory. At every sample
t_k the generated step function step_<feedback> (derive/sampled.py) reads the measurement of
the plant at t_k (eta, and nu for state feedback, plus the sensor errors of the departures),
returns the command tau_k and the controller's states (observers, reference model, tau_ud
prefilter) at t_k + Ts; the actuator output (tau_k, or the previous sample's with
controller.delay, then saturation and rate limits) is held over [t_k, t_k + Ts) while the
plant (7) (or the full model (1)) is integrated over the period: under solver.integrator 'auto'
(or 'dop853') on the compiled backend by dop853, the whole run in one C call
(odin.integrate.SampledLoop), else by CVODES through one CasADi period function mapped over
chunks of samples. The departures (odin.departures.Plan: sensor errors, limits, lag, sea, model
error) are what the loop adds to that; with none active the plan is neutral. The reference
commands are read at each sample (a switch between samples takes effect at the next sample).
Without ``controller.sample_time`` the run is the continuous loop of odin.core, unchanged.

Expected accuracy: the loop is first order in Ts against the continuous loop (zero-order hold);
the controller-side RK4 is fourth order in Ts/substeps.
"""
from __future__ import annotations

import math
import warnings

import casadi as ca
import numpy as np

from . import core, departures, errors, integrate, loader, params

# samples per call of the mapped period function (one C++ loop over CVODES restarts)
CHUNK = 500
H_MAX = 0.001   # the RK4 sub-step length substeps_for keeps to by default (s)


def substeps_for(Ts, h_max=H_MAX):
    """Sub-steps that keep the controller's RK4 sub-step at most h_max (s)."""
    return max(1, int(math.ceil(Ts / h_max - 1e-9)))


def meas_indices(lib, mode):
    """Indices into the plant's state (core.PLANT_STATES) of the step function's measurement."""
    step = f"step_{params.SUFFIX[mode]}"
    return [core.PLANT_STATES.index(n) for n in lib.names(step, "inputs", "meas")]


def run(scenario: params.Scenario, lib: loader.Library = None, validate=True) -> core.Result:
    """The sampled-data loop when ``scenario.controller.sample_time`` is set, else the
    continuous loop of odin.core."""
    params.check_groups(scenario)
    if scenario.controller.sample_time is None:
        return core.simulate(scenario, lib, validate)
    return simulate(scenario, lib, validate)


def sample_times(scenario):
    """t_k = k Ts for k = 0 .. floor(t_final / Ts) (s)."""
    Ts, T = scenario.controller.sample_time, scenario.solver.t_final
    return np.arange(params.whole_periods(T, Ts) + 1) * Ts


def commands(scenario, t):
    """(tau_ud_cmd N, omega_ud 1/s, tau_rd N m) in force at each time of ``t``: the last step
    at or before it."""
    ref = scenario.reference
    tol = 1e-9 * scenario.controller.sample_time

    def value_at(steps, default):      # the last step at or before each t + tol (sorted)
        at = np.array([ts for ts, _ in steps], float)
        vals = np.array([default] + [val for _, val in steps], float)
        return vals[np.searchsorted(at, np.asarray(t, float) + tol, side="right")]

    t = np.asarray(t, float)
    return np.column_stack([value_at(ref.tau_ud_steps, ref.tau_ud0),
                            np.full(len(t), ref.omega_ud), value_at(ref.tau_rd_steps, 0.0)])


def _limit(x, lim):
    return x if math.isinf(lim) else ca.fmin(ca.fmax(x, -lim), lim)


def period_function(lib, s: params.Scenario, plan: departures.Plan):
    """One sample period as a CasADi function, CVODES on the plant (odin.departures.
    plant_over_period): (z, cmd_k, p, p_plant, env_k, env_k+1, e_k, t_k) -> (z at t_k + Ts,
    a_k the actuator output held, tau_k the command, tau_hat_k). z = (plant (6), lag states
    (2, with a lag), xi, ref, pre, a_(k-1) (2, with a rate limit), tau_(k-1) (2, with a
    delay)); e_k the sensor errors. The saturation, the rate limit and the delay are the C
    loop's (odin_sampled_run), operation for operation."""
    mode, c, act = s.solver.feedback, s.controller, s.actuators
    step = lib.function(f"step_{params.SUFFIX[mode]}")
    integ = departures.plant_over_period(lib, s)
    i_meas = meas_indices(lib, mode)
    lag, rate, delay = plan.lag > 0, plan.rate, bool(c.delay)
    nxp = 8 if lag else 6
    nx = step.size1_in(3)
    nz = nxp + nx + 9 + (2 if rate else 0) + (2 if delay else 0)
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
        prev = z[nxp + nx + 9:nxp + nx + 11]
        Ts = c.sample_time
        a = prev + ca.vertcat(_limit(sat[0] - prev[0], act.rate_u_max * Ts),
                              _limit(sat[1] - prev[1], act.rate_r_max * Ts))
    else:
        a = sat
    if delay:   # the actuator applies the previous sample's control, carried in z
        a = z[nz - 2:]
    xp1 = integ(x0=xp, p=ca.vertcat(a, pp, e0, e1, tk))["xf"]
    parts = [xp1, xi1, ref1, pre1] + ([a] if rate else []) + ([tau] if delay else [])
    return ca.Function("period", [z, cmd, p, pp, e0, e1, err, tk],
                       [ca.vertcat(*parts), a, tau, tau_hat],
                       ["z", "cmd", "p", "p_plant", "env0", "env1", "err", "tk"],
                       ["z_next", "a", "tau", "tau_hat"])


def initial_z(lib, scenario):
    """(plant, xi, ref, pre) at t = 0, from the continuous loop's initial state (the same
    observer initialization policy)."""
    mode = scenario.solver.feedback
    x0 = core.initial_state(lib, scenario)
    names = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "x")
    val = dict(zip(names, x0))
    step = f"step_{params.SUFFIX[mode]}"
    order = (list(core.PLANT_STATES) + lib.names(step, "inputs", "xi")
             + lib.names(step, "inputs", "ref") + lib.names(step, "inputs", "pre"))
    return np.array([val[n] for n in order]), order


def check_substeps(c: params.Controller, lib: loader.Library):
    """controller.substeps at most the generated step's maximum (beyond it the generated step
    returns NaN): ParameterError naming the value, before any run."""
    n_max = lib.entry["substeps_max"]
    if c.substeps > n_max:
        raise params.ParameterError(f"controller.substeps = {c.substeps} exceeds the "
                                    f"generated step's maximum {n_max} (derive/sampled.py)")


def simulate(scenario: params.Scenario, lib: loader.Library = None, validate=True) -> core.Result:
    """Sampled-data run of ``scenario`` (controller.sample_time set), with the departures of
    its tables; diagnostics at the samples on the output grid (output_indices). Ctrl-C raises
    KeyboardInterrupt (core.InterruptedRun with the periods finished), as core.simulate."""
    with errors.watching_sigint():
        return _simulate(scenario, lib, validate)


def _simulate(scenario, lib, validate):
    if validate:
        params.validate(scenario)
    c, so = scenario.controller, scenario.solver
    if c.sample_time is None:
        raise params.ParameterError("odin.sampled.simulate needs controller.sample_time; "
                                    "odin.sampled.run falls back to the continuous loop")
    if so.integrator in ("rodas", "adams", "bdf"):
        raise params.ParameterError(f"solver.integrator = {so.integrator} (--integrator "
                                    f"{so.integrator}) runs the continuous loop only; with "
                                    "controller.sample_time (--sample-time) choose auto, "
                                    "cvodes or dop853")
    lib = loader.library_for(so.saturation, lib)
    check_substeps(c, lib)
    mode = so.feedback
    values = scenario.named_values()
    p = np.array([values[n] for n in lib.names(f"step_{params.SUFFIX[mode]}", "inputs", "p")])
    pname = "plant" if so.plant == "reduced" else "plant_full"
    t = sample_times(scenario)
    if so.t_final - t[-1] > 1e-9 * max(1.0, so.t_final):
        warnings.warn(f"solver.t_final = {so.t_final:g} s is not a whole number of controller "
                      f"periods of {c.sample_time:g} s: the run ends at {t[-1]:.12g} s, the "
                      "last whole period (give a t_final that is a multiple of the sample "
                      "time to run to the end)", params.UnusedSettingWarning, stacklevel=2)
    K = len(t) - 1
    cmd = commands(scenario, t)
    plan = departures.plan(scenario, lib, t)
    z0, order = plan.extend(*initial_z(lib, scenario))
    if c.delay:   # until the first delayed control arrives: the first sample's
        z0 = np.concatenate([z0, _first_control(lib, scenario, z0, order, cmd[0], p)])
        order = order + ["tau_u_applied", "tau_r_applied"]
    TC = np.full((K + 1, 2), np.nan)
    method = plant_method(scenario, lib, plan)
    try:
        if method == "dop853":
            Z, A, failed, st = run_in_c(lib, scenario, pname, z0, cmd, p, plan.env[0],
                                        c.delay, commanded=TC, **plan.c_arguments())
            stats = {"integrator": "dop853", "plant_steps": st["steps"],
                     "plant_rhs_evals": st["rhs_evals"]}
        else:
            Z, A, failed = _cvodes_periods(period_function(lib, scenario, plan), z0, K, TC,
                                           cmd, p, plan, t)
            stats = {"integrator": "cvodes"}
    except integrate.RunInterrupted as e:
        # Ctrl-C: the periods completed kept
        raise _interrupted(lib, scenario, plan, t, cmd, e.samples, e.extra, TC, order,
                           e.rows - 1, {"integrator": method}) from None
    try:
        return _result(lib, scenario, plan, t, cmd, Z, A, TC, order, failed, stats)
    except core.SimulationError:
        raise
    except BaseException as e:
        # Ctrl-C during the diagnostics; inside CasADi's Python layer (the serialized
        # backend) it arrives as another error: the periods are computed, keep them
        if not errors.is_interrupt(e):
            raise
    j = K if failed is None else failed[0]
    raise _interrupted(lib, scenario, plan, t, cmd, Z, A, TC, order, j, stats) from None


def _interrupted(lib, scenario, plan, t, cmd, Z, A, TC, order, j, stats):
    """The InterruptedRun of a sampled run stopped after period j: its samples up to t[j],
    built as a failure in the next period (which keeps them); ``stats`` the integrator's."""
    try:
        _result(lib, scenario, plan, t, cmd, Z, A, TC, order,
                (j, integrate.IntegratorError("interrupted", integrate.INTERRUPTED, j)), stats)
    except core.SimulationError as stopped:
        return core.InterruptedRun(f"interrupted at t = {t[j]:g} s; the samples before are "
                                   "kept in this error's result", stopped.result)
    raise AssertionError("a run built as a failure did not fail")


def _cvodes_periods(F, z0, K, TC, cmd, p, plan, t):
    """The K periods by the CasADi period function F, mapped over chunks of CHUNK samples; a
    chunk that fails is retried sample by sample, keeping every period CVODES completes.
    Returns (Z (K + 1) x nz, A (K + 1) x 2 the actuator outputs, failure = None or
    (period, error)); TC receives the commands."""
    Z = np.empty((K + 1, z0.size))
    Z[0] = z0
    A = np.full((K + 1, 2), np.nan)
    E, err = plan.env, plan.errors
    failed, k, maps = None, 0, {}
    at = 0       # the period running: Z's rows 0..at hold periods finished
    try:
        while k < K:
            n = min(CHUNK, K - k)
            Fm = maps.get(n) or maps.setdefault(n, F.mapaccum("chunk", n, [0], [0]))
            args = (cmd[k:k + n].T, p, plan.plant_p, E[k:k + n].T, E[k + 1:k + n + 1].T,
                    err[k:k + n].T, t[k:k + n][None, :])
            at = k
            try:
                zs, a_s, tc, _ = Fm(Z[k], *args)
                Z[k + 1:k + n + 1] = np.array(zs).T
                A[k:k + n], TC[k:k + n] = np.array(a_s).T, np.array(tc).T
                k += n
            except RuntimeError as e:
                errors.reraise_if_interrupted(e)   # Ctrl-C inside CasADi, not a failure
                for j in range(k, k + n):
                    at = j
                    try:
                        zj, aj, tj, _ = F(Z[j], cmd[j], p, plan.plant_p, E[j], E[j + 1],
                                          err[j], t[j])
                    except RuntimeError as e:
                        errors.reraise_if_interrupted(e)
                        failed = (j, e)
                        break
                    Z[j + 1] = np.array(zj).ravel()
                    A[j], TC[j] = np.array(aj).ravel(), np.array(tj).ravel()
                if failed:
                    break
                k += n
            if not np.all(np.isfinite(Z[k])):
                failed = (k, RuntimeError("non-finite state"))
                break
    except KeyboardInterrupt:     # Ctrl-C: the periods before the one running kept
        raise integrate.RunInterrupted(Z, at + 1, A) from None
    return Z, A, failed


# what a failure of the C loop (odin.integrate.SampledLoop) means in a sampled-data run
SAMPLED_CODES = {
    1: "the plant integrator took more than solver.max_num_steps accepted steps within the "
       "period (raise solver.max_num_steps, or loosen --rtol/--atol)",
    2: "the plant integrator's step fell below 10 ulp of t within the period",
    3: "the step function's control or the plant's right-hand side was not finite",
}


def run_in_c(lib, scenario, pname, z0, cmd, p, env, delay, **departures_args):
    """The whole sampled-data run in one C call (odin.integrate.SampledLoop;
    ``departures_args``: its pp, err, limits (odin.departures.Plan.c_arguments) and
    commanded): (Z, TAU, failure = None or (period, IntegratorError), the plant integrator's
    statistics)."""
    c, so = scenario.controller, scenario.solver
    mode = so.feedback
    Z, TAU, done, code, st = integrate.sampled_loop(lib, mode, pname).run(
        z0, cmd, c.sample_time, c.substeps, p, env, meas_indices(lib, mode), delay, so.rtol,
        so.atol, so.max_num_steps, **departures_args)
    failed = None if code == 0 else (done, integrate.IntegratorError(
        SAMPLED_CODES.get(code, integrate.CODES.get(code, str(code))), code, done))
    return Z, TAU, failed, st


def plant_method(scenario, lib, plan=None):
    """The integrator of the plant over each period, 'dop853' (the C loop,
    odin.integrate.SampledLoop) or 'cvodes': dop853 under 'auto' or 'dop853' when the compiled
    library and a C compiler are there and the plant is the generated one; CVODES otherwise.
    An explicit 'dop853' that cannot run is a ParameterError naming why."""
    req = scenario.solver.integrator
    if req == "cvodes":
        return "cvodes"
    if plan is not None and plan.plant_changed:
        if req == "dop853":
            full = scenario.solver.plant == "full"
            raise params.ParameterError(
                "solver.integrator = dop853 (--integrator dop853): with "
                + ("the full model (1)" if full else "a thruster lag (actuators.lag > 0)")
                + " the departures' plant is integrated by CVODES only (its right-hand side "
                "is built at run time, not in the compiled library); choose auto or cvodes")
        return "cvodes"
    if lib.backend != "compiled":
        if req == "dop853":
            integrate.require_compiled(lib)   # a ParameterError naming both settings
        return "cvodes"
    if req == "auto" and not integrate.available():
        return "cvodes"
    return "dop853"


def _result(lib, s, plan, t, cmd, Z, A, TC, order, failed, stats):
    """The Result of a sampled run from the loop's states z, actuator outputs A and commands
    TC at the samples (rows up to the failing period when ``failed`` = (period, error));
    raises SimulationError with it on failure."""
    c, mode = s.controller, s.solver.feedback
    K = len(t) - 1
    last = K if failed is None else failed[0]
    keep = output_indices(s, last)
    names = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "x")
    x_cl = Z[keep][:, [order.index(n) for n in names]]
    result = core.evaluate(lib, s, t[keep], x_cl, *command_parameters(lib, s, cmd[keep]), {},
                           failed is None)
    result.stats.update(sample_time=c.sample_time, substeps=c.substeps, samples=last + 1,
                        **stats)
    if plan.active:
        at = departures.at_limits(plan, TC[:max(last, 1)], A[:max(last, 1)])
        result.stats.update(departures=plan.active, time_at_limit_u=float(at[:, 0].mean()),
                            time_at_limit_r=float(at[:, 1].mean()))
        # at a limit in the period from each sample (none starts at the last)
        at_sample = np.zeros((last + 1, 2), dtype=bool)
        at_sample[:min(len(at), last)] = at[:last]
        result.at_limit = at_sample[keep]
    result.tau_cmd, result.tau_held = TC[keep], A[keep]
    result.plant_input = plan.plant_input(Z[keep], A[keep])
    result.loads = departures.true_loads(s, t[keep], plan.env[keep])
    result.meas_errors = plan.errors[keep]
    if failed is not None:
        j, err = failed
        runaway = [n for n, v in zip(order, Z[j]) if not abs(v) <= RUNAWAY]
        if runaway:
            # the loop's own states ran away before the plant integrator gave up: that is
            # the controller's RK4 sub-step (or the hold) unstable, not the plant's tolerance
            h = c.sample_time / c.substeps
            err = integrate.IntegratorError(
                f"the loop's states ran away ({', '.join(runaway[:4])}"
                + (", ..." if len(runaway) > 4 else "") + f" beyond {RUNAWAY:g} or not "
                f"finite): the controller's RK4 sub-step controller.sample_time / "
                f"controller.substeps = {h:g} s, or the hold over {c.sample_time:g} s, is "
                "beyond what the loop tolerates", getattr(err, "code", 0), j)
        raise core.failure(
            "the sampled-data loop" + (f" with departures {plan.active}" if plan.active else ""),
            f"in the period starting at t = {t[j]:g} s", order, Z[j], err, result,
            "" if getattr(err, "code", None) == 1 and not runaway else
            ("Try smaller departures, a" if plan.active else "Try a")
            + " smaller controller.sample_time (--sample-time) or more controller.substeps "
            "(--substeps).")
    return result


# a state of the loop beyond this (m, rad, m/s, N, ...) has run away: far beyond any vehicle,
# reference or estimate the design produces, and below what UTM coordinates need (1e7 m)
RUNAWAY = 1e10


def _first_control(lib, scenario, z0, order, cmd0, p):
    """tau_0 = the controller at t = 0 on the initial measurement and states (N, N m)."""
    c, mode = scenario.controller, scenario.solver.feedback
    val = dict(zip(order, z0))
    args = [[val[n] for n in lib.names(f"step_{params.SUFFIX[mode]}", "inputs", a)]
            for a in ("meas", "xi", "ref", "pre")]
    out = lib.function(f"step_{params.SUFFIX[mode]}")(c.sample_time, c.substeps, *args, cmd0, p)
    return np.array(out[0]).ravel()


def output_indices(scenario, last):
    """The samples 0..last that go to the output: every params.output_every(dt, Ts)-th
    (dt / Ts when dt is a whole multiple of Ts, else the nearest whole number of periods:
    params.validate says so); the last always."""
    every = params.output_every(scenario.solver.dt, scenario.controller.sample_time)
    idx = list(range(0, last + 1, every))
    if idx[-1] != last:
        idx.append(last)
    return np.array(idx)


def command_parameters(lib, scenario, cmd):
    """(pvec, which) for core.evaluate: the parameter vector of ode_<feedback> (filled by
    element name) of each distinct row of reference commands ``cmd`` (tau_ud_cmd N, omega_ud
    1/s, tau_rd N m at each sample), and the row of each sample."""
    fname = f"ode_{params.SUFFIX[scenario.solver.feedback]}"
    pnames = lib.names(fname, "inputs", "p")
    rows, which = np.unique(np.asarray(cmd, float), axis=0, return_inverse=True)
    P = np.tile(core.parameter_vector(lib, fname, scenario, 0.0, 0.0), (len(rows), 1))
    P[:, [pnames.index(n) for n in ("tau_ud_cmd", "omega_ud", "tau_rd")]] = rows
    return P, which.ravel()
