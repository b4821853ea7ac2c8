"""Closed-loop simulation over whole segments, by CVODES or the explicit dop853 in C.

The closed loop (plant (7) with the true constant loads, reference model (9), tau_ud
prefilter, observers, controller) is the generated function ode_<feedback>, compiled with its
exact Jacobian. The reference inputs are piecewise constant (tau_rd steps, tau_ud command
steps), so the run is cut at every switch and the integrator restarts there. Which integrator
runs is solver.integrator (odin.integrate: 'auto' is dop853 for output feedback, CVODES for
the stiff state-feedback loop); Result.stats['integrator'] records the one that ran.
"""
from __future__ import annotations

import dataclasses
import math
import os

import casadi as ca
import numpy as np

from . import errors, integrate, loader, params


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


_NAMED = {}


def named_values(scenario):
    """scenario.named_values(), a copy, computed once per scenario object (it walks every
    dataclass: a tenth of a millisecond, called a few times per run)."""
    hit = _NAMED.get(id(scenario))
    if hit is None or hit[0] is not scenario:
        if len(_NAMED) > 256:
            _NAMED.clear()
        hit = _NAMED[id(scenario)] = (scenario, scenario.named_values())
    return dict(hit[1])


def parameter_vector(lib, fname, scenario, tau_ud_cmd, tau_rd):
    """The DAE parameter vector p of ode_<mode>, filled by element name."""
    values = named_values(scenario)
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
    grid = np.round(np.arange(n + 1) * so.dt, 12)
    switches = np.array([a for a, _, _, _ in segments(scenario)] + [so.t_final])
    # a multiple of dt closer to a switch than the time resolution is the switch's sample
    k = np.searchsorted(switches, grid)
    near = np.minimum(np.abs(grid - switches[np.minimum(k, len(switches) - 1)]),
                      np.abs(grid - switches[np.maximum(k - 1, 0)]))
    keep = grid[(near == 0) | (near >= params.TIME_RESOLUTION)]
    return np.union1d(keep, switches)     # sorted, each time once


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
        values = named_values(scenario)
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
    grid = output_grid(scenario)
    x = initial_state(lib, scenario)
    which = integrate.choose(so.feedback, so.integrator, lib.backend)
    if which == "dop853":
        ts, xs, stats, failure = _run_dop853(lib, fname, scenario, grid, x,
                                             detect_stiff=so.integrator == "auto")
        if failure is not None and so.integrator == "auto":
            # auto: the stiffness test fired (or dop853 stopped otherwise): CVODES runs it
            fallback = f"dop853 stopped at t = {failure[0]:g} s: {failure[3]}"
        else:
            stats["integrator"] = "dop853"
            return _done(lib, scenario, ts, xs, stats, failure, "dop853")
    elif which == "rodas":
        ts, xs, stats, failure = _run_rodas(lib, fname, scenario, grid, x)
        stats["integrator"] = "rodas"
        return _done(lib, scenario, ts, xs, stats, failure, "rodas")
    else:
        fallback = None
    ts, xs, stats, failure = _run_cvodes(lib, fname, scenario, grid, x)
    stats["integrator"] = "cvodes"
    if fallback:
        stats["fallback"] = fallback
    return _done(lib, scenario, ts, xs, stats, failure, "CVODES")


def _run_dop853(lib, fname, scenario, grid, x, detect_stiff):
    """dop853 over every segment in one C call (odin.integrate.Dop853)."""
    so = scenario.solver
    segs = segments(scenario)
    tseg = [segs[0][0]] + [b for _, b, _, _ in segs]
    P = np.array([parameter_vector(lib, fname, scenario, cmd, tau_rd)
                  for _, _, cmd, tau_rd in segs])
    xs, xf, st, code = integrate.dop853(lib, fname).run(
        x, tseg, P, grid[1:], so.rtol, so.atol, so.max_num_steps, detect_stiff,
        with_initial=True)
    k = st["outputs"]
    ts = grid[:k + 1]
    xs = xs[:k + 1]
    stats = {"steps": st["steps"], "rejected_steps": st["rejected_steps"],
             "rhs_evals": st["rhs_evals"], "jac_evals": 0,
             "segments": int(np.searchsorted(tseg[1:], ts[-1], side="left")) + (code == 0)}
    failure = None
    if code:
        t_last = float(ts[-1])
        t1 = next((b for _, b, _, _ in segs if b > t_last), tseg[-1])
        failure = (t_last, t1, xs[-1],
                   integrate.IntegratorError(integrate.CODES.get(code, str(code)), code, k))
    return ts, xs, stats, failure


