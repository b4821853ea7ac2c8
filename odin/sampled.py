"""Sampled-data simulation: continuous plant, controller run at t_k = k Ts with a zero-order hold.

At every sample t_k the generated step function step_<feedback> (derive/sampled.py) reads the
measurement of the plant at t_k (eta, and nu for state feedback), returns the controls held on
[t_k, t_k + Ts) and the controller's states (observers, reference model, tau_ud prefilter) at
t_k + Ts; the plant (7) (or the full model (1)) is integrated over the period with the held
controls: under solver.integrator 'auto' (or 'dop853') on the compiled backend by dop853, the
whole run in one C call (odin.integrate.SampledLoop), else by CVODES through a CasADi period
function mapped over chunks of samples. The reference commands are read at each sample (a
switch between samples takes effect at the next sample). Without ``controller.sample_time``
the run is the continuous loop of odin.core, unchanged.

Expected accuracy: the loop is first order in Ts against the continuous loop (zero-order hold);
the controller-side RK4 is fourth order in Ts/substeps.
"""
from __future__ import annotations

import math
import os

import casadi as ca
import numpy as np

from . import core, integrate, loader, params

# samples per call of the mapped period function (one C++ loop over CVODES restarts)
CHUNK = 500
MEAS = ("x", "y", "psi", "u", "v", "r")   # the plant's states, in the order of its x


def meas_indices(lib, mode):
    """Indices into the plant's state (MEAS) of the step function's measurement."""
    return [MEAS.index(n) for n in lib.names(f"step_{mode}", "inputs", "meas")]


def run(scenario: params.Scenario, lib: loader.Library = None, validate=True) -> core.Result:
    """The sampled-data loop when ``scenario.controller.sample_time`` is set, else the
    continuous loop of odin.core."""
    if scenario.controller.sample_time is None:
        return core.simulate(scenario, lib, validate)
    return simulate(scenario, lib, validate)


def sample_times(scenario):
    """t_k = k Ts for k = 0 .. floor(t_final / Ts) (s)."""
    Ts, T = scenario.controller.sample_time, scenario.solver.t_final
    n = int(math.floor(T / Ts * (1 + 1e-12)))
    return np.arange(n + 1) * Ts


def commands(scenario, t):
    """(tau_ud_cmd N, omega_ud 1/s, tau_rd N m) in force at each time of ``t``: the last step
    at or before it."""
    ref = scenario.reference
    tol = 1e-9 * scenario.controller.sample_time

    def value_at(steps, tk, default):
        v = default
        for ts, val in steps:
            if ts <= tk + tol:
                v = val
        return v

    return np.array([[value_at(ref.tau_ud_steps, tk, ref.tau_ud0), ref.omega_ud,
                      value_at(ref.tau_rd_steps, tk, 0.0)] for tk in t])


