"""Closed-loop simulation with CasADi's CVODES over whole segments.

The closed loop (plant (7) with the true constant loads, reference model (9), tau_ud
prefilter, observers, controller) is the generated function ode_<feedback>, compiled with its
exact Jacobian. The reference inputs are piecewise constant (tau_rd steps, tau_ud command
steps), so the run is cut at every switch and CVODES restarts there.
"""
from __future__ import annotations

import dataclasses
import math
import os

import casadi as ca
import numpy as np

from . import errors, loader, params


class SimulationError(RuntimeError):
    """The integrator failed. ``result`` holds every sample computed before the failure."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


@dataclasses.dataclass
class Result:
    """A simulated run. ``t`` (s) has one entry per output sample; ``x`` the closed-loop state
    (columns named by ``state_names``); ``diag`` maps each diagnostics output to an array of
    shape (len(t), n) with element names in ``diag_names``. ``complete`` is False when the
    integrator stopped early (see SimulationError)."""
    scenario: params.Scenario
    t: np.ndarray
    x: np.ndarray
    state_names: list
    diag: dict
    diag_names: dict
    complete: bool = True
    stats: dict = dataclasses.field(default_factory=dict)

    def state(self, name):
        return self.x[:, self.state_names.index(name)]

    def series(self, output, element):
        return self.diag[output][:, self.diag_names[output].index(element)]


def parameter_vector(lib, fname, scenario, tau_ud_cmd, tau_rd):
    """The DAE parameter vector p of ode_<mode>, filled by element name."""
    values = scenario.named_values()
    values.update(tau_ud_cmd=tau_ud_cmd, omega_ud=scenario.reference.omega_ud, tau_rd=tau_rd)
    names = lib.names(fname, "inputs", "p")
    missing = [n for n in names if n not in values]
    if missing:
        raise KeyError(f"scenario provides no value for {missing} of {fname}")
    return np.array([float(values[n]) for n in names])


def segments(scenario):
    """(t0, t1, tau_ud_cmd, tau_rd) for each interval of constant reference inputs."""
    ref, T = scenario.reference, scenario.solver.t_final
    events = {0.0, T}
    events.update(t for t, _ in ref.tau_rd_steps if 0 < t < T)
    events.update(t for t, _ in ref.tau_ud_steps if 0 < t < T)
    times = sorted(events)

    def value_at(steps, t, default):
        v = default
        for ts, val in steps:
            if ts <= t:
                v = val
        return v

    return [(a, b, value_at(ref.tau_ud_steps, a, ref.tau_ud0), value_at(ref.tau_rd_steps, a, 0.0))
            for a, b in zip(times, times[1:])]


def output_grid(scenario):
    """Output times: multiples of dt up to t_final, plus every switch time and t_final."""
    so = scenario.solver
    n = int(math.floor(so.t_final / so.dt + 1e-9))
    grid = set(np.round(np.arange(n + 1) * so.dt, 12).tolist())
    grid.update(a for a, _, _, _ in segments(scenario))
    grid.add(so.t_final)
    return np.array(sorted(grid))


def initial_state(lib, scenario):
    """Closed-loop state at t = 0 in the order of ode_<mode>'s x."""
    mode = scenario.solver.feedback
    i, ref = scenario.initial, scenario.reference
    names = lib.names(f"ode_{mode}", "inputs", "x")
    plant = dict(zip(("x", "y", "psi", "u", "v", "r"), (*i.eta0, *i.nu0)))
    refs = dict(zip(("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d"), (*ref.eta_d0, *ref.nu_d0)))
    tau_ud = {"tau_ud": ref.tau_ud0, "dtau_ud": 0.0, "ddtau_ud": 0.0}
    obs_names = lib.names(f"controller_{mode}", "inputs", "xi")
    xi = {n: 0.0 for n in obs_names}
    if mode == "of":
        xi.update(Xhat21=i.Xhat2_0[0], Xhat22=i.Xhat2_0[1], r_hat=i.r_hat0)
    if i.observer_init == "centre":
        meas_names = lib.names(f"observer_centre_{mode}", "inputs", "meas")
        meas = [plant[n] for n in meas_names]
        values = scenario.named_values()
        p = [values[n] for n in lib.names(f"observer_centre_{mode}", "inputs", "p")]
        xi0 = np.array(lib.function(f"observer_centre_{mode}")(
            meas, [xi[n] for n in obs_names], p)).ravel()
        xi = dict(zip(obs_names, xi0))
    values = {**plant, **refs, **tau_ud, **xi}
    return np.array([float(values[n]) for n in names])


_INTEGRATORS = {}


def segment_integrator(lib, fname, t0, tout, opts):
    """CVODES over one segment, built once per (library, function, times, options): building
    costs about as much as a 60-s run, so repeated runs reuse it."""
    key = (str(lib.path), lib.backend, lib.sigma, fname, float(t0), tuple(tout),
           tuple(sorted(opts.items())))
    integ = _INTEGRATORS.get(key)
    if integ is None:
        if len(_INTEGRATORS) > 64:
            _INTEGRATORS.clear()
        integ = _INTEGRATORS[key] = ca.integrator(f"seg_{fname}", "cvodes",
                                                  lib.function(fname), t0, list(tout), opts)
    return integ