def _run_rodas(lib, fname, scenario, grid, x):
    """RODAS on the exact Jacobian over every segment in one C call (odin.integrate.Rodas)."""
    so = scenario.solver
    segs = segments(scenario)
    tseg = [segs[0][0]] + [b for _, b, _, _ in segs]
    P = np.array([parameter_vector(lib, fname, scenario, cmd, tau_rd)
                  for _, _, cmd, tau_rd in segs])
    xs, xf, st, code = integrate.rodas(lib, fname).run(
        x, tseg, P, grid[1:], so.rtol, so.atol, so.max_num_steps, with_initial=True)
    k = st["outputs"]
    ts, xs = grid[:k + 1], xs[:k + 1]
    stats = {key: st[key] for key in ("steps", "rejected_steps", "rhs_evals", "jac_evals")}
    stats["segments"] = int(np.searchsorted(tseg[1:], ts[-1], side="left")) + (code == 0)
    failure = None
    if code:
        t1 = next((b for _, b, _, _ in segs if b > float(ts[-1])), tseg[-1])
        failure = (float(ts[-1]), t1, xs[-1],
                   integrate.IntegratorError(integrate.CODES.get(code, str(code)), code, k))
    return ts, xs, stats, failure


def _run_cvodes(lib, fname, scenario, grid, x):
    """CVODES segment by segment; a failing segment is retried sample by sample."""
    so = scenario.solver
    F = lib.function(fname)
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
    return ts, xs, stats, failure


def _done(lib, scenario, ts, xs, stats, failure, who):
    result = _finish(lib, scenario, np.asarray(ts, float), np.asarray(xs, float), stats,
                     failure is None)
    if failure is not None:
        t0, t1, xstart, err = failure
        names = result.state_names
        state = ", ".join(f"{n}={v:.6g}" for n, v in zip(names, xstart))
        raise SimulationError(
            f"{who} failed after t = {t0:g} s, within the segment ending at {t1:g} s, from the "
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
    names = [n for n, _ in lib.entry["functions"][f"diagnostics_{mode}"]["outputs"]]
    if lib.backend == "compiled" and integrate.available():
        # the compiled functions called from C at every sample with their segment's p
        diag = integrate.at_samples(lib, D.name())(x, np.array(pvec), which)
        diag["cost"] = integrate.at_samples(lib, f"cost_{mode}")(x, np.array(pvec),
                                                                  which)["cost"]
    else:
        P = np.array(pvec)[which]
        out = _mapped(D, len(t))(x.T, P.T)
        diag = {n: np.array(o).T for n, o in zip(names, out if isinstance(out, (list, tuple))
                                                  else [out])}
        diag["cost"] = np.array(_mapped(lib.function(f"cost_{mode}"), len(t))(x.T, P.T)).T
    diag_names = {n: lib.names(f"diagnostics_{mode}", "outputs", n) for n in names}
    diag_names["cost"] = lib.names(f"cost_{mode}", "outputs", "cost")
    return Result(scenario, t, x, lib.names(fname, "inputs", "x"), diag, diag_names,
                  complete, stats)


_MAPS = {}


def _mapped(G, n):
    """G.map(n) over threads, built once per (function, n): building costs milliseconds."""
    key = (id(G), n)
    if key not in _MAPS:
        if len(_MAPS) > 64:
            _MAPS.clear()
        _MAPS[key] = (G, G.map(n, "thread", min(n, os.cpu_count() or 1)))
    return _MAPS[key][1]