def _period_function(lib, scenario):
    """MX function of one sample period: (z = (plant, xi, ref, pre), cmd_k, p, env) ->
    (z at t_k + Ts, tau_k, tau_hat_k), CVODES on the plant with tau_k held."""
    so, c = scenario.solver, scenario.controller
    mode = so.feedback
    step = lib.function(f"step_{mode}")
    pname = "plant" if so.plant == "reduced" else "plant_full"
    plant = lib.function(pname)
    if pname == "plant_full" and lib.backend == "compiled":
        # the compiled plant_full carries no Jacobian and CVODES needs one: its serialized twin
        plant = loader.library(lib.sigma, "serialized").function(pname)
    n_env = plant.size1_in(3)
    n_p = plant.size1_in(2)
    X = ca.MX.sym("x", 6)
    P = ca.MX.sym("P", 2 + n_p + n_env)
    ode = plant(X, P[:2], P[2:2 + n_p], P[2 + n_p:])
    integ = ca.integrator("plant_zoh", "cvodes", {"x": X, "p": P, "ode": ode}, 0.0,
                          float(c.sample_time),
                          {"abstol": so.atol, "reltol": so.rtol,
                           "max_num_steps": so.max_num_steps})
    i_meas = meas_indices(lib, mode)
    nx = step.size1_in(3)
    z = ca.MX.sym("z", 6 + nx + 6 + 3 + 2 * c.delay)
    cmd = ca.MX.sym("cmd", 3)
    p = ca.MX.sym("p", n_p)
    env = ca.MX.sym("env", n_env)
    xp, xi, ref, pre = z[:6], z[6:6 + nx], z[6 + nx:12 + nx], z[12 + nx:15 + nx]
    meas = ca.vertcat(*[xp[i] for i in i_meas])
    tau, tau_hat, xi1, ref1, pre1 = step(c.sample_time, c.substeps, meas, xi, ref, pre, cmd, p)
    # with a delay the actuator applies the control of the previous sample, carried in z
    applied = z[15 + nx:] if c.delay else tau
    xp1 = integ(x0=xp, p=ca.vertcat(applied, p, env))["xf"]
    z1 = ca.vertcat(xp1, xi1, ref1, pre1, tau) if c.delay else ca.vertcat(xp1, xi1, ref1, pre1)
    return ca.Function("period", [z, cmd, p, env], [z1, applied, tau_hat],
                       ["z", "cmd", "p", "env"], ["z_next", "tau", "tau_hat"])


def initial_z(lib, scenario):
    """(plant, xi, ref, pre) at t = 0, from the continuous loop's initial state (the same
    observer initialization policy)."""
    mode = scenario.solver.feedback
    x0 = core.initial_state(lib, scenario)
    names = lib.names(f"ode_{mode}", "inputs", "x")
    val = dict(zip(names, x0))
    order = (list(MEAS) + lib.names(f"step_{mode}", "inputs", "xi")
             + lib.names(f"step_{mode}", "inputs", "ref") + lib.names(f"step_{mode}", "inputs",
                                                                       "pre"))
    return np.array([val[n] for n in order]), order


def simulate(scenario: params.Scenario, lib: loader.Library = None, validate=True) -> core.Result:
    """Sampled-data run of ``scenario`` (controller.sample_time set); diagnostics at the
    samples on the output grid (every sample when dt is not a multiple of Ts)."""
    if validate:
        params.validate(scenario)
    c, so = scenario.controller, scenario.solver
    if c.sample_time is None:
        raise params.ParameterError("odin.sampled.simulate needs controller.sample_time; "
                                    "odin.sampled.run falls back to the continuous loop")
    if so.integrator == "rodas":
        raise params.ParameterError("solver.integrator = rodas (--integrator rodas) runs the "
                                    "continuous loop only; with controller.sample_time "
                                    "(--sample-time) choose auto, cvodes or dop853")
    lib = lib or loader.library(so.sigma)
    n_max = lib.entry["substeps_max"]
    if c.substeps > n_max:
        raise params.ParameterError(f"controller.substeps = {c.substeps} exceeds the "
                                    f"generated step's maximum {n_max} (derive/sampled.py)")
    # --- departures from the theory (odin.departures): noise, limits, sea, model error ---
    if params.departures_active(scenario):
        from . import departures
        return departures.simulate(scenario, lib, validate=False)
    # --- end of the departures hook ---
    mode = so.feedback
    values = scenario.named_values()
    p = np.array([values[n] for n in lib.names(f"step_{mode}", "inputs", "p")])
    pname = "plant" if so.plant == "reduced" else "plant_full"
    env = np.array([values[n] for n in lib.names(pname, "inputs", "env")])
    t = sample_times(scenario)
    cmd = commands(scenario, t)
    z0, order = initial_z(lib, scenario)
    if c.delay:   # until the first delayed control arrives: the first sample's
        z0 = np.concatenate([z0, _first_control(lib, scenario, z0, order, cmd[0], p)])
        order = order + ["tau_u_applied", "tau_r_applied"]
    K = len(t) - 1
    which = plant_integrator(scenario, lib)
    if which == "dop853":
        Z, TAU, failure, st = run_in_c(lib, scenario, pname, z0, cmd, p, env, c.delay)
        return _result(lib, scenario, t, cmd, Z, TAU, order, failure, K,
                       {"integrator": "dop853", "plant_steps": st["steps"],
                        "plant_rhs_evals": st["rhs_evals"]})
    F = _period_function(lib, scenario)
    Z = np.empty((K + 1, z0.size))
    Z[0] = z0
    TAU = np.full((K + 1, 2), np.nan)
    failure = None
    k = 0
    maps = {}
    while k < K:
        n = min(CHUNK, K - k)
        Fm = maps.get(n) or maps.setdefault(n, F.mapaccum("chunk", n, [0], [0]))
        try:
            zs, taus, _ = Fm(Z[k], cmd[k:k + n].T, p, env)
            Z[k + 1:k + n + 1] = np.array(zs).T
            TAU[k:k + n] = np.array(taus).T
            k += n
        except RuntimeError:
            # sample by sample, keeping every period that CVODES completes
            for j in range(k, k + n):
                try:
                    zj, tj, _ = F(Z[j], cmd[j], p, env)
                except RuntimeError as e:
                    failure = (j, e)
                    break
                Z[j + 1] = np.array(zj).ravel()
                TAU[j] = np.array(tj).ravel()
            if failure:
                break
            k += n
        if not np.all(np.isfinite(Z[k])):
            failure = (k, RuntimeError("non-finite state"))
            break
    return _result(lib, scenario, t, cmd, Z, TAU, order, failure, K, {"integrator": "cvodes"})