def simulate(scenario: params.Scenario, lib: loader.Library = None, validate=True) -> Result:
    """Integrate the closed loop of ``scenario`` and evaluate its diagnostics at every sample.
    Ctrl-C raises KeyboardInterrupt (never a SimulationError, never a salvage run)."""
    with errors.watching_sigint():
        return _simulate(scenario, lib, validate)


def _simulate(scenario, lib, validate):
    if validate:
        params.validate(scenario)
    so = scenario.solver
    lib = lib or loader.library(so.sigma)
    fname = f"ode_{so.feedback}" if so.plant == "reduced" else f"ode_full_{so.feedback}"
    F = lib.function(fname)
    grid = output_grid(scenario)
    x = initial_state(lib, scenario)
    opts = {"abstol": so.atol, "reltol": so.rtol, "max_num_steps": so.max_num_steps}
    ts, xs = [0.0], [x]
    stats = {"steps": 0, "rhs_evals": 0, "jac_evals": 0, "segments": 0}
    failure = None
    for t0, t1, cmd, tau_rd in segments(scenario):
        p = parameter_vector(lib, fname, scenario, cmd, tau_rd)
        tout = grid[(grid > t0 + 1e-12) & (grid <= t1 + 1e-12)]
        integ = segment_integrator(lib, fname, t0, tout.tolist(), opts)
        try:
            xf = np.array(integ(x0=x, p=p)["xf"]).T
        except RuntimeError as e:
            errors.reraise_if_interrupted(e)   # Ctrl-C, not an integrator failure
            # salvage the segment sample by sample up to where CVODES gives up
            t_prev, x_prev, err = t0, x, e
            for tk in tout:
                try:
                    one = ca.integrator("salvage", "cvodes", F, t_prev, [float(tk)], opts)
                    x_prev = np.array(one(x0=x_prev, p=p)["xf"]).ravel()
                except RuntimeError as e_one:
                    errors.reraise_if_interrupted(e_one)
                    err = e_one
                    break
                ts.append(float(tk))
                xs.append(x_prev)
                t_prev = float(tk)
            else:   # sample by sample it went through: carry on
                x = x_prev
                stats["segments"] += 1
                continue
            failure = (t_prev, t1, x_prev, err)
            break
        st = integ.stats()
        stats["steps"] += int(st.get("nsteps", 0))
        stats["rhs_evals"] += int(st.get("nfevals", 0))
        stats["jac_evals"] += int(st.get("n_call_jacF", 0))
        stats["segments"] += 1
        ts.extend(tout.tolist())
        xs.extend(xf)
        x = xf[-1]
        if not np.all(np.isfinite(x)):
            failure = (t0, t1, x, RuntimeError("non-finite state"))
            break
    result = _finish(lib, scenario, np.array(ts), np.array(xs), stats, failure is None)
    if failure is not None:
        t0, t1, xstart, err = failure
        names = result.state_names
        state = ", ".join(f"{n}={v:.6g}" for n, v in zip(names, xstart))
        raise SimulationError(
            f"CVODES failed after t = {t0:g} s, within the segment ending at {t1:g} s, from the "
            f"state {state}: {str(err).splitlines()[-1]}. "
            f"Samples up to t = {result.t[-1]:g} s are kept in this error's result. Try looser "
            "tolerances (--rtol/--atol) or a larger max_num_steps, or check the gains.", result)
    return result


def _finish(lib, scenario, t, x, stats, complete):
    mode = scenario.solver.feedback
    D = lib.function(f"diagnostics_{mode}")
    fname = f"ode_{mode}"
    # p holds the reference commands in force at each sample (a sample at a switch time
    # closes the segment before it); diagnostics read tau_rd from it
    segs = segments(scenario)
    pvec = [parameter_vector(lib, fname, scenario, cmd, tau_rd) for _, _, cmd, tau_rd in segs]
    which = np.searchsorted([b for _, b, _, _ in segs], t, side="left")
    which = np.minimum(which, len(segs) - 1)
    P = np.array(pvec)[which]
    threads = min(len(t), os.cpu_count() or 1)
    Dm = D.map(len(t), "thread", threads)
    out = Dm(x.T, P.T)
    names = [n for n, _ in lib.entry["functions"][f"diagnostics_{mode}"]["outputs"]]
    diag = {n: np.array(o).T for n, o in zip(names, out if isinstance(out, (list, tuple)) else [out])}
    diag_names = {n: lib.names(f"diagnostics_{mode}", "outputs", n) for n in names}
    cost = lib.function(f"cost_{mode}").map(len(t), "thread", threads)(x.T, P.T)
    diag["cost"] = np.array(cost).T
    diag_names["cost"] = lib.names(f"cost_{mode}", "outputs", "cost")
    return Result(scenario, t, x, lib.names(fname, "inputs", "x"), diag, diag_names,
                  complete, stats)