# what a failure of the C loop (odin.integrate.SampledLoop) means in a sampled-data run
SAMPLED_CODES = {
    1: "the plant integrator took more than solver.max_num_steps accepted steps within the "
       "period (raise solver.max_num_steps, or loosen --rtol/--atol)",
    2: "the plant integrator's step fell below 10 ulp of t within the period",
    3: "the step function's control or the plant's right-hand side was not finite",
}


def run_in_c(lib, scenario, pname, z0, cmd, p, env, delay, **departures):
    """The whole sampled-data run in one C call (odin.integrate.SampledLoop; ``departures``:
    its pp, err, limits, commanded): (Z, TAU, failure = None or (period, IntegratorError),
    the plant integrator's statistics)."""
    c, so = scenario.controller, scenario.solver
    mode = so.feedback
    Z, TAU, done, code, st = integrate.sampled_loop(lib, mode, pname).run(
        z0, cmd, c.sample_time, c.substeps, p, env, meas_indices(lib, mode), delay, so.rtol,
        so.atol, so.max_num_steps, **departures)
    failure = None if code == 0 else (done, integrate.IntegratorError(
        SAMPLED_CODES.get(code, integrate.CODES.get(code, str(code))), code, done))
    return Z, TAU, failure, st


def plant_integrator(scenario, lib):
    """The integrator of the plant over each period: dop853 (odin.integrate.SampledLoop) under
    'auto' or 'dop853' when the compiled library and a C compiler are there, else CVODES."""
    req = scenario.solver.integrator
    if req == "cvodes":
        return "cvodes"
    if lib.backend != "compiled":
        if req == "dop853":
            integrate._compiled(lib)     # raises ParameterError, naming both settings
        return "cvodes"
    if req == "auto" and not integrate.available():
        return "cvodes"
    return "dop853"


def _result(lib, scenario, t, cmd, Z, TAU, order, failure, K, stats):
    """The Result of a sampled run from the states z at the samples (rows up to the failing
    period when ``failure`` = (period, error)); raises SimulationError with it on failure."""
    c, mode = scenario.controller, scenario.solver.feedback
    last = K if failure is None else failure[0]
    keep = _output_indices(scenario, last)
    x_cl = _closed_loop_state(lib, mode, Z[keep], order)
    result = _finish(lib, scenario, t[keep], x_cl, cmd[keep], failure is None)
    result.stats.update(sample_time=c.sample_time, substeps=c.substeps, samples=last + 1,
                        **stats)
    result.tau_held = TAU[keep]
    if failure is not None:
        j, err = failure
        state = ", ".join(f"{nm}={v:.6g}" for nm, v in zip(order, Z[j]))
        raise core.SimulationError(
            f"the sampled-data loop failed in the period starting at t = {t[j]:g} s from the "
            f"state {state}: {str(err).splitlines()[-1]}. Samples up to t = {t[j]:g} s are "
            "kept in this error's result. "
            + ("" if getattr(err, "code", None) == 1 else
               "Try a smaller controller.sample_time or more controller.substeps."), result)
    return result


def _first_control(lib, scenario, z0, order, cmd0, p):
    """tau_0 = the controller at t = 0 on the initial measurement and states (N, N m)."""
    c, mode = scenario.controller, scenario.solver.feedback
    val = dict(zip(order, z0))
    args = [[val[n] for n in lib.names(f"step_{mode}", "inputs", a)]
            for a in ("meas", "xi", "ref", "pre")]
    out = lib.function(f"step_{mode}")(c.sample_time, c.substeps, *args, cmd0, p)
    return np.array(out[0]).ravel()


def _output_indices(scenario, last):
    Ts, dt = scenario.controller.sample_time, scenario.solver.dt
    ratio = dt / Ts
    every = int(round(ratio)) if ratio >= 1 and abs(ratio - round(ratio)) < 1e-9 else 1
    idx = list(range(0, last + 1, every))
    if idx[-1] != last:
        idx.append(last)
    return np.array(idx)


def _closed_loop_state(lib, mode, Z, order):
    names = lib.names(f"ode_{mode}", "inputs", "x")
    return Z[:, [order.index(n) for n in names]]


def _finish(lib, scenario, t, x, cmd, complete):
    """Diagnostics and cost at the samples, with the reference commands in force at each."""
    mode = scenario.solver.feedback
    fname = f"ode_{mode}"
    values = scenario.named_values()
    base = [values[n] for n in lib.names(fname, "inputs", "p")[:-3]]
    P = np.array([base + list(ck) for ck in cmd])
    threads = min(len(t), os.cpu_count() or 1)
    D = lib.function(f"diagnostics_{mode}").map(len(t), "thread", threads)
    out = D(x.T, P.T)
    names = [n for n, _ in lib.entry["functions"][f"diagnostics_{mode}"]["outputs"]]
    diag = {n: np.array(o).T for n, o in zip(names, out)}
    diag_names = {n: lib.names(f"diagnostics_{mode}", "outputs", n) for n in names}
    cost = lib.function(f"cost_{mode}").map(len(t), "thread", threads)(x.T, P.T)
    diag["cost"] = np.array(cost).T
    diag_names["cost"] = lib.names(f"cost_{mode}", "outputs", "cost")
    return core.Result(scenario, t, x, lib.names(fname, "inputs", "x"), diag, diag_names,
                       complete, {})


def summary_rows(lib, scenarios, tol):
    """One Monte Carlo summary row per scenario (odin.montecarlo's columns): converged (every
    tracking error below ``tol`` from some sample on, to the end), the settling time, the final
    largest error, the largest excursion of an estimate outside its bounds (8), peak controls.
    A failed run raises RuntimeError (the caller retries runs alone)."""
    rows = []
    for s in scenarios:
        try:
            r = simulate(s, lib, validate=False)
        except core.SimulationError as e:
            raise RuntimeError(str(e)) from e
        e = np.abs(r.diag["errors"]).max(axis=1)
        above = np.nonzero(e >= tol)[0]
        conv = bool(len(above) == 0 or above[-1] + 1 < len(e))
        t_settle = 0.0 if len(above) == 0 else (float(r.t[above[-1] + 1]) if conv
                                                else math.nan)
        lo, hi = (np.array(v) for v in s.bounds.lo_hi())
        th = r.diag["tau_hat"]
        exc = float(max(0.0, (lo - th.min(axis=0)).max(), (th.max(axis=0) - hi).max()))
        peak = np.nanmax(np.abs(r.tau_held), axis=0)
        rows.append(dict(converged=conv, t_settle=t_settle, final_max_error=float(e[-1]),
                         max_bound_excursion=exc, peak_tau_u=float(peak[0]),
                         peak_tau_r=float(peak[1]), status="ok"))
        from . import departures   # robustness columns (odin.departures.metrics)
        rows[-1].update(departures.metrics(r))
    return rows


# --- README table: the sampled-data controller against the continuous one ---------------

TABLE_TS = (0.001, 0.01, 0.02, 0.05, 0.1, 0.2)
H_MAX = 0.001   # sub-step length the table uses: substeps = ceil(Ts / H_MAX)


def substeps_for(Ts, h_max=H_MAX):
    """Sub-steps that keep the RK4 sub-step at most h_max (s)."""
    return max(1, int(math.ceil(Ts / h_max - 1e-9)))


def metrics(r):
    """(largest |tracking error| at the end, RMS of ||X1e|| (m) over the last 30 s, largest
    |tau_tilde| (N or N m) over the last 30 s), or the failure time for a failed run."""
    e = r.diag["errors"]
    late = r.t >= r.t[-1] - 30.0 - 1e-9
    X1e = np.hypot(e[late, 0], e[late, 1])
    return (float(np.abs(e[-1]).max()), float(np.sqrt(np.mean(X1e ** 2))),
            float(np.abs(r.diag["tau_tilde"][late]).max()))


def run_metrics(s):
    try:
        r = run(s)
    except core.SimulationError as e:
        return None, e.result.t[-1]
    m = metrics(r)
    return (m if all(np.isfinite(m)) else None), r.t[-1]


def table(presets=("fast", "paper"), feedbacks=("of", "sf"), sample_times=TABLE_TS,
          threshold=1e-2, bisections=4, out=print):
    """Markdown rows: continuous and each Ts, both feedback modes, and the largest Ts (found
    by bisection between the grid values) with every tracking error below ``threshold`` at
    the end of the run."""
    out("| preset, feedback | Ts (ms) | substeps | largest tracking error at 60 s | "
        "RMS ‖X1e‖ over 30–60 s (m) | largest \\|τ̃\\| over 30–60 s (N, N m) |")
    out("|---|---|---|---|---|---|")
    best = {}
    for preset in presets:
        for fb in feedbacks:
            base = params.PRESETS[preset](feedback=fb)
            rows = [(None, base)] + [
                (Ts, base.replace(controller={"sample_time": Ts, "substeps": substeps_for(Ts)}))
                for Ts in sample_times]
            ok = []
            for Ts, s in rows:
                m, t_end = run_metrics(s)
                label = "continuous" if Ts is None else f"{Ts * 1e3:g}"
                n = "—" if Ts is None else str(s.controller.substeps)
                if m is None:
                    out(f"| {preset}, {fb} | {label} | {n} | fails at t = {t_end:.3g} s | | |")
                else:
                    out(f"| {preset}, {fb} | {label} | {n} | {m[0]:.3g} | {m[1]:.3g} | "
                        f"{m[2]:.3g} |")
                if Ts is not None:
                    ok.append((Ts, m is not None and m[0] < threshold))
            best[(preset, fb)] = _largest_ok(base, ok, threshold, bisections)
    out("")
    for (preset, fb), Ts in best.items():
        out(f"- {preset}, {fb}: largest Ts with every tracking error < {threshold:g} at 60 s: "
            + ("none of the grid" if Ts is None else f"{Ts * 1e3:.3g} ms"))
    return best


def _largest_ok(base, ok, threshold, bisections):
    """Bisect between the largest passing grid value and the next failing one."""
    passing = [Ts for Ts, good in ok if good]
    if not passing:
        return None
    lo = max(passing)
    above = [Ts for Ts, good in ok if Ts > lo]
    if not above:
        return lo
    hi = min(above)
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        m, _ = run_metrics(base.replace(controller={"sample_time": mid,
                                                    "substeps": substeps_for(mid)}))
        if m is not None and m[0] < threshold:
            lo = mid
        else:
            hi = mid
    return lo


if __name__ == "__main__":
    table()
